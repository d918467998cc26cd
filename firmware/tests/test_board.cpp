// The board state machine (core/board.cpp) on the host: a clock the test advances,
// serial output decoded frame by frame, CAN frames recorded, motors that echo their
// setpoint.  The same behaviour runs on the chip in firmware/tests/test_loop.py.
#include <math.h>
#include <string.h>

#include "board.h"
#include "crc16.h"
#include "runner.h"

using namespace zrob;

namespace {

const float PI_F = 3.14159265f;

struct SentFrame {
    uint8_t type, seq, len;
    uint8_t body[MAX_BODY];
};
struct CanFrame {
    uint16_t id;
    uint8_t data[8];
    uint32_t us;
};

class FakeIO : public BoardIO {
public:
    FakeIO() : now(0), n_out(0), n_can(0), echo(true), motor_error(0), rx_head(0), rx_tail(0) {}
    uint32_t micros() { return now; }
    void serial_write(const uint8_t* data, size_t len) {
        for (size_t i = 0; i < len; ++i) {
            Frame f;
            if (deframer.feed(data[i], &f) && n_out < 256) {
                SentFrame& s = out[n_out++];
                s.type = f.type;
                s.seq = f.seq;
                s.len = f.body_len;
                memcpy(s.body, f.body, f.body_len);
            }
        }
    }
    bool can_send(uint16_t id, const uint8_t data[8]) {
        if (n_can < 4096) {
            can[n_can].id = id;
            can[n_can].us = now;
            memcpy(can[n_can].data, data, 8);
            ++n_can;
        }
        if (echo) reply(id, data);
        return true;
    }
    bool can_receive(uint16_t* id, uint8_t data[8], uint8_t* len) {
        if (rx_head == rx_tail) return false;
        *id = 0;
        memcpy(data, rx[rx_tail % 64], 8);
        *len = 8;
        ++rx_tail;
        return true;
    }
    // a motor that is where it was told to be
    void reply(uint16_t id, const uint8_t cmd[8]) {
        uint8_t* r = rx[rx_head++ % 64];
        memset(r, 0, 8);
        r[0] = (uint8_t)id;
        if (!mit_is_special(cmd, 8)) {
            r[1] = cmd[0];
            r[2] = cmd[1];
        } else {
            r[1] = 0x80;
        }
        r[6] = 30;
        r[7] = motor_error;
    }
    int count(uint8_t type) const {
        int n = 0;
        for (int i = 0; i < n_out; ++i) n += out[i].type == type;
        return n;
    }
    const SentFrame* last(uint8_t type) const {
        for (int i = n_out - 1; i >= 0; --i)
            if (out[i].type == type) return &out[i];
        return 0;
    }
    uint32_t now;
    Deframer deframer;
    SentFrame out[256];
    int n_out;
    CanFrame can[4096];
    int n_can;
    bool echo;
    uint8_t motor_error;
    uint8_t rx[64][8];
    unsigned rx_head, rx_tail;
};

BoardConfig config() {
    BoardConfig c;
    c.name = "test-board";
    c.n_arms = 2;
    for (uint8_t a = 0; a < 2; ++a) {
        c.motor[a].can_id = (uint8_t)(a + 1);
        c.motor[a].direction = a ? -1 : 1;
        c.motor[a].zero = a ? 0.25f : 0.0f;
        c.motor[a].kp = 40.0f;
        c.motor[a].kd = 1.0f;
        c.motor[a].lim = *mit_limits_for("AK80-6");
    }
    c.min_angle = -0.5f;
    c.max_angle = 1.5f;
    c.max_velocity = 60.0f;
    c.max_temperature = 70.0f;
    c.control_us = 4000;
    c.telemetry_us = 20000;
    c.reply_timeout_us = 20000;
    c.max_lag_us = 20000;
    return c;
}

struct Rig {
    BoardConfig cfg;
    FakeIO io;
    Stroke storage[8];
    Board board;
    uint8_t seq;
    Rig() : cfg(config()), board(cfg, io, storage, 8), seq(0) { board.boot(0); }
    void host(uint8_t type, const uint8_t* body, size_t len, int resend_seq = -1) {
        uint8_t wire[MAX_FRAME];
        uint8_t s = resend_seq >= 0 ? (uint8_t)resend_seq : ++seq;
        size_t n = frame_encode(type, s, body, len, wire, sizeof wire);
        for (size_t i = 0; i < n; ++i) board.feed(wire[i]);
    }
    // the answer to the last host frame: ACK -> 0, NACK -> reason
    int answer() const {
        const SentFrame& f = io.out[io.n_out - 1];
        if (f.type == MSG_ACK) return 0;
        return f.type == MSG_NACK ? f.body[1] : -1;
    }
    void run_until(uint32_t us, uint32_t ping_every = 0, uint32_t ping_until = 0xFFFFFFFF) {
        uint32_t next_ping = io.now;
        while (io.now < us) {
            if (ping_every && io.now >= next_ping && io.now < ping_until) {
                host(MSG_PING, 0, 0);
                next_ping += ping_every;
            }
            board.poll();
            io.now += 100;
        }
    }
};

const Stroke STROKES[3] = {{0, 0.10f, 8.0f, PI_F / 6, PI_F / 12}, {1, 0.15f, 6.0f, PI_F / 5, PI_F / 8},
                           {0, 0.30f, 8.0f, PI_F / 6, PI_F / 12}};

void upload(Rig& r, const Stroke* strokes, uint16_t n) {
    uint8_t b[MAX_BODY];
    b[0] = 2;
    put_u16(b + 1, n);
    put_f32(b + 3, 0.5f);
    put_f32(b + 7, 0.3f);
    put_f32(b + 11, 0.2f);
    r.host(MSG_PLAN_BEGIN, b, 15);
    CHECK(r.answer() == 0);
    put_u16(b, 0);
    b[2] = (uint8_t)n;
    uint16_t crc = CRC16_INIT;
    for (uint16_t i = 0; i < n; ++i) {
        pack_stroke(strokes[i], b + 3 + STROKE_SIZE * i);
        crc = crc16_update(crc, b + 3 + STROKE_SIZE * i, STROKE_SIZE);
    }
    r.host(MSG_PLAN_STROKES, b, 3 + STROKE_SIZE * n);
    CHECK(r.answer() == 0);
    put_u16(b, n);
    put_u16(b + 2, crc);
    r.host(MSG_PLAN_END, b, 4);
}

void start(Rig& r, float t_begin, float t_end, uint16_t delay_ms, uint16_t watchdog_ms, int resend = -1) {
    uint8_t b[12];
    put_f32(b, t_begin);
    put_f32(b + 4, t_end);
    put_u16(b + 8, delay_ms);
    put_u16(b + 10, watchdog_ms);
    r.host(MSG_START, b, 12, resend);
}

int enters(const FakeIO& io) {
    int n = 0;
    for (int i = 0; i < io.n_can; ++i) n += memcmp(io.can[i].data, MIT_ENTER, 8) == 0;
    return n;
}

// the motors' last two frames each: zero torque, then exit motor mode
bool stopped_safely(const FakeIO& io) {
    bool ok = true;
    for (uint16_t id = 1; id <= 2; ++id) {
        int last = -1, before = -1;
        for (int i = 0; i < io.n_can; ++i)
            if (io.can[i].id == id) {
                before = last;
                last = i;
            }
        if (last < 0 || before < 0) return false;
        MitCommand c;
        mit_unpack_command(io.can[before].data, *mit_limits_for("AK80-6"), &c);
        ok = ok && memcmp(io.can[last].data, MIT_EXIT, 8) == 0 && c.kp == 0.0f && c.kd == 0.0f &&
             fabsf(c.torque) < 0.01f;
    }
    return ok;
}

}  // namespace

