// Build-time settings of the zrob Arduino firmware (docs/firmware.md).  The defaults
// match the host's defaults (configs/default.yaml: robot.can.motors, robot.min_angle,
// ...); change them here, or with -D on the make command line, to match your rig.
#ifndef ZROB_ARDUINO_CONFIG_H
#define ZROB_ARDUINO_CONFIG_H

#define ZROB_BAUD 115200UL          // robot.serial.baudrate
#define ZROB_CAN_CS_PIN 10           // MCP2515 chip select (most shields: D10; some: D9)
#ifndef ZROB_CAN_OSC_HZ
#define ZROB_CAN_OSC_HZ 16000000UL   // the shield's crystal (printed on it: 16.000 or 8.000)
#endif
#define ZROB_CAN_BITRATE 1000000UL   // AK motors: 1 Mbit/s (needs a 16 MHz crystal)

// Motors: arm 0 = first arm of the host config ("right"), arm 1 = "left".
#define ZROB_MOTOR0_ID 1
#define ZROB_MOTOR1_ID 2
#define ZROB_MOTOR_MODEL "AK80-6"    // MIT ranges: AK80-6 | AK60-6 | AK80-9 | AK70-10
#define ZROB_MOTOR0_DIRECTION 1      // motor angle = zero + direction * arm angle
#define ZROB_MOTOR1_DIRECTION 1
#define ZROB_MOTOR0_ZERO 0.0f        // rad
#define ZROB_MOTOR1_ZERO 0.0f
#define ZROB_KP 40.0f                // N m / rad
#define ZROB_KD 1.0f                 // N m s / rad

// Safety limits of every setpoint (robot.min_angle, max_angle, max_velocity, max_temperature).
#define ZROB_MIN_ANGLE -0.5f
#define ZROB_MAX_ANGLE 1.5f
#define ZROB_MAX_VELOCITY 60.0f
#define ZROB_MAX_TEMPERATURE 70.0f

#define ZROB_CONTROL_US 4000UL       // 250 Hz: two arms take ~1.6 ms per tick on a 16 MHz AVR
#define ZROB_TELEMETRY_US 20000UL    // TELEMETRY every 20 ms while playing
#define ZROB_REPLY_TIMEOUT_US 20000UL  // motor silent this long -> safe stop
#define ZROB_MAX_LAG_US 20000UL      // control loop this far behind -> safe stop

// Plan capacity (17 bytes per stroke): an Uno has 2 KB of RAM in all.
#if defined(__AVR_ATmega2560__)
#define ZROB_MAX_STROKES 256
#define ZROB_BOARD_NAME "zrob-mega"
#else
#define ZROB_MAX_STROKES 32
#define ZROB_BOARD_NAME "zrob-uno"
#endif

#endif
