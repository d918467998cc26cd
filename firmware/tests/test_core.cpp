// Hand-written unit tests of the portable core (the shared vectors are in test_vectors.cpp).
#include <math.h>
#include <string.h>

#include "cobs.h"
#include "crc16.h"
#include "frame.h"
#include "mit.h"
#include "runner.h"
#include "trajectory.h"

using namespace zrob;

TEST(crc16_check_value) {
    const char* s = "123456789";
    CHECK(crc16((const uint8_t*)s, 9) == 0x29B1);
    CHECK(crc16((const uint8_t*)s, 0) == 0xFFFF);
    uint16_t c = crc16_update(CRC16_INIT, (const uint8_t*)s, 4);
    CHECK(crc16_update(c, (const uint8_t*)s + 4, 5) == 0x29B1);
}

TEST(cobs_roundtrip_and_no_zeros) {
    uint8_t raw[300], enc[310], dec[310];
    for (int n = 0; n <= 300; n += 7) {
        for (int i = 0; i < n; ++i) raw[i] = (uint8_t)((i * 37 + n) % 5 == 0 ? 0 : i * 13 + 1);
        size_t m = cobs_encode(raw, n, enc, sizeof enc);
        CHECK(m > 0 && m <= cobs_max_encoded(n));
        for (size_t i = 0; i < m; ++i) CHECK(enc[i] != 0);
        size_t k = 0;
        CHECK(cobs_decode(enc, m, dec, &k));
        CHECK(k == (size_t)n && memcmp(dec, raw, n) == 0);
        // in place
        CHECK(cobs_decode(enc, m, enc, &k));
        CHECK(k == (size_t)n && memcmp(enc, raw, n) == 0);
    }
}

TEST(cobs_encode_respects_capacity) {
    uint8_t raw[10] = {1, 2, 3, 0, 5, 6, 7, 8, 9, 10}, enc[16];
    CHECK(cobs_encode(raw, 10, enc, 11) == 11);
    CHECK(cobs_encode(raw, 10, enc, 10) == 0);
    CHECK(cobs_encode(raw, 0, enc, 1) == 1 && enc[0] == 1);
    CHECK(cobs_encode(raw, 0, enc, 0) == 0);
}

TEST(frame_roundtrip_max_body) {
    uint8_t body[MAX_BODY], wire[MAX_FRAME];
    for (size_t i = 0; i < MAX_BODY; ++i) body[i] = (uint8_t)i;
    size_t n = frame_encode(0x11, 42, body, MAX_BODY, wire, sizeof wire);
    CHECK(n > 0 && n <= MAX_FRAME && wire[n - 1] == 0);
    Frame f;
    CHECK(frame_decode(wire, n - 1, &f) == FRAME_OK);
    CHECK(f.type == 0x11 && f.seq == 42 && f.body_len == MAX_BODY && memcmp(f.body, body, MAX_BODY) == 0);
    CHECK(frame_encode(0x11, 42, body, MAX_BODY + 1, wire, sizeof wire) == 0);
    CHECK(frame_encode(0x11, 42, body, 10, wire, 5) == 0);
}

TEST(frame_crc_error) {
    uint8_t body[3] = {1, 2, 3}, wire[16];
    size_t n = frame_encode(0x20, 1, body, 3, wire, sizeof wire);
    wire[2] ^= 0x04;  // stays non-zero
    Frame f;
    CHECK(frame_decode(wire, n - 1, &f) == FRAME_CRC);
}

TEST(deframer_drops_noise_and_counts) {
    Deframer d;
    Frame f;
    const char* noise = "\x13\xfe boot\r\n";
    int got = 0;
    for (const char* p = noise; *p; ++p) got += d.feed((uint8_t)*p, &f);
    got += d.feed(0, &f);
    CHECK(got == 0 && d.dropped == 1);
    uint8_t wire[16];
    size_t n = frame_encode(MSG_PING, 9, 0, 0, wire, sizeof wire);
    for (size_t i = 0; i < n; ++i) got += d.feed(wire[i], &f);
    CHECK(got == 1 && f.type == MSG_PING && f.seq == 9 && f.body_len == 0 && d.frames == 1);
    for (int i = 0; i < 500; ++i) d.feed(0x55, &f);
    d.feed(0, &f);
    CHECK(d.overlong == 1 && d.dropped == 2);
}

TEST(le_helpers) {
    uint8_t b[4];
    put_f32(b, 1.0f);
    CHECK(b[0] == 0 && b[1] == 0 && b[2] == 0x80 && b[3] == 0x3F);
    CHECK(get_f32(b) == 1.0f);
    put_u32(b, 0xDEADBEEF);
    CHECK(get_u32(b) == 0xDEADBEEF && b[0] == 0xEF);
    put_u16(b, 0x1234);
    CHECK(get_u16(b) == 0x1234 && b[0] == 0x34);
}