TEST(board_boots_safe_then_ready) {
    Rig r;
    CHECK(stopped_safely(r.io));
    CHECK(r.io.n_out == 1 && r.io.out[0].type == MSG_READY);
    const SentFrame& f = r.io.out[0];
    CHECK(f.body[0] == PROTOCOL_VERSION && f.body[1] == 2 && get_u16(f.body + 2) == 8);
    CHECK(f.len == 4 + 10 && memcmp(f.body + 4, "test-board", 10) == 0);
    CHECK(r.board.state() == STATE_IDLE && !r.board.motors_active());
}

TEST(board_plays_the_plan_on_its_tick_grid) {
    Rig r;
    upload(r, STROKES, 3);
    CHECK(r.answer() == 0 && r.board.state() == STATE_LOADED);
    r.io.now = 1000000;
    int can0 = r.io.n_can;
    start(r, 0.0f, 0.4f, 50, 0);  // the host's lead-in: 50 ms to ramp to the first angle
    CHECK(r.answer() == 0 && enters(r.io) == 2);
    r.run_until(1000000 + 50000 + 400000 + 8000);
    const SentFrame* err = r.io.last(MSG_ERROR);
    CHECKF(!err, "ERROR %d arm %d: %.*s", err ? err->body[0] : 0, err ? err->body[1] : 0, err ? err->len - 2 : 0,
           err ? (const char*)err->body + 2 : "");
    const SentFrame* st = r.io.last(MSG_STARTED);
    CHECK(st && get_u32(st->body) == 1050000);
    const SentFrame* done = r.io.last(MSG_DONE);
    CHECK(done && get_u32(done->body) == 1450000 && get_u16(done->body + 4) == 0);
    CHECK(r.board.state() == STATE_DONE && r.board.motors_active());
    CHECK(r.io.count(MSG_TELEMETRY) == 21);  // 0, 20, ..., 400 ms
    // every playback setpoint equals the trajectory at its tick, mapped to the motor
    const MitLimits& lim = *mit_limits_for("AK80-6");
    int checked = 0;
    for (int i = can0; i < r.io.n_can; ++i) {
        const CanFrame& c = r.io.can[i];
        if (mit_is_special(c.data, 8) || c.us < 1050000 || c.us > 1450000) continue;
        uint8_t arm = (uint8_t)(c.id - 1);
        CHECKF((c.us - 1050000) % 4000 < 200, "setpoint at %u us is off the grid", c.us);
        float t = (float)((c.us - 1050000) / 4000) * 0.004f;
        ArmState want = evaluate_arm(STROKES, 3, arm, arm ? 0.2f : 0.3f, t);
        MitCommand got;
        mit_unpack_command(c.data, lim, &got);
        float motor = r.cfg.motor[arm].zero + (float)r.cfg.motor[arm].direction * want.angle;
        CHECKF(fabsf(got.position - motor) < 4e-4f, "arm %d t %.3f: %f vs %f", arm, t, got.position, motor);
        CHECK(fabsf(got.velocity - (float)r.cfg.motor[arm].direction * want.velocity) < 0.04f);
        CHECK(fabsf(got.kp - 40.0f) < 0.07f && fabsf(got.kd - 1.0f) < 0.002f);
        ++checked;
    }
    CHECK(checked == 2 * 101);
    // telemetry reports the motor (echo) angle mapped back to the arm
    CHECK(fabsf(r.board.measured_angle(1) - (PI_F / 8 + PI_F / 5)) < 1e-3f);
    // STOP: safe, idle
    r.host(MSG_STOP, 0, 0);
    CHECK(r.answer() == 0 && stopped_safely(r.io) && r.board.state() == STATE_IDLE);
}

