# Two ZRob arms on CubeMars AK motors in MIT mode, streamed by the host over CAN.
#   zrob devices                                  # find the interface and channel
#   zrob calibrate --config configs/zrob_can.yaml --save
#   zrob train --config configs/zrob_can.yaml --midi midi/straight_eighths.mid --intrinsic
# Only the keys that differ from configs/default.yaml; see docs/hardware.md.
rig: can

audio:
  device: ''          # input device name or index; empty = the default input
  pre_roll: 0.3
  latency: 0.004      # calibrated command -> onset delay [s]; zrob calibrate --save writes it

robot:
  # How the limits relate to the strokes (arm angle 0 = stick link horizontal, + = up):
  # the stick at rest meets the drum head (drum.height -0.118 m below the motor axis)
  # at about -0.13 rad; a stroke of amplitude A with vertical shift B is held at B + A
  # and commanded down to B - A on the note, so the head stops the stick and the
  # gripper's spring takes the rest. With B = pi/12 (0.262) and the exploration range
  # A in [pi/8, pi/4], f in [5, 11] Hz (configs/default.yaml), strokes span
  # -0.524 .. 1.047 rad and peak at 2 pi 11 pi/4 = 54.3 rad/s. Loading this file checks
  # that every such plan fits these limits and names the largest A that would.
  min_angle: -0.6     # [rad] B - A_max = -0.524, with margin; setpoints outside are refused before anything is sent
  max_angle: 1.4      # [rad] B + A_max = 1.047
  max_velocity: 60.0  # [rad/s] Table 1 peaks at 59.2 (f = 12 Hz, A = pi/4)
  max_temperature: 70.0
  lead: 0.3           # [s] approach the start angle before each take
  can:
    interface: socketcan   # socketcan | pcan | slcan | gs_usb | kvaser | virtual
    channel: can0          # sudo ip link set can0 up type can bitrate 1000000
    bitrate: 1000000
    rate: 500.0            # [Hz] setpoints per motor
    reply_timeout: 0.05    # [s]
    realtime: false        # true: SCHED_FIFO streaming thread when allowed; see docs/hardware.md before turning it on
    motors:                # a list given here replaces the default one
      - arm: right
        id: 1
        model: AK80-6      # AK80-6 | AK60-6 | AK80-9 | AK70-10
        direction: 1
        zero: 0.0          # [rad] motor angle at arm angle 0 (horizontal stick)
        kp: 40.0
        kd: 1.0
        v_max: 0.0         # 0 = the model's MIT range; set these when your firmware differs
      - arm: left
        id: 2
        model: AK80-6
        direction: -1      # mirrored mounting
        zero: 0.0
        kp: 40.0
        kd: 1.0
