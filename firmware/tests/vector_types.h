// Types of the generated build/vectors.h (tools/vectors_to_header.py).
#ifndef ZROB_VECTOR_TYPES_H
#define ZROB_VECTOR_TYPES_H

#include <stdint.h>

#include "frame.h"
#include "mit.h"
#include "trajectory.h"

#define N_OF(a) (sizeof(a) / sizeof((a)[0]))

struct Bytes {
    const uint8_t* p;
    uint16_t n;
};
struct TrajSample {
    uint8_t arm;
    float t;
    double angle, velocity;  // Python (double) results
};
struct TrajPlanVec {
    const char* name;
    uint8_t n_arms;
    float hold[2];
    const zrob::Stroke* strokes;
    uint16_t n_strokes;
    const TrajSample* samples;
    uint16_t n_samples;
};
struct RollVec {
    const char* name;
    zrob::Roll roll;
    const TrajSample* samples;
    uint16_t n_samples;
};
struct MitCmdVec {
    uint8_t model;
    float cmd[5];
    bool ok;
    uint8_t data[8];
};
struct MitReplyVec {
    uint8_t model;
    uint8_t data[8];
    uint8_t len;
    bool ok;
    uint8_t motor_id;
    double position, velocity, current;
    bool has_temperature;
    int temperature;
    uint8_t error;
};
struct CrcVec {
    Bytes data;
    uint16_t crc;
};
struct CobsVec {
    Bytes raw, enc;
};
struct CobsDecodeVec {
    Bytes enc;
    bool ok;
    Bytes raw;
};
struct EncodeVec {
    uint8_t type, seq;
    Bytes body;
    bool ok;
    Bytes wire;
};
struct DecodeVec {
    Bytes block;
    zrob::FrameStatus status;
    uint8_t type, seq;
    Bytes body;
};
struct FrameVec {
    uint8_t type, seq;
    Bytes body;
};
struct StreamVec {
    Bytes stream;
    const FrameVec* frames;
    uint16_t n_frames;
    uint16_t dropped, overlong;
};

struct MsgParseVec {  // see tools/make_vectors.py message_vectors for the field layout
    uint8_t type;
    Bytes body;
    bool ok;
    uint32_t ints[4];
    uint8_t n_floats;
    float floats[30];
};
struct MsgBuildVec {
    uint8_t type;
    uint32_t ints[4];
    uint8_t n_floats;
    float floats[4];
    const char* text;
    Bytes body;
};

#endif