TEST(board_resend_is_answered_but_not_executed_twice) {
    Rig r;
    upload(r, STROKES, 3);
    r.io.now = 5000;
    start(r, 0.0f, 0.4f, 50, 0);
    uint8_t seq = r.seq;
    start(r, 0.0f, 0.4f, 50, 0, seq);  // the host missed the ACK and resends
    CHECK(r.io.count(MSG_ACK) == 3 + 2 && r.answer() == 0 && r.io.out[r.io.n_out - 1].seq == seq);
    CHECK(enters(r.io) == 2);
}

TEST(board_refusals_carry_the_protocol_reasons) {
    Rig r;
    uint8_t b[MAX_BODY] = {0};
    r.host(0x33, b, 0);
    CHECK(r.answer() == NACK_UNKNOWN_TYPE);
    r.host(MSG_PLAN_BEGIN, b, 3);
    CHECK(r.answer() == NACK_BAD_LENGTH);
    start(r, 0.0f, 0.4f, 50, 0);
    CHECK(r.answer() == NACK_STATE);  // nothing loaded
    b[0] = 2;
    put_u16(b + 1, 9);  // more than the 8 the board holds
    r.host(MSG_PLAN_BEGIN, b, 15);
    CHECK(r.answer() == NACK_TOO_LARGE);
    upload(r, STROKES, 3);
    CHECK(r.answer() == 0);
    // an index missing
    put_u16(b + 1, 3);
    r.host(MSG_PLAN_BEGIN, b, 15);
    put_u16(b, 0);
    b[2] = 2;
    pack_stroke(STROKES[0], b + 3);
    pack_stroke(STROKES[1], b + 3 + STROKE_SIZE);
    r.host(MSG_PLAN_STROKES, b, 3 + 2 * STROKE_SIZE);
    put_u16(b, 3);
    put_u16(b + 2, 0);
    r.host(MSG_PLAN_END, b, 4);
    CHECK(r.answer() == NACK_PLAN);
    // outside Table 1 (f = 20 Hz) and outside the angle limits (B + A above max_angle)
    Stroke fast[1] = {{0, 0.1f, 20.0f, PI_F / 6, PI_F / 12}};
    upload(r, fast, 1);
    CHECK(r.answer() == NACK_LIMITS);
    r.cfg.max_angle = 0.5f;
    upload(r, STROKES, 3);
    CHECK(r.answer() == NACK_LIMITS);
    r.cfg.max_angle = 1.5f;
    // running: no new plan
    upload(r, STROKES, 3);
    start(r, 0.0f, 0.4f, 50, 0);
    b[0] = 2;
    put_u16(b + 1, 1);
    r.host(MSG_PLAN_BEGIN, b, 15);
    CHECK(r.answer() == NACK_STATE);
}

