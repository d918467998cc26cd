# Two ZRob arms driven by an Arduino that hosts the trajectory functions (firmware/).
#   zrob devices                                  # find the port (/dev/ttyACM0, COM3)
#   zrob calibrate --config configs/zrob_serial.yaml --save
#   zrob train --config configs/zrob_serial.yaml --midi midi/straight_eighths.mid --intrinsic
# Protocol: docs/protocol.md.  Only the keys that differ from configs/default.yaml.
rig: serial

audio:
  device: ''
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
  min_angle: -0.6     # [rad] B - A_max = -0.524, with margin; checked on the host before the plan is uploaded
  max_angle: 1.4      # [rad] B + A_max = 1.047
  max_velocity: 60.0  # [rad/s] Table 1 peaks at 59.2 (f = 12 Hz, A = pi/4)
  serial:
    port: /dev/ttyACM0
    baudrate: 115200
    ready_timeout: 4.0   # [s] an Uno resets when the port opens: wait for its READY banner
    reply_timeout: 0.5   # [s] per ACK; resent up to `retries` times
    heartbeat: 0.2       # [s] the board stops the motors after 3 missed heartbeats
    retries: 3
