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
  min_angle: -0.3     # [rad] checked on the host before the plan is uploaded
  max_angle: 1.4      # [rad]
  max_velocity: 60.0  # [rad/s]
  serial:
    port: /dev/ttyACM0
    baudrate: 115200
    ready_timeout: 4.0   # [s] an Uno resets when the port opens: wait for its READY banner
    reply_timeout: 0.5   # [s] per ACK; resent up to `retries` times
    heartbeat: 0.2       # [s] the board stops the motors after 3 missed heartbeats
    retries: 3
