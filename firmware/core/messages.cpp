#include "messages.h"

#include "text.h"

namespace zrob {

bool is_host_type(uint8_t t) {
    return t == MSG_HELLO || t == MSG_PING || t == MSG_PLAN_BEGIN || t == MSG_PLAN_STROKES ||
           t == MSG_PLAN_END || t == MSG_PLAN_ROLL || t == MSG_START || t == MSG_STOP || t == MSG_STATUS_REQ;
}

ParseStatus parse_plan_begin(const uint8_t* b, size_t len, PlanBegin* out) {
    if (len < 7) return PARSE_BAD_LENGTH;
    uint8_t n_arms = b[0];
    if (len != 7 + 4 * (size_t)n_arms) return PARSE_BAD_LENGTH;
    if (n_arms > MAX_ARMS) return PARSE_TOO_MANY_ARMS;
    out->n_arms = n_arms;
    out->n_strokes = get_u16(b + 1);
    out->duration = get_f32(b + 3);
    for (uint8_t i = 0; i < n_arms; ++i) out->hold[i] = get_f32(b + 7 + 4 * i);
    return PARSE_OK;
}

void unpack_stroke(const uint8_t* in, Stroke* s) {
    s->arm = in[0];
    s->time = get_f32(in + 1);
    s->f = get_f32(in + 5);
    s->A = get_f32(in + 9);
    s->B = get_f32(in + 13);
}

void pack_stroke(const Stroke& s, uint8_t out[STROKE_SIZE]) {
    out[0] = s.arm;
    put_f32(out + 1, s.time);
    put_f32(out + 5, s.f);
    put_f32(out + 9, s.A);
    put_f32(out + 13, s.B);
}

ParseStatus parse_plan_strokes(const uint8_t* b, size_t len, PlanStrokes* out) {
    if (len < 3) return PARSE_BAD_LENGTH;
    uint8_t count = b[2];
    if (count > STROKES_PER_FRAME) return PARSE_BAD_LENGTH;
    if (len != 3 + STROKE_SIZE * count) return PARSE_BAD_LENGTH;
    out->first = get_u16(b);
    out->count = count;
    for (uint8_t i = 0; i < count; ++i) unpack_stroke(b + 3 + STROKE_SIZE * i, &out->strokes[i]);
    return PARSE_OK;
}

ParseStatus parse_plan_end(const uint8_t* b, size_t len, PlanEnd* out) {
    if (len != 4) return PARSE_BAD_LENGTH;
    out->n_strokes = get_u16(b);
    out->crc = get_u16(b + 2);
    return PARSE_OK;
}

ParseStatus parse_start(const uint8_t* b, size_t len, StartCmd* out) {
    if (len != 12) return PARSE_BAD_LENGTH;
    out->t_begin = get_f32(b);
    out->t_end = get_f32(b + 4);
    out->delay_ms = get_u16(b + 8);
    out->watchdog_ms = get_u16(b + 10);
    return PARSE_OK;
}

ParseStatus parse_plan_roll(const uint8_t* b, size_t len, Roll* out) {
    if (len != ROLL_SIZE) return PARSE_BAD_LENGTH;
    out->t0 = get_f32(b);
    out->duration = get_f32(b + 4);
    out->f[0] = get_f32(b + 8);
    out->f[1] = get_f32(b + 12);
    out->A[0] = get_f32(b + 16);
    out->A[1] = get_f32(b + 20);
    out->B[0] = get_f32(b + 24);
    out->B[1] = get_f32(b + 28);
    out->phase = get_f32(b + 32);
    return PARSE_OK;
}

// ASCII as Python's encode("ascii", "replace"): non-ASCII bytes become '?'
static size_t put_text(uint8_t* out, const char* text, size_t max) {
    size_t n = 0;
    if (!text) return 0;
    while (n < max && text_at(text, n)) {
        uint8_t c = (uint8_t)text_at(text, n);
        out[n] = c < 0x80 ? c : (uint8_t)'?';
        ++n;
    }
    return n;
}

size_t build_ack(uint8_t* out, uint8_t type_acked) {
    out[0] = type_acked;
    return 1;
}

size_t build_nack(uint8_t* out, uint8_t type_nacked, uint8_t reason) {
    out[0] = type_nacked;
    out[1] = reason;
    return 2;
}

size_t build_ready(uint8_t* out, uint8_t n_arms, uint16_t max_strokes, const char* name) {
    out[0] = PROTOCOL_VERSION;
    out[1] = n_arms;
    put_u16(out + 2, max_strokes);
    return 4 + put_text(out + 4, name, 32);
}

size_t build_u32(uint8_t* out, uint32_t value) {
    put_u32(out, value);
    return 4;
}

size_t build_done(uint8_t* out, uint32_t micros, uint16_t overruns, uint16_t max_loop_us) {
    put_u32(out, micros);
    put_u16(out + 4, overruns);
    put_u16(out + 6, max_loop_us);
    return 8;
}

size_t build_telemetry(uint8_t* out, uint32_t micros, const float* angles, uint8_t n_arms) {
    put_u32(out, micros);
    for (uint8_t i = 0; i < n_arms; ++i) put_f32(out + 4 + 4 * i, angles[i]);
    return 4 + 4 * (size_t)n_arms;
}

size_t build_error(uint8_t* out, uint8_t code, uint8_t arm, const char* text) {
    out[0] = code;
    out[1] = arm;
    return 2 + put_text(out + 2, text, 48);
}

size_t build_status(uint8_t* out, uint8_t state, uint32_t micros, uint16_t dropped, const float* angles,
                    uint8_t n_arms) {
    out[0] = state;
    put_u32(out + 1, micros);
    put_u16(out + 5, dropped);
    for (uint8_t i = 0; i < n_arms; ++i) put_f32(out + 7 + 4 * i, angles[i]);
    return 7 + 4 * (size_t)n_arms;
}

}  // namespace zrob