TEST(trajectory_single_stroke_shape) {
    Stroke s = {0, 1.0f, 2.0f, 0.5f, 0.25f};  // half period 0.25 s
    ArmState a = evaluate_arm(&s, 1, 0, 0.0f, 1.0f);
    CHECK(fabsf(a.angle - (0.25f - 0.5f)) < 1e-6f && fabsf(a.velocity) < 1e-5f && a.stroke == 0);
    a = evaluate_arm(&s, 1, 0, 0.0f, 0.5f);
    CHECK(fabsf(a.angle - 0.75f) < 1e-6f && a.velocity == 0.0f);
    a = evaluate_arm(&s, 1, 0, 0.0f, 0.875f);  // half way down: tau = -T/4, angle B, fastest
    CHECK(fabsf(a.angle - 0.25f) < 1e-6f && fabsf(a.velocity + 0.5f * 4.0f * 3.14159265f) < 1e-4f);
    a = evaluate_arm(&s, 1, 1, 0.3f, 1.0f);  // other arm: hold
    CHECK(a.angle == 0.3f && a.velocity == 0.0f && a.stroke == -1);
}

TEST(trajectory_bounds) {
    Stroke a = {0, 0.0f, 2.0f, 0.5f, 0.2f}, b = {0, 1.0f, 4.0f, 0.5f, 0.2f};
    // rest between 0.25 and 0.875 -> middle 0.5625
    CHECK(fabsf(stroke_bound(a, b) - 0.5625f) < 1e-6f);
    Stroke c = {0, 0.0f, 10.0f, 0.5f, 0.2f}, d = {0, 0.05f, 10.0f, 0.5f, 0.2f};
    CHECK(fabsf(stroke_bound(c, d) - 0.025f) < 1e-6f);  // equal overlap: midpoint
}

TEST(arm_cursor_matches_evaluate) {
    Stroke s[7] = {{0, 0.0f, 10.0f, 0.5f, 0.2f}, {1, 0.02f, 3.0f, 0.6f, 0.1f}, {0, 0.05f, 10.0f, 0.5f, 0.2f},
                   {0, 0.3f, 2.0f, 0.7f, 0.3f}, {1, 0.5f, 8.0f, 0.45f, 0.4f}, {0, 0.4f, 12.0f, 0.4f, 0.0f},
                   {1, 0.9f, 1.0f, 0.75f, 0.5f}};
    for (uint8_t arm = 0; arm < 2; ++arm) {
        ArmCursor c;
        c.begin(s, 7, arm, 0.1f);
        for (int i = -200; i < 2000; ++i) {
            float t = i * 0.001f;
            ArmState x = c.at(t), y = evaluate_arm(s, 7, arm, 0.1f, t);
            CHECKF(x.stroke == y.stroke && x.angle == y.angle && x.velocity == y.velocity, "arm %d t %g", arm, t);
        }
        ArmState x = c.at(0.0f), y = evaluate_arm(s, 7, arm, 0.1f, 0.0f);  // going back restarts
        CHECK(x.stroke == y.stroke && x.angle == y.angle);
    }
}

TEST(mit_special_and_ties) {
    CHECK(mit_is_special(MIT_ENTER, 8) && mit_is_special(MIT_EXIT, 8) && mit_is_special(MIT_ZERO, 8));
    uint8_t x[8] = {0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFB};
    CHECK(!mit_is_special(x, 8) && !mit_is_special(MIT_ENTER, 7));
    // (0 + 12.5) * 65535 / 25 = 32767.5 -> Python round() gives 32768 (half to even)
    CHECK(float_to_uint(0.0f, -12.5f, 12.5f, 16) == 32768);
    // (0 + 50) * 4095 / 100 = 2047.5 -> 2048
    CHECK(float_to_uint(0.0f, -50.0f, 50.0f, 12) == 2048);
    CHECK(float_to_uint(1e9f, -50.0f, 50.0f, 12) == 4095 && float_to_uint(-1e9f, -50.0f, 50.0f, 12) == 0);
    const MitLimits* lim = mit_limits_for("AK80-9");
    CHECK(lim && lim->t_max == 18.0f && !mit_limits_for("AK99"));
    MitCommand c = {NAN, 0, 0, 0, 0};
    uint8_t out[8] = {0};
    CHECK(!mit_pack(c, *lim, out));
    MitCommand d = {1.0f, -2.0f, 30.0f, 1.5f, 0.5f}, e;
    CHECK(mit_pack(d, *lim, out));
    mit_unpack_command(out, *lim, &e);
    CHECK(fabsf(e.position - 1.0f) < 25.0f / 65535 && fabsf(e.velocity + 2.0f) < 100.0f / 4095 &&
          fabsf(e.kp - 30.0f) < 500.0f / 4095 && fabsf(e.kd - 1.5f) < 5.0f / 4095 &&
          fabsf(e.torque - 0.5f) < 36.0f / 4095);
}
