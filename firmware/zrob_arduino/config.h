// Build-time settings of the zrob Arduino firmware (docs/firmware.md).  The defaults
// match the host's defaults (configs/default.yaml: robot.can.motors, robot.min_angle,
// ...); change them here, or on the make command line
// (make -C firmware avr AVR_USER='-DZROB_KP=30.0f'), to match your rig.
#ifndef ZROB_ARDUINO_CONFIG_H
#define ZROB_ARDUINO_CONFIG_H

#ifndef ZROB_BAUD
#define ZROB_BAUD 115200UL          // robot.serial.baudrate
#endif
#ifndef ZROB_CAN_CS_PIN
#define ZROB_CAN_CS_PIN 10           // MCP2515 chip select (most shields: D10; some: D9)
#endif
#ifndef ZROB_CAN_OSC_HZ
#define ZROB_CAN_OSC_HZ 16000000UL   // the shield's crystal (printed on it: 16.000 or 8.000)
#endif
#ifndef ZROB_CAN_BITRATE
#define ZROB_CAN_BITRATE 1000000UL   // AK motors: 1 Mbit/s (needs a 16 MHz crystal)
#endif

// Motors: arm 0 = first arm of the host config ("right"), arm 1 = "left".
#ifndef ZROB_MOTOR0_ID
#define ZROB_MOTOR0_ID 1
#endif
#ifndef ZROB_MOTOR1_ID
#define ZROB_MOTOR1_ID 2
#endif
#ifndef ZROB_MOTOR_MODEL
#define ZROB_MOTOR_MODEL "AK80-6"    // MIT ranges: AK80-6 | AK60-6 | AK80-9 | AK70-10
#endif
#ifndef ZROB_MOTOR0_DIRECTION
#define ZROB_MOTOR0_DIRECTION 1      // motor angle = zero + direction * arm angle
#endif
#ifndef ZROB_MOTOR1_DIRECTION
#define ZROB_MOTOR1_DIRECTION 1
#endif
#ifndef ZROB_MOTOR0_ZERO
#define ZROB_MOTOR0_ZERO 0.0f        // rad
#endif
#ifndef ZROB_MOTOR1_ZERO
#define ZROB_MOTOR1_ZERO 0.0f
#endif
#ifndef ZROB_KP
#define ZROB_KP 40.0f                // N m / rad
#endif
#ifndef ZROB_KD
#define ZROB_KD 1.0f                 // N m s / rad
#endif

// Safety limits of every setpoint (robot.min_angle, max_angle, max_velocity, max_temperature).
#ifndef ZROB_MIN_ANGLE
#define ZROB_MIN_ANGLE -0.5f
#endif
#ifndef ZROB_MAX_ANGLE
#define ZROB_MAX_ANGLE 1.5f
#endif
#ifndef ZROB_MAX_VELOCITY
#define ZROB_MAX_VELOCITY 60.0f
#endif
#ifndef ZROB_MAX_TEMPERATURE
#define ZROB_MAX_TEMPERATURE 70.0f
#endif

#ifndef ZROB_CONTROL_US
#define ZROB_CONTROL_US 4000UL       // 250 Hz: two arms take ~1.6 ms per tick on a 16 MHz AVR
#endif
#ifndef ZROB_TELEMETRY_US
#define ZROB_TELEMETRY_US 20000UL    // TELEMETRY every 20 ms while playing
#endif
#ifndef ZROB_REPLY_TIMEOUT_US
#define ZROB_REPLY_TIMEOUT_US 20000UL  // motor silent this long -> safe stop
#endif
#ifndef ZROB_MAX_LAG_US
#define ZROB_MAX_LAG_US 20000UL      // control loop this far behind -> safe stop
#endif

// Plan capacity (17 bytes per stroke): an Uno has 2 KB of RAM in all.
#if defined(ZROB_MAX_STROKES)
#elif defined(__AVR_ATmega2560__)
#define ZROB_MAX_STROKES 256
#else
#define ZROB_MAX_STROKES 32
#endif
#ifndef ZROB_BOARD_NAME
#if defined(__AVR_ATmega2560__)
#define ZROB_BOARD_NAME "zrob-mega"
#else
#define ZROB_BOARD_NAME "zrob-uno"
#endif
#endif

#endif
