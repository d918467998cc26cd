#include "mit.h"

#include <math.h>
#include <string.h>

namespace zrob {

// robot/mit.py MODELS (kp 0..500, kd 0..5)
const MitModel MIT_MODELS[] = {
    {"AK80-6", {12.5f, 76.0f, 12.0f, 0.0f, 500.0f, 0.0f, 5.0f}},
    {"AK60-6", {12.5f, 45.0f, 15.0f, 0.0f, 500.0f, 0.0f, 5.0f}},
    {"AK80-9", {12.5f, 50.0f, 18.0f, 0.0f, 500.0f, 0.0f, 5.0f}},
    {"AK70-10", {12.5f, 50.0f, 25.0f, 0.0f, 500.0f, 0.0f, 5.0f}},
};
const uint8_t MIT_N_MODELS = sizeof(MIT_MODELS) / sizeof(MIT_MODELS[0]);

const uint8_t MIT_ENTER[8] = {0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFC};
const uint8_t MIT_EXIT[8] = {0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFD};
const uint8_t MIT_ZERO[8] = {0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFE};

const MitLimits* mit_limits_for(const char* model) {
    for (uint8_t i = 0; i < MIT_N_MODELS; ++i)
        if (strcmp(MIT_MODELS[i].name, model) == 0) return &MIT_MODELS[i].lim;
    return 0;
}

// Round half to even (Python's round()), exact for 0 <= y < 2^23.
static uint16_t round_half_even(float y) {
    float fl = floorf(y);
    float d = y - fl;  // exact
    uint32_t n = (uint32_t)fl;
    if (d > 0.5f || (d == 0.5f && (n & 1u))) ++n;
    return (uint16_t)n;
}

uint16_t float_to_uint(float x, float lo, float hi, uint8_t bits) {
    if (x < lo) x = lo;
    if (x > hi) x = hi;
    float y = (x - lo) * (float)((1UL << bits) - 1) / (hi - lo);  // same order as Python
    return round_half_even(y);
}

float uint_to_float(uint16_t u, float lo, float hi, uint8_t bits) {
    return lo + (float)u * (hi - lo) / (float)((1UL << bits) - 1);
}

static bool finite(float x) { return !isnan(x) && !isinf(x); }

bool mit_pack(const MitCommand& c, const MitLimits& lim, uint8_t out[8]) {
    if (!finite(c.position) || !finite(c.velocity) || !finite(c.kp) || !finite(c.kd) || !finite(c.torque))
        return false;
    MitFields f;
    f.position = float_to_uint(c.position, -lim.p_max, lim.p_max, 16);
    f.velocity = float_to_uint(c.velocity, -lim.v_max, lim.v_max, 12);
    f.kp = float_to_uint(c.kp, lim.kp_min, lim.kp_max, 12);
    f.kd = float_to_uint(c.kd, lim.kd_min, lim.kd_max, 12);
    f.torque = float_to_uint(c.torque, -lim.t_max, lim.t_max, 12);
    mit_pack_fields(f, out);
    return true;
}

void mit_pack_fields(const MitFields& f, uint8_t out[8]) {
    uint16_t p = f.position, v = f.velocity, kp = f.kp, kd = f.kd, t = f.torque;
    out[0] = (uint8_t)(p >> 8);
    out[1] = (uint8_t)(p & 0xFF);
    out[2] = (uint8_t)(v >> 4);
    out[3] = (uint8_t)(((v & 0xF) << 4) | (kp >> 8));
    out[4] = (uint8_t)(kp & 0xFF);
    out[5] = (uint8_t)(kd >> 4);
    out[6] = (uint8_t)(((kd & 0xF) << 4) | (t >> 8));
    out[7] = (uint8_t)(t & 0xFF);
}

void mit_unpack_command(const uint8_t d[8], const MitLimits& lim, MitCommand* c) {
    uint16_t p = (uint16_t)((d[0] << 8) | d[1]);
    uint16_t v = (uint16_t)((d[2] << 4) | (d[3] >> 4));
    uint16_t kp = (uint16_t)(((d[3] & 0xF) << 8) | d[4]);
    uint16_t kd = (uint16_t)((d[5] << 4) | (d[6] >> 4));
    uint16_t t = (uint16_t)(((d[6] & 0xF) << 8) | d[7]);
    c->position = uint_to_float(p, -lim.p_max, lim.p_max, 16);
    c->velocity = uint_to_float(v, -lim.v_max, lim.v_max, 12);
    c->kp = uint_to_float(kp, lim.kp_min, lim.kp_max, 12);
    c->kd = uint_to_float(kd, lim.kd_min, lim.kd_max, 12);
    c->torque = uint_to_float(t, -lim.t_max, lim.t_max, 12);
}

float mit_reply_position(const uint8_t* d, const MitLimits& lim) {
    return uint_to_float((uint16_t)((d[1] << 8) | d[2]), -lim.p_max, lim.p_max, 16);
}

bool mit_unpack_reply(const uint8_t* d, size_t len, const MitLimits& lim, MitReply* r) {
    if (len != 6 && len != 8) return false;
    uint16_t v = (uint16_t)((d[3] << 4) | (d[4] >> 4));
    uint16_t i = (uint16_t)(((d[4] & 0xF) << 8) | d[5]);
    r->motor_id = d[0];
    r->position = mit_reply_position(d, lim);
    r->velocity = uint_to_float(v, -lim.v_max, lim.v_max, 12);
    r->current = uint_to_float(i, -lim.t_max, lim.t_max, 12);
    r->has_temperature = len == 8;
    r->temperature = len == 8 ? (int8_t)d[6] : 0;
    r->error = len == 8 ? d[7] : 0;
    return true;
}

bool mit_is_special(const uint8_t* d, size_t len) {
    if (len != 8) return false;
    for (uint8_t i = 0; i < 7; ++i)
        if (d[i] != 0xFF) return false;
    return d[7] == 0xFC || d[7] == 0xFD || d[7] == 0xFE;
}

}  // namespace zrob