TEST(board_heartbeat_watchdog_stops_the_motors) {
    Rig r;
    upload(r, STROKES, 3);
    start(r, 0.0f, 2.0f, 50, 100);
    r.run_until(300000, 50000, 250000);  // PINGs at 0, 50, ..., 200 ms; none after
    CHECK(r.board.state() == STATE_RUNNING);
    r.run_until(310000);
    const SentFrame* e = r.io.last(MSG_ERROR);
    CHECK(e && e->body[0] == ERR_HEARTBEAT && e->body[1] == 0xFF);
    CHECK(r.board.state() == STATE_FAULT && !r.board.motors_active() && stopped_safely(r.io));
    // judged on the board's clock: 100 ms after the last PING at 200 ms
    int exit_at = -1;
    for (int i = 0; i < r.io.n_can; ++i)
        if (memcmp(r.io.can[i].data, MIT_EXIT, 8) == 0) exit_at = (int)r.io.can[i].us;
    CHECKF(exit_at > 300000 && exit_at <= 300200, "exit at %d us", exit_at);
    start(r, 0.0f, 2.0f, 50, 100);
    CHECK(r.answer() == NACK_STATE);  // fault until the next plan
}

TEST(board_motor_error_and_silence_stop_both_motors) {
    Rig r;
    upload(r, STROKES, 3);
    start(r, 0.0f, 1.0f, 50, 0);
    r.run_until(100000);
    r.io.motor_error = 2;  // over current
    r.run_until(110000);
    const SentFrame* e = r.io.last(MSG_ERROR);
    CHECK(e && e->body[0] == ERR_MOTOR && e->body[1] == 0);
    CHECK(e && e->len > 2 && memcmp(e->body + 2, "motor: over current", 19) == 0);
    CHECK(stopped_safely(r.io) && r.board.state() == STATE_FAULT);

    Rig q;
    upload(q, STROKES, 3);
    start(q, 0.0f, 1.0f, 50, 0);
    q.run_until(100000);
    q.io.echo = false;  // both motors go quiet at 100 ms
    q.run_until(117000);  // last reply read at 98.1 ms (the tick at 98 ms)
    CHECK(q.board.state() == STATE_RUNNING);
    q.run_until(125000);
    e = q.io.last(MSG_ERROR);
    CHECK(e && e->body[0] == ERR_MOTOR && q.board.state() == STATE_FAULT && stopped_safely(q.io));
}

