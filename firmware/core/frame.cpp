#include "frame.h"

#include <string.h>

#include "cobs.h"
#include "crc16.h"

namespace zrob {

size_t frame_encode(uint8_t type, uint8_t seq, const uint8_t* body, size_t body_len,
                    uint8_t* out, size_t cap) {
    if (body_len > MAX_BODY) return 0;
    uint8_t raw[MAX_BODY + 4];
    raw[0] = type;
    raw[1] = seq;
    if (body_len) memcpy(raw + 2, body, body_len);
    uint16_t crc = crc16(raw, body_len + 2);
    raw[body_len + 2] = (uint8_t)(crc & 0xFF);
    raw[body_len + 3] = (uint8_t)(crc >> 8);
    if (cap < 2) return 0;
    size_t n = cobs_encode(raw, body_len + 4, out, cap - 1);
    if (n == 0) return 0;
    out[n] = 0;
    return n + 1;
}

FrameStatus frame_decode(uint8_t* block, size_t len, Frame* frame) {
    if (len + 1 > MAX_FRAME) return FRAME_OVERLONG;
    size_t n = 0;
    if (!cobs_decode(block, len, block, &n)) return FRAME_COBS;
    if (n < 4) return FRAME_SHORT;
    uint16_t crc = (uint16_t)(block[n - 2] | ((uint16_t)block[n - 1] << 8));
    if (crc16(block, n - 2) != crc) return FRAME_CRC;
    frame->type = block[0];
    frame->seq = block[1];
    frame->body = block + 2;
    frame->body_len = (uint8_t)(n - 4);
    return FRAME_OK;
}

bool Deframer::feed(uint8_t b, Frame* frame) {
    if (b == 0) {
        bool got = false;
        if (len_ > 0 && len_ <= MAX_FRAME) {  // overlong ones were counted already
            if (frame_decode(buf_, len_, frame) == FRAME_OK) {
                ++frames;
                got = true;
            } else {
                ++dropped;
            }
        }
        len_ = 0;
        return got;
    }
    if (len_ >= MAX_FRAME) {  // garbage: wait for the next delimiter
        if (len_ == MAX_FRAME) {
            ++overlong;
            ++dropped;
            ++len_;
        }
        return false;
    }
    buf_[len_++] = b;
    return false;
}

void put_u16(uint8_t* p, uint16_t v) { p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); }
void put_u32(uint8_t* p, uint32_t v) {
    for (uint8_t i = 0; i < 4; ++i) p[i] = (uint8_t)(v >> (8 * i));
}
void put_f32(uint8_t* p, float v) {
    uint32_t u;
    memcpy(&u, &v, 4);
    put_u32(p, u);
}
uint16_t get_u16(const uint8_t* p) { return (uint16_t)(p[0] | ((uint16_t)p[1] << 8)); }
uint32_t get_u32(const uint8_t* p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
float get_f32(const uint8_t* p) {
    uint32_t u = get_u32(p);
    float v;
    memcpy(&v, &u, 4);
    return v;
}

}  // namespace zrob
