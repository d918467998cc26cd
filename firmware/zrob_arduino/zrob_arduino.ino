// zrob firmware for an Arduino Uno or Mega with an MCP2515 CAN shield (docs/firmware.md).
//
// The host (zrob_imrl.robot.serial.SerialDriver) uploads a plan of Table 1 strokes over
// the serial protocol of docs/protocol.md; this board evaluates the trajectory of both
// arms at 500 Hz, streams MIT-mode setpoints to the AK motors over CAN, and stops them
// safely (zero torque, exit motor mode) when the host goes quiet, a motor reports an
// error or stops answering, or the control loop falls behind.  The AVR's hardware
// watchdog restarts a hung loop; a restart commands the motors safe before anything else.
#include <Arduino.h>
#include <SPI.h>
#include <avr/wdt.h>

#include "board.h"
#include "config.h"
#include "mcp2515.h"
#include "text.h"

using namespace zrob;

// Reset cause, saved before the C runtime starts; the watchdog is switched off at once
// (after a watchdog reset it stays on with its shortest timeout).
uint8_t reset_cause __attribute__((section(".noinit")));
void early_init() __attribute__((naked, used, section(".init3")));
void early_init() {
    reset_cause = MCUSR;
    MCUSR = 0;
    wdt_disable();
}

static Mcp2515 can(ZROB_CAN_CS_PIN);

class ArduinoIO : public BoardIO {
public:
    uint32_t micros() { return ::micros(); }
    void serial_write(const uint8_t* data, size_t len) { Serial.write(data, len); }
    bool can_send(uint16_t id, const uint8_t data[8]) { return can.send(id, data, 8, 2000); }
    bool can_receive(uint16_t* id, uint8_t data[8], uint8_t* len) { return can.receive(id, data, len); }
};

static ArduinoIO io;
static BoardConfig config;
static Stroke strokes[ZROB_MAX_STROKES];
static Board board(config, io, strokes, ZROB_MAX_STROKES);

static void configure(const MitLimits& lim) {
    config.name = ZROB_TEXT(ZROB_BOARD_NAME);
    config.n_arms = 2;
    const uint8_t ids[2] = {ZROB_MOTOR0_ID, ZROB_MOTOR1_ID};
    const int8_t dirs[2] = {ZROB_MOTOR0_DIRECTION, ZROB_MOTOR1_DIRECTION};
    const float zeros[2] = {ZROB_MOTOR0_ZERO, ZROB_MOTOR1_ZERO};
    for (uint8_t a = 0; a < 2; ++a) {
        MotorSetup& m = config.motor[a];
        m.can_id = ids[a];
        m.direction = dirs[a];
        m.zero = zeros[a];
        m.kp = ZROB_KP;
        m.kd = ZROB_KD;
        m.lim = lim;
    }
    config.min_angle = ZROB_MIN_ANGLE;
    config.max_angle = ZROB_MAX_ANGLE;
    config.max_velocity = ZROB_MAX_VELOCITY;
    config.max_temperature = ZROB_MAX_TEMPERATURE;
    config.control_us = ZROB_CONTROL_US;
    config.telemetry_us = ZROB_TELEMETRY_US;
    config.reply_timeout_us = ZROB_REPLY_TIMEOUT_US;
    config.max_lag_us = ZROB_MAX_LAG_US;
}

void setup() {
    Serial.begin(ZROB_BAUD);
    const MitLimits* lim = mit_limits_for(ZROB_MOTOR_MODEL);
    static const MitLimits none = {12.5f, 50.0f, 18.0f, 0.0f, 500.0f, 0.0f, 5.0f};
    configure(lim ? *lim : none);
    const char* err = lim ? can.begin(ZROB_CAN_OSC_HZ, ZROB_CAN_BITRATE) : ZROB_TEXT("unknown ZROB_MOTOR_MODEL in config.h");
    if (!err && (reset_cause & _BV(WDRF))) err = ZROB_TEXT("restarted by the watchdog: the loop hung");
    board.boot(err);
    wdt_enable(WDTO_250MS);
}

void loop() {
    wdt_reset();
    int n = Serial.available();
    while (n-- > 0) board.feed((uint8_t)Serial.read());
    board.poll();
}
