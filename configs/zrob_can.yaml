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
  min_angle: -0.3     # [rad] setpoints outside are refused before anything is sent
  max_angle: 1.4      # [rad]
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
