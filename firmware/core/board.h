// The board side of docs/protocol.md: frame handling, plan assembly, playback of the
// Table 1 strokes at a fixed control rate in MIT mode, and the safety supervision
// (host heartbeat, motor replies, motor errors and temperature, loop overruns).
// Same behaviour as zrob_imrl.robot.fakeboard.FakeBoard, the Python reference.
//
// Portable: all I/O goes through BoardIO (the Arduino sketch implements it with
// HardwareSerial, micros() and the MCP2515 driver; the host tests with a fake).
#ifndef ZROB_BOARD_H
#define ZROB_BOARD_H

#include <stddef.h>
#include <stdint.h>

#include "frame.h"
#include "messages.h"
#include "mit.h"
#include "trajectory.h"

namespace zrob {

// What the board needs from the hardware.
class BoardIO {
public:
    virtual uint32_t micros() = 0;
    virtual void serial_write(const uint8_t* data, size_t len) = 0;
    // One standard-id data frame of 8 bytes; false when it could not be queued.
    virtual bool can_send(uint16_t id, const uint8_t data[8]) = 0;
    // The next received frame, if any (len <= 8).
    virtual bool can_receive(uint16_t* id, uint8_t data[8], uint8_t* len) = 0;
};

// One arm's motor: CAN id, mapping arm angle -> motor angle, gains, MIT ranges.
struct MotorSetup {
    uint8_t can_id;   // 1..127; the motor's replies carry it in byte 0
    int8_t direction; // +1 / -1: motor angle = zero + direction * arm angle
    float zero;       // rad
    float kp, kd;     // streamed with every setpoint
    MitLimits lim;
};

struct BoardConfig {
    const char* name;            // READY banner (<= 32 chars), a ZROB_TEXT
    uint8_t n_arms;              // <= MAX_ARMS
    MotorSetup motor[MAX_ARMS];
    float min_angle, max_angle;  // rad, every commanded arm angle
    float max_velocity;          // rad/s, stroke peak velocity A * 2 pi f
    float max_temperature;       // degC of a motor reply -> ERROR 4
    uint32_t control_us;         // control period (4000 = 250 Hz: what a 16 MHz AVR sustains)
    uint32_t telemetry_us;       // TELEMETRY period while running (>= 20000)
    uint32_t reply_timeout_us;   // longest motor silence while the motors are on
    uint32_t max_lag_us;         // control loop behind by more -> ERROR 6
};

class Board {
public:
    // `storage` holds up to `capacity` strokes (the READY max_strokes).
    Board(const BoardConfig& cfg, BoardIO& io, Stroke* storage, uint16_t capacity);

    // At power-up: motors to a safe state (a reset may have interrupted a performance),
    // then READY.  `boot_error` (a ZROB_TEXT, e.g. "CAN controller not found") -> ERROR 5
    // and fault.
    void boot(const char* boot_error);
    // Every received serial byte.
    void feed(uint8_t byte);
    // As often as possible: motor replies, watchdogs, control ticks.
    void poll();

    BoardState state() const { return (BoardState)state_; }
    bool motors_active() const { return motors_on_; }
    uint16_t dropped() const { return deframer_.dropped; }
    uint16_t overruns() const { return overruns_; }
    uint16_t max_loop_us() const { return max_loop_us_; }
    float measured_angle(uint8_t arm) const { return measured_[arm]; }

private:
    void handle(const Frame& fr);
    // Executes one host frame; writes the answer (ACK/NACK) type and body.
    void execute(const Frame& fr, uint8_t* reply_type, uint8_t* reply_body, uint8_t* reply_len);
    uint8_t plan_begin(const uint8_t* body, size_t len);
    uint8_t plan_strokes(const uint8_t* body, size_t len);
    uint8_t plan_end(const uint8_t* body, size_t len);
    uint8_t plan_roll(const uint8_t* body, size_t len);
    uint8_t start(const uint8_t* body, size_t len);
    uint8_t check_plan() const;  // 0 or a NACK reason
    uint8_t check_roll() const;
    ArmState plan_at(uint8_t arm, float t);  // the loaded plan (strokes or roll) at time t

    void send(uint8_t type, const uint8_t* body, size_t len, int16_t seq = -1);
    void send_ready();
    void send_status();
    void fault(uint8_t code, uint8_t arm, const char* text);
    void safe_stop();

    void read_replies();
    void tick(uint32_t deadline);
    void command(uint8_t arm, float angle, float velocity);
    float arm_to_motor(uint8_t arm, float angle) const;

    const BoardConfig& cfg_;
    BoardIO& io_;
    Stroke* strokes_;
    uint16_t capacity_;
    Deframer deframer_;
    uint8_t seq_;
    uint8_t state_;
    bool can_ok_;
    const char* boot_error_;  // repeated after READY on HELLO: the host may have missed it

    // plan assembly
    bool have_begin_;
    bool plan_ok_;
    PlanBegin begin_;
    uint16_t received_;   // strokes received so far (they may arrive in any order)
    uint8_t seen_[32];    // bitmap of received indices (capacity <= 256)
    ArmCursor cursor_[MAX_ARMS];
    bool have_roll_;      // the plan is a roll (PLAN_ROLL) instead of strokes
    Roll roll_;
    uint16_t roll_crc_;   // CRC of the PLAN_ROLL body, checked by PLAN_END

    // resend memory: the last executed frame and its answer
    bool have_last_;
    uint8_t last_seq_, last_type_, last_len_;
    uint16_t last_crc_;
    uint8_t reply_type_, reply_len_;
    uint8_t reply_body_[2];

    // performance
    bool motors_on_;
    bool started_;
    StartCmd run_;
    uint32_t run_at_;        // micros at pattern time t_begin
    uint32_t next_tick_;
    uint32_t next_tel_;
    uint32_t last_ping_;
    uint16_t overruns_, max_loop_us_;
    float ramp_from_[MAX_ARMS];  // arm angle where the lead-in ramp begins
    float target_[MAX_ARMS];     // arm angle at pattern time t_begin
    uint32_t ramp_t0_[MAX_ARMS]; // tick at which the ramp began
    bool ramp_known_[MAX_ARMS];
    float cmd_angle_[MAX_ARMS], cmd_velocity_[MAX_ARMS];  // last commanded
    float measured_[MAX_ARMS];
    uint32_t last_reply_[MAX_ARMS];
    MitFields gains_[MAX_ARMS];  // kp, kd and zero torque, converted once at boot
    bool replied_[MAX_ARMS];  // a reply since the motors were switched on
};

}  // namespace zrob

#endif
