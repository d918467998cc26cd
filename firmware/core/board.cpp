#include "board.h"

#include <math.h>
#include <string.h>

#include "crc16.h"
#include "text.h"

namespace zrob {

namespace {

const float TWO_PI_F = 6.28318530718f;
const float PI_F = 3.14159265359f;
// Table 1 single-stroke ranges (zrob_imrl.trajectory.SINGLE_STROKE_RANGES), with a
// float32 tolerance: the host sends doubles rounded to f32.
const float F_LO = 1.0f, F_HI = 12.0f;
const float A_LO = PI_F / 8, A_HI = PI_F / 4;
const float B_LO = 0.0f, B_HI = PI_F / 6;
// Table 1 roll ranges (ROLL_RANGES): faster than single strokes, with a phase and a length
const float ROLL_F_HI = 15.0f, PHASE_HI = TWO_PI_F, ROLL_LENGTH_HI = 30.0f;
const float TOL = 1e-5f;

bool within(float x, float lo, float hi) { return x >= lo - TOL && x <= hi + TOL; }

// Motor error codes as zrob_imrl.robot.mit.ERROR_CODES.
const char* motor_error_text(uint8_t code) {
    switch (code) {
        case 1: return ZROB_TEXT("motor: over temperature");
        case 2: return ZROB_TEXT("motor: over current");
        case 3: return ZROB_TEXT("motor: over voltage");
        case 4: return ZROB_TEXT("motor: under voltage");
        case 5: return ZROB_TEXT("motor: encoder fault");
        case 6: return ZROB_TEXT("motor: phase current unbalance");
        default: return ZROB_TEXT("motor: unknown error code");
    }
}

}  // namespace

Board::Board(const BoardConfig& cfg, BoardIO& io, Stroke* storage, uint16_t capacity)
    : cfg_(cfg), io_(io), strokes_(storage), capacity_(capacity > 256 ? 256 : capacity), seq_(0),
      state_(STATE_IDLE), can_ok_(true), boot_error_(0), have_begin_(false), plan_ok_(false), received_(0), have_roll_(false), roll_crc_(0),
      have_last_(false), last_seq_(0), last_type_(0), last_len_(0), last_crc_(0), reply_type_(0),
      reply_len_(0), motors_on_(false), started_(false), run_at_(0), next_tick_(0),
      next_tel_(0), last_ping_(0), overruns_(0), max_loop_us_(0) {
    memset(&begin_, 0, sizeof(begin_));
    memset(&run_, 0, sizeof(run_));
    memset(seen_, 0, sizeof(seen_));
    memset(&roll_, 0, sizeof(roll_));
    for (uint8_t a = 0; a < MAX_ARMS; ++a) {
        ramp_from_[a] = target_[a] = cmd_angle_[a] = cmd_velocity_[a] = measured_[a] = 0.0f;
        ramp_t0_[a] = last_reply_[a] = 0;
        ramp_known_[a] = replied_[a] = false;
    }
}

// ------------------------------------------------------------------------ output

void Board::send(uint8_t type, const uint8_t* body, size_t len, int16_t seq) {
    uint8_t s;
    if (seq < 0) {
        seq_ = (uint8_t)(seq_ + 1);
        s = seq_;
    } else {
        s = (uint8_t)seq;
    }
    uint8_t wire[MAX_FRAME];
    size_t n = frame_encode(type, s, body, len, wire, sizeof(wire));
    if (n) io_.serial_write(wire, n);
}

void Board::send_ready() {
    uint8_t body[READY_BODY];
    size_t n = build_ready(body, cfg_.n_arms, capacity_, cfg_.name);
    send(MSG_READY, body, n);
}

void Board::send_status() {
    uint8_t body[SHORT_BODY];
    size_t n = build_status(body, state_, io_.micros(), deframer_.dropped, measured_, cfg_.n_arms);
    send(MSG_STATUS, body, n);
}

void Board::fault(uint8_t code, uint8_t arm, const char* text) {
    safe_stop();
    state_ = STATE_FAULT;
    uint8_t body[ERROR_BODY];
    size_t n = build_error(body, code, arm, text);
    send(MSG_ERROR, body, n);
}

// Zero torque (kp = kd = torque = 0), then exit motor mode, for every motor.
void Board::safe_stop() {
    for (uint8_t a = 0; a < cfg_.n_arms; ++a) {
        const MotorSetup& m = cfg_.motor[a];
        MitCommand limp = {arm_to_motor(a, cmd_angle_[a]), 0.0f, 0.0f, 0.0f, 0.0f};
        uint8_t data[8];
        if (mit_pack(limp, m.lim, data)) io_.can_send(m.can_id, data);
        io_.can_send(m.can_id, MIT_EXIT);
        cmd_velocity_[a] = 0.0f;
    }
    motors_on_ = false;
}

// ------------------------------------------------------------------------- input

void Board::boot(const char* boot_error) {
    for (uint8_t a = 0; a < cfg_.n_arms; ++a) {
        const MitLimits& lim = cfg_.motor[a].lim;
        gains_[a].kp = float_to_uint(cfg_.motor[a].kp, lim.kp_min, lim.kp_max, 12);
        gains_[a].kd = float_to_uint(cfg_.motor[a].kd, lim.kd_min, lim.kd_max, 12);
        gains_[a].torque = float_to_uint(0.0f, -lim.t_max, lim.t_max, 12);
    }
    safe_stop();
    send_ready();
    if (boot_error) {
        can_ok_ = false;
        boot_error_ = boot_error;
        fault(ERR_INTERNAL, 0xFF, boot_error);
    }
}

void Board::feed(uint8_t byte) {
    Frame fr;
    if (deframer_.feed(byte, &fr)) handle(fr);
}

void Board::handle(const Frame& fr) {
    if (fr.type == MSG_PING) {  // at once: the host's clock map wants a short round trip
        uint32_t now = io_.micros();
        last_ping_ = now;
        uint8_t body[4];
        send(MSG_PONG, body, build_u32(body, now), fr.seq);
        return;
    }
    if (fr.type == MSG_HELLO) {
        send_ready();
        if (boot_error_) {  // the boot banner was probably lost (the port opened later)
            uint8_t body[ERROR_BODY];
            send(MSG_ERROR, body, build_error(body, ERR_INTERNAL, 0xFF, boot_error_));
        }
        return;
    }
    uint16_t crc = crc16(fr.body, fr.body_len);
    if (have_last_ && fr.seq == last_seq_ && fr.type == last_type_ && fr.body_len == last_len_ &&
        crc == last_crc_) {  // a resend: answer again, do not execute twice
        send(reply_type_, reply_body_, reply_len_, fr.seq);
        return;
    }
    uint8_t type, body[2], len;
    execute(fr, &type, body, &len);
    have_last_ = true;
    last_seq_ = fr.seq;
    last_type_ = fr.type;
    last_len_ = fr.body_len;
    last_crc_ = crc;
    reply_type_ = type;
    reply_len_ = len;
    memcpy(reply_body_, body, len);
    send(type, body, len, fr.seq);
    if (fr.type == MSG_STATUS_REQ && type == MSG_ACK) send_status();
}

void Board::execute(const Frame& fr, uint8_t* type, uint8_t* body, uint8_t* len) {
    uint8_t reason = 0;
    switch (fr.type) {
        case MSG_PLAN_BEGIN: reason = plan_begin(fr.body, fr.body_len); break;
        case MSG_PLAN_STROKES: reason = plan_strokes(fr.body, fr.body_len); break;
        case MSG_PLAN_END: reason = plan_end(fr.body, fr.body_len); break;
        case MSG_PLAN_ROLL: reason = plan_roll(fr.body, fr.body_len); break;
        case MSG_START: reason = start(fr.body, fr.body_len); break;
        case MSG_STOP:
            if (motors_on_) safe_stop();
            if (state_ != STATE_FAULT) state_ = STATE_IDLE;  // a new upload before the next START
            break;
        case MSG_STATUS_REQ: break;
        default: reason = NACK_UNKNOWN_TYPE; break;
    }
    if (reason) {
        *type = MSG_NACK;
        *len = (uint8_t)build_nack(body, fr.type, reason);
    } else {
        *type = MSG_ACK;
        *len = (uint8_t)build_ack(body, fr.type);
    }
}

uint8_t Board::plan_begin(const uint8_t* body, size_t len) {
    if (state_ == STATE_RUNNING) return NACK_STATE;
    PlanBegin b;
    ParseStatus st = parse_plan_begin(body, len, &b);
    if (st == PARSE_BAD_LENGTH) return NACK_BAD_LENGTH;
    if (st != PARSE_OK || b.n_arms == 0 || b.n_arms > cfg_.n_arms) return NACK_PLAN;
    if (b.n_strokes > capacity_) return NACK_TOO_LARGE;
    begin_ = b;
    have_begin_ = true;
    plan_ok_ = false;
    have_roll_ = false;
    received_ = 0;
    memset(seen_, 0, sizeof(seen_));
    state_ = STATE_IDLE;  // also leaves the fault state
    return 0;
}

uint8_t Board::plan_strokes(const uint8_t* body, size_t len) {
    if (!have_begin_ || state_ == STATE_RUNNING) return NACK_STATE;
    PlanStrokes p;
    if (parse_plan_strokes(body, len, &p) != PARSE_OK) return NACK_BAD_LENGTH;
    if ((uint32_t)p.first + p.count > begin_.n_strokes) return NACK_PLAN;
    for (uint8_t i = 0; i < p.count; ++i) {
        uint16_t k = (uint16_t)(p.first + i);
        strokes_[k] = p.strokes[i];
        uint8_t bit = (uint8_t)(1u << (k & 7));
        if (!(seen_[k >> 3] & bit)) {
            seen_[k >> 3] |= bit;
            ++received_;
        }
    }
    plan_ok_ = false;
    return 0;
}

uint8_t Board::plan_roll(const uint8_t* body, size_t len) {
    if (!have_begin_ || state_ == STATE_RUNNING) return NACK_STATE;
    Roll r;
    if (parse_plan_roll(body, len, &r) != PARSE_OK) return NACK_BAD_LENGTH;
    if (begin_.n_strokes != 0 || begin_.n_arms != 2) return NACK_PLAN;  // a roll is the whole plan
    roll_ = r;
    roll_crc_ = crc16(body, len);
    have_roll_ = true;
    plan_ok_ = false;
    return 0;
}

uint8_t Board::check_roll() const {
    const Roll& r = roll_;
    if (!within(r.phase, 0.0f, PHASE_HI) || !within(r.duration, 0.0f, ROLL_LENGTH_HI) || !(r.t0 == r.t0))
        return NACK_LIMITS;
    for (uint8_t a = 0; a < 2; ++a) {
        if (!within(r.f[a], F_LO, ROLL_F_HI) || !within(r.A[a], A_LO, A_HI) || !within(r.B[a], B_LO, B_HI))
            return NACK_LIMITS;
        if (r.B[a] - r.A[a] < cfg_.min_angle - TOL || r.B[a] + r.A[a] > cfg_.max_angle + TOL) return NACK_LIMITS;
        if (r.A[a] * TWO_PI_F * r.f[a] > cfg_.max_velocity * (1.0f + TOL)) return NACK_LIMITS;
    }
    return 0;
}

ArmState Board::plan_at(uint8_t arm, float t) {
    if (have_roll_) return roll_eval(roll_, arm, t);
    return cursor_[arm].at(t);
}

uint8_t Board::plan_end(const uint8_t* body, size_t len) {
    PlanEnd e;
    if (parse_plan_end(body, len, &e) != PARSE_OK) return NACK_BAD_LENGTH;
    if (!have_begin_ || state_ == STATE_RUNNING) return have_begin_ ? NACK_STATE : NACK_PLAN;
    if (have_roll_) {
        if (e.n_strokes != 0 || e.crc != roll_crc_) return NACK_PLAN;
        uint8_t reason = check_roll();
        if (reason) return reason;
        plan_ok_ = true;
        state_ = STATE_LOADED;
        return 0;
    }
    if (e.n_strokes != begin_.n_strokes || received_ != e.n_strokes) return NACK_PLAN;
    uint16_t crc = CRC16_INIT;
    uint8_t rec[STROKE_SIZE];
    for (uint16_t k = 0; k < e.n_strokes; ++k) {
        pack_stroke(strokes_[k], rec);
        crc = crc16_update(crc, rec, STROKE_SIZE);
    }
    if (crc != e.crc) return NACK_PLAN;
    uint8_t reason = check_plan();
    if (reason) return reason;
    plan_ok_ = true;
    state_ = STATE_LOADED;
    return 0;
}

uint8_t Board::check_plan() const {
    float last_time[MAX_ARMS];
    bool any[MAX_ARMS];
    for (uint8_t a = 0; a < MAX_ARMS; ++a) {
        any[a] = false;
        last_time[a] = 0.0f;
    }
    for (uint16_t k = 0; k < begin_.n_strokes; ++k) {
        const Stroke& s = strokes_[k];
        if (s.arm >= begin_.n_arms) return NACK_PLAN;
        if (!(s.time == s.time) || (any[s.arm] && s.time < last_time[s.arm])) return NACK_PLAN;  // NaN, order
        any[s.arm] = true;
        last_time[s.arm] = s.time;
        if (!within(s.f, F_LO, F_HI) || !within(s.A, A_LO, A_HI) || !within(s.B, B_LO, B_HI)) return NACK_LIMITS;
        if (s.B - s.A < cfg_.min_angle - TOL || s.B + s.A > cfg_.max_angle + TOL) return NACK_LIMITS;
        if (s.A * TWO_PI_F * s.f > cfg_.max_velocity * (1.0f + TOL)) return NACK_LIMITS;
    }
    for (uint8_t a = 0; a < begin_.n_arms; ++a)
        if (!any[a] && !within(begin_.hold[a], cfg_.min_angle, cfg_.max_angle)) return NACK_LIMITS;
    return 0;
}

uint8_t Board::start(const uint8_t* body, size_t len) {
    StartCmd c;
    if (parse_start(body, len, &c) != PARSE_OK) return NACK_BAD_LENGTH;
    if (!plan_ok_ || !can_ok_ || (state_ != STATE_LOADED && state_ != STATE_DONE)) return NACK_STATE;
    if (!(c.t_end >= c.t_begin)) return NACK_PLAN;
    uint32_t now = io_.micros();
    run_ = c;
    run_at_ = now + (uint32_t)c.delay_ms * 1000u;
    uint32_t lead_ticks = (uint32_t)c.delay_ms * 1000u / cfg_.control_us;
    next_tick_ = run_at_ - lead_ticks * cfg_.control_us;  // ticks land exactly on run_at_
    next_tel_ = run_at_;
    last_ping_ = now;
    started_ = false;
    overruns_ = max_loop_us_ = 0;
    for (uint8_t a = 0; a < cfg_.n_arms; ++a) {
        float hold = a < begin_.n_arms ? begin_.hold[a] : 0.0f;
        cursor_[a].begin(strokes_, begin_.n_strokes, a, hold);
        target_[a] = plan_at(a, c.t_begin).angle;
        if (motors_on_) {  // holding since the last take: ramp from the last setpoint
            ramp_from_[a] = cmd_angle_[a];
            ramp_t0_[a] = next_tick_;
            ramp_known_[a] = true;
        } else {  // ramp from where the motor reports it is
            ramp_known_[a] = false;
            replied_[a] = false;
            last_reply_[a] = now;
            io_.can_send(cfg_.motor[a].can_id, MIT_ENTER);
        }
    }
    motors_on_ = true;
    state_ = STATE_RUNNING;
    return 0;
}

// ----------------------------------------------------------------------- control

float Board::arm_to_motor(uint8_t arm, float angle) const {
    const MotorSetup& m = cfg_.motor[arm];
    return m.zero + (float)m.direction * angle;
}

void Board::read_replies() {
    uint16_t id;
    uint8_t data[8], len;
    while (io_.can_receive(&id, data, &len)) {
        for (uint8_t a = 0; a < cfg_.n_arms; ++a) {
            const MotorSetup& m = cfg_.motor[a];
            if ((len != 6 && len != 8) || data[0] != m.can_id) continue;
            measured_[a] = (mit_reply_position(data, m.lim) - m.zero) * (float)m.direction;
            last_reply_[a] = io_.micros();
            replied_[a] = true;
            if (!motors_on_) break;
            if (len == 8 && data[7]) {
                fault(ERR_MOTOR, a, motor_error_text(data[7]));
                return;
            }
            if (len == 8 && (float)(int8_t)data[6] > cfg_.max_temperature) {
                fault(ERR_TEMPERATURE, a, ZROB_TEXT("motor above the temperature limit"));
                return;
            }
            break;
        }
    }
}

void Board::command(uint8_t arm, float angle, float velocity) {
    const MotorSetup& m = cfg_.motor[arm];
    if (!(angle == angle) || !(velocity == velocity)) {  // NaN
        fault(ERR_INTERNAL, arm, ZROB_TEXT("setpoint not finite"));
        return;
    }
    if (!within(angle, cfg_.min_angle, cfg_.max_angle) || fabsf(velocity) > cfg_.max_velocity * (1.0f + TOL)) {
        fault(ERR_LIMIT, arm, ZROB_TEXT("setpoint outside the board's limits"));
        return;
    }
    MitFields f = gains_[arm];
    f.position = float_to_uint(arm_to_motor(arm, angle), -m.lim.p_max, m.lim.p_max, 16);
    f.velocity = float_to_uint((float)m.direction * velocity, -m.lim.v_max, m.lim.v_max, 12);
    uint8_t data[8];
    mit_pack_fields(f, data);
    cmd_angle_[arm] = angle;
    cmd_velocity_[arm] = velocity;
    if (!io_.can_send(m.can_id, data)) {
        fault(ERR_MOTOR, arm, ZROB_TEXT("CAN frame not sent: no motor acknowledges"));
    }
}

void Board::tick(uint32_t deadline) {
    if (state_ != STATE_RUNNING) {  // done (or a new plan loaded): hold the last setpoint
        for (uint8_t a = 0; a < cfg_.n_arms && motors_on_; ++a) command(a, cmd_angle_[a], 0.0f);
        return;
    }
    if ((int32_t)(deadline - run_at_) < 0) {  // lead-in: ramp to the plan's first angle
        for (uint8_t a = 0; a < cfg_.n_arms && motors_on_; ++a) {
            if (!ramp_known_[a]) {
                if (!replied_[a]) continue;  // motor mode entered, position not reported yet
                float lo = cfg_.min_angle, hi = cfg_.max_angle, x = measured_[a];
                ramp_from_[a] = x < lo ? lo : (x > hi ? hi : x);
                ramp_t0_[a] = deadline;
                ramp_known_[a] = true;
            }
            // straight to the first angle by run_at_; too far for the delay -> limit fault
            float span = (float)(run_at_ - ramp_t0_[a]);
            float left = (float)(run_at_ - deadline);
            float d = target_[a] - ramp_from_[a];
            command(a, target_[a] - d * left / span, d / span * 1e6f);
        }
        return;
    }
    float t = run_.t_begin + (float)(deadline - run_at_) * 1e-6f;
    bool last = t >= run_.t_end;
    if (last) t = run_.t_end;
    for (uint8_t a = 0; a < cfg_.n_arms && motors_on_; ++a) {
        ArmState s = plan_at(a, t);
        command(a, s.angle, s.velocity);
    }
    if (!motors_on_) return;  // a limit fault
    uint8_t body[SHORT_BODY];
    if (!started_) {
        started_ = true;
        send(MSG_STARTED, body, build_u32(body, run_at_));
    }
    if ((int32_t)(deadline - next_tel_) >= 0) {
        send(MSG_TELEMETRY, body, build_telemetry(body, deadline, measured_, cfg_.n_arms));
        next_tel_ += cfg_.telemetry_us;
    }
    if (last) {
        state_ = STATE_DONE;
        send(MSG_DONE, body, build_done(body, deadline, overruns_, max_loop_us_));
    }
}

void Board::poll() {
    if (!can_ok_) return;  // no CAN controller: nothing to read, the motors were never started
    read_replies();
    if (!motors_on_) return;
    uint32_t now = io_.micros();
    if (run_.watchdog_ms && now - last_ping_ > (uint32_t)run_.watchdog_ms * 1000u) {
        fault(ERR_HEARTBEAT, 0xFF, ZROB_TEXT("heartbeat lost"));
        return;
    }
    for (uint8_t a = 0; a < cfg_.n_arms; ++a) {
        if (now - last_reply_[a] > cfg_.reply_timeout_us) {
            fault(ERR_MOTOR, a, ZROB_TEXT("motor does not reply"));
            return;
        }
    }
    if ((int32_t)(now - next_tick_) < 0) return;
    uint32_t deadline = next_tick_;
    if (now - deadline > cfg_.max_lag_us) {
        fault(ERR_OVERRUN, 0xFF, ZROB_TEXT("control loop overrun"));
        return;
    }
    tick(deadline);
    next_tick_ += cfg_.control_us;
    uint32_t end = io_.micros();
    if ((int32_t)(end - next_tick_) >= 0) ++overruns_;  // the next tick is late already
    uint32_t took = end - now;
    if (took > max_loop_us_) max_loop_us_ = (uint16_t)(took > 65535u ? 65535u : took);
}

}  // namespace zrob
