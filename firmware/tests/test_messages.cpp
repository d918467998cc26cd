// Message body parsers and builders against the shared vectors (messages.json).
#include <string.h>

#include "crc16.h"
#include "messages.h"
#include "runner.h"
#include "vectors.h"

using namespace zrob;

static bool same(const Bytes& b, const uint8_t* p, size_t n) { return b.n == n && (n == 0 || memcmp(b.p, p, n) == 0); }

TEST(vectors_message_parse) {
    for (size_t i = 0; i < N_OF(MSG_PARSE_VECS); ++i) {
        const MsgParseVec& v = MSG_PARSE_VECS[i];
        const uint8_t* b = v.body.p;
        size_t n = v.body.n;
        ParseStatus st = PARSE_BAD_LENGTH;
        bool fields = false;
        if (v.type == MSG_PLAN_BEGIN) {
            PlanBegin p;
            st = parse_plan_begin(b, n, &p);
            if (st == PARSE_OK) {
                fields = p.n_arms == v.ints[0] && p.n_strokes == v.ints[1] && v.n_floats == 1 + p.n_arms &&
                         p.duration == v.floats[0];
                for (uint8_t k = 0; k < p.n_arms; ++k) fields = fields && p.hold[k] == v.floats[1 + k];
            }
        } else if (v.type == MSG_PLAN_STROKES) {
            PlanStrokes p;
            st = parse_plan_strokes(b, n, &p);
            if (st == PARSE_OK) {
                fields = p.first == v.ints[0] && p.count == v.ints[1] && v.n_floats == 5 * p.count;
                for (uint8_t k = 0; k < p.count; ++k) {
                    const Stroke& s = p.strokes[k];
                    const float* e = v.floats + 5 * k;
                    fields = fields && s.arm == e[0] && s.time == e[1] && s.f == e[2] && s.A == e[3] && s.B == e[4];
                    uint8_t rec[STROKE_SIZE];
                    pack_stroke(s, rec);
                    fields = fields && memcmp(rec, b + 3 + STROKE_SIZE * k, STROKE_SIZE) == 0;
                }
            }
        } else if (v.type == MSG_PLAN_END) {
            PlanEnd p;
            st = parse_plan_end(b, n, &p);
            fields = st == PARSE_OK && p.n_strokes == v.ints[0] && p.crc == v.ints[1];
        } else if (v.type == MSG_START) {
            StartCmd p;
            st = parse_start(b, n, &p);
            fields = st == PARSE_OK && p.t_begin == v.floats[0] && p.t_end == v.floats[1] &&
                     p.delay_ms == v.ints[0] && p.watchdog_ms == v.ints[1];
        } else if (v.type == MSG_PLAN_ROLL) {
            Roll p;
            st = parse_plan_roll(b, n, &p);
            const float got[9] = {p.t0, p.duration, p.f[0], p.f[1], p.A[0], p.A[1], p.B[0], p.B[1], p.phase};
            fields = st == PARSE_OK && v.n_floats == 9;
            for (int k = 0; k < 9 && fields; ++k) fields = got[k] == v.floats[k];
        }
        CHECKF((st == PARSE_OK) == v.ok, "parse %zu (type 0x%02x): status %d", i, v.type, (int)st);
        if (v.ok) CHECKF(fields, "parse %zu (type 0x%02x): fields differ", i, v.type);
    }
}

TEST(vectors_message_build) {
    uint8_t out[MAX_BODY];
    for (size_t i = 0; i < N_OF(MSG_BUILD_VECS); ++i) {
        const MsgBuildVec& v = MSG_BUILD_VECS[i];
        size_t n = 0;
        const uint32_t* a = v.ints;
        switch (v.type) {
            case MSG_ACK: n = build_ack(out, (uint8_t)a[0]); break;
            case MSG_NACK: n = build_nack(out, (uint8_t)a[0], (uint8_t)a[1]); break;
            case MSG_READY: n = build_ready(out, (uint8_t)a[0], (uint16_t)a[1], v.text); break;
            case MSG_PONG:
            case MSG_STARTED: n = build_u32(out, a[0]); break;
            case MSG_DONE: n = build_done(out, a[0], (uint16_t)a[1], (uint16_t)a[2]); break;
            case MSG_TELEMETRY: n = build_telemetry(out, a[0], v.floats, v.n_floats); break;
            case MSG_ERROR: n = build_error(out, (uint8_t)a[0], (uint8_t)a[1], v.text); break;
            case MSG_STATUS: n = build_status(out, (uint8_t)a[0], a[1], (uint16_t)a[2], v.floats, v.n_floats); break;
            default: CHECKF(false, "build %zu: unknown type 0x%02x", i, v.type);
        }
        CHECKF(same(v.body, out, n), "build %zu (type 0x%02x)", i, v.type);
    }
}

TEST(host_types_and_plan_crc) {
    const uint8_t host[] = {0x01, 0x02, 0x10, 0x11, 0x12, 0x13, 0x20, 0x21, 0x22};
    int count = 0;
    for (int t = 0; t < 256; ++t) count += is_host_type((uint8_t)t);
    CHECK(count == 9);
    for (size_t i = 0; i < sizeof host; ++i) CHECK(is_host_type(host[i]));
    // the PLAN_END CRC runs over the 17-byte records in index order, incrementally
    Stroke s[3] = {{0, 0.1f, 5.0f, 0.5f, 0.2f}, {1, 0.2f, 6.0f, 0.6f, 0.3f}, {0, 0.3f, 7.0f, 0.7f, 0.4f}};
    uint8_t all[3 * STROKE_SIZE];
    uint16_t crc = CRC16_INIT;
    for (int i = 0; i < 3; ++i) {
        pack_stroke(s[i], all + STROKE_SIZE * i);
        crc = crc16_update(crc, all + STROKE_SIZE * i, STROKE_SIZE);
    }
    CHECK(crc == crc16(all, sizeof all));
    PlanBegin p;
    uint8_t body[7 + 4 * 5] = {5};
    CHECK(parse_plan_begin(body, sizeof body, &p) == PARSE_TOO_MANY_ARMS);
}
