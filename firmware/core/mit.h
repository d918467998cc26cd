// CubeMars AK-series MIT mode packing, exactly like zrob_imrl.robot.mit (same field
// layout, same clipping, float_to_uint rounding half to even like Python's round()).
// Computed in float: values within float32 rounding of a .5 tie may differ by one LSB
// from the Python (double) result; the shared vectors exclude those.
#ifndef ZROB_MIT_H
#define ZROB_MIT_H

#include <stddef.h>
#include <stdint.h>

namespace zrob {

struct MitLimits {
    float p_max, v_max, t_max, kp_min, kp_max, kd_min, kd_max;
};

struct MitModel {
    const char* name;
    MitLimits lim;
};

extern const MitModel MIT_MODELS[];
extern const uint8_t MIT_N_MODELS;
// Limits of a model by name ("AK80-9", ...); null if unknown.
const MitLimits* mit_limits_for(const char* model);

struct MitCommand {
    float position, velocity, kp, kd, torque;
};

struct MitReply {
    uint8_t motor_id;
    float position, velocity, current;
    bool has_temperature;  // false for 6-byte replies
    int8_t temperature;    // degC
    uint8_t error;
};

extern const uint8_t MIT_ENTER[8];
extern const uint8_t MIT_EXIT[8];
extern const uint8_t MIT_ZERO[8];

uint16_t float_to_uint(float x, float lo, float hi, uint8_t bits);
float uint_to_float(uint16_t u, float lo, float hi, uint8_t bits);

// 8 data bytes of a command; false (out untouched) for a non-finite value.
bool mit_pack(const MitCommand& cmd, const MitLimits& lim, uint8_t out[8]);

// The same frame from already converted fields (float_to_uint of each).  A 16 MHz AVR
// needs ~120 us per float_to_uint, so a streaming loop with constant gains converts
// kp, kd and torque once and only position and velocity per setpoint.
struct MitFields {
    uint16_t position, velocity, kp, kd, torque;
};
void mit_pack_fields(const MitFields& f, uint8_t out[8]);
// Inverse of mit_pack.
void mit_unpack_command(const uint8_t data[8], const MitLimits& lim, MitCommand* cmd);
// Position (rad) of a 6- or 8-byte reply: the one field a position loop needs.
float mit_reply_position(const uint8_t* data, const MitLimits& lim);
// A 6- or 8-byte reply; false for any other length.
bool mit_unpack_reply(const uint8_t* data, size_t len, const MitLimits& lim, MitReply* r);
bool mit_is_special(const uint8_t* data, size_t len);

}  // namespace zrob

#endif