TEST(board_plays_a_roll_and_checks_it) {
    Rig r;
    uint8_t b[40];
    const float roll[9] = {0.1f, 0.8f, 10.0f, 8.0f, 0.5f, 0.45f, 0.3f, 0.25f, PI_F};
    uint8_t begin[15] = {2, 0, 0};
    put_f32(begin + 3, 1.0f);
    put_f32(begin + 7, 0.0f);
    put_f32(begin + 11, 0.0f);
    for (int k = 0; k < 9; ++k) put_f32(b + 4 * k, roll[k]);
    // a roll is the whole plan: not after strokes were announced
    uint8_t with_strokes[15];
    memcpy(with_strokes, begin, 15);
    put_u16(with_strokes + 1, 2);
    r.host(MSG_PLAN_BEGIN, with_strokes, 15);
    r.host(MSG_PLAN_ROLL, b, 36);
    CHECK(r.answer() == NACK_PLAN);
    r.host(MSG_PLAN_BEGIN, begin, 15);
    r.host(MSG_PLAN_ROLL, b, 35);
    CHECK(r.answer() == NACK_BAD_LENGTH);
    r.host(MSG_PLAN_ROLL, b, 36);
    CHECK(r.answer() == 0);
    uint8_t end[4];
    put_u16(end, 0);
    put_u16(end + 2, (uint16_t)(crc16(b, 36) ^ 1));
    r.host(MSG_PLAN_END, end, 4);
    CHECK(r.answer() == NACK_PLAN);  // CRC of the roll body
    put_u16(end + 2, crc16(b, 36));
    r.host(MSG_PLAN_END, end, 4);
    CHECK(r.answer() == 0 && r.board.state() == STATE_LOADED);
    start(r, 0.0f, 1.0f, 50, 0);
    r.run_until(50000 + 1000000 + 8000);
    CHECK(r.io.last(MSG_DONE) != 0);
    Roll want;
    parse_plan_roll(b, 36, &want);
    int checked = 0;
    for (int i = 0; i < r.io.n_can; ++i) {
        const CanFrame& c = r.io.can[i];
        if (mit_is_special(c.data, 8) || c.us < 50000 || c.us > 1050000) continue;
        uint8_t arm = (uint8_t)(c.id - 1);
        float t = (float)((c.us - 50000) / 4000) * 0.004f;
        ArmState s = roll_eval(want, arm, t);
        MitCommand got;
        mit_unpack_command(c.data, *mit_limits_for("AK80-6"), &got);
        float motor = r.cfg.motor[arm].zero + (float)r.cfg.motor[arm].direction * s.angle;
        CHECKF(fabsf(got.position - motor) < 4e-4f, "arm %d t %.3f", arm, t);
        ++checked;
    }
    CHECK(checked == 2 * 251);
    // f_r = 16 Hz is outside Table 1's roll range
    put_f32(b + 8, 16.0f);
    r.host(MSG_PLAN_BEGIN, begin, 15);
    r.host(MSG_PLAN_ROLL, b, 36);
    put_u16(end + 2, crc16(b, 36));
    r.host(MSG_PLAN_END, end, 4);
    CHECK(r.answer() == NACK_LIMITS);
}
