// Frames of docs/protocol.md:  COBS( type | seq | body | crc_lo crc_hi ) 0x00.
// Mirrors encode_frame / decode_frame / Deframer of zrob_imrl.robot.protocol.
#ifndef ZROB_FRAME_H
#define ZROB_FRAME_H

#include <stddef.h>
#include <stdint.h>

namespace zrob {

const uint8_t PROTOCOL_VERSION = 1;
const size_t MAX_FRAME = 128;  // bytes on the wire, delimiter included
const size_t MAX_BODY = 120;   // body bytes of one frame (encoder limit)
const size_t STROKE_SIZE = 17;
const size_t STROKES_PER_FRAME = 6;
const size_t ROLL_SIZE = 36;  // PLAN_ROLL: 9 x f32

enum MsgType {
    MSG_HELLO = 0x01, MSG_PING = 0x02, MSG_PLAN_BEGIN = 0x10, MSG_PLAN_STROKES = 0x11,
    MSG_PLAN_END = 0x12, MSG_PLAN_ROLL = 0x13, MSG_START = 0x20, MSG_STOP = 0x21, MSG_STATUS_REQ = 0x22,
    MSG_ACK = 0x80, MSG_NACK = 0x81, MSG_READY = 0x82, MSG_PONG = 0x83, MSG_STARTED = 0x84,
    MSG_DONE = 0x85, MSG_TELEMETRY = 0x86, MSG_ERROR = 0x87, MSG_STATUS = 0x88
};

enum FrameStatus {
    FRAME_OK = 0,
    FRAME_OVERLONG = 1,  // block + delimiter longer than MAX_FRAME
    FRAME_COBS = 2,      // empty, zero inside, truncated
    FRAME_SHORT = 3,     // fewer than 4 decoded bytes
    FRAME_CRC = 4        // CRC mismatch
};

struct Frame {
    uint8_t type;
    uint8_t seq;
    const uint8_t* body;  // points into the decoded buffer
    uint8_t body_len;     // up to 122 for the largest accepted block
};

// Wire bytes of one frame, delimiter included, into `out` (capacity `cap`; MAX_FRAME
// always suffices).  Returns the length, or 0 if body_len > MAX_BODY or it does not fit.
size_t frame_encode(uint8_t type, uint8_t seq, const uint8_t* body, size_t body_len,
                    uint8_t* out, size_t cap);

// Decode one block (bytes between delimiters) IN PLACE: `block` is overwritten with the
// raw frame and `frame->body` points into it.
FrameStatus frame_decode(uint8_t* block, size_t len, Frame* frame);

// Splits a byte stream at 0x00, like protocol.Deframer (same drop counting).
class Deframer {
public:
    Deframer() : len_(0), dropped(0), overlong(0), frames(0) {}
    // Feed one byte; true when a frame was decoded into *frame (valid until the next feed).
    bool feed(uint8_t b, Frame* frame);
    void reset() { len_ = 0; }

private:
    uint8_t buf_[MAX_FRAME];
    uint16_t len_;  // MAX_FRAME + 1 = skipping an overlong block
public:
    uint16_t dropped;
    uint16_t overlong;
    uint16_t frames;
};

// Little-endian field helpers (also for AVR, which is little endian, without aliasing).
void put_u16(uint8_t* p, uint16_t v);
void put_u32(uint8_t* p, uint32_t v);
void put_f32(uint8_t* p, float v);
uint16_t get_u16(const uint8_t* p);
uint32_t get_u32(const uint8_t* p);
float get_f32(const uint8_t* p);

}  // namespace zrob

#endif
