// Message bodies of docs/protocol.md: parsers of the host -> board bodies and builders
// of the board -> host bodies, exactly like the functions of zrob_imrl.robot.protocol.
// The board's state machine (plan assembly, ACK/NACK, resend memory) is board.h.
#ifndef ZROB_MESSAGES_H
#define ZROB_MESSAGES_H

#include <stddef.h>
#include <stdint.h>

#include "frame.h"
#include "trajectory.h"

namespace zrob {

#ifndef ZROB_MAX_ARMS
#if defined(__AVR__)
#define ZROB_MAX_ARMS 2  // the two ZRob arms; RAM is scarce
#else
#define ZROB_MAX_ARMS 4
#endif
#endif
const uint8_t MAX_ARMS = ZROB_MAX_ARMS;  // PLAN_BEGIN hold[] the parser can hold
// Longest bodies the board builds (buffers on an AVR's small stack are sized by these).
const size_t READY_BODY = 4 + 32, ERROR_BODY = 2 + 48, SHORT_BODY = 1 + 4 + 2 + 4 * MAX_ARMS;

enum NackReason {
    NACK_UNKNOWN_TYPE = 1, NACK_BAD_LENGTH = 2, NACK_STATE = 3, NACK_PLAN = 4,
    NACK_LIMITS = 5, NACK_TOO_LARGE = 6
};
enum ErrorCode {
    ERR_LIMIT = 1, ERR_HEARTBEAT = 2, ERR_MOTOR = 3, ERR_TEMPERATURE = 4, ERR_INTERNAL = 5, ERR_OVERRUN = 6
};
enum BoardState { STATE_IDLE = 0, STATE_LOADED = 1, STATE_RUNNING = 2, STATE_DONE = 3, STATE_FAULT = 4 };

enum ParseStatus {
    PARSE_OK = 0,
    PARSE_BAD_LENGTH = 2,     // where the Python parser raises FrameError (NACK reason 2)
    PARSE_TOO_MANY_ARMS = 7   // valid per protocol, more arms than MAX_ARMS
};

struct PlanBegin {
    uint8_t n_arms;
    uint16_t n_strokes;
    float duration;
    float hold[MAX_ARMS];
};
struct PlanStrokes {
    uint16_t first;
    uint8_t count;  // <= STROKES_PER_FRAME
    Stroke strokes[STROKES_PER_FRAME];
};
struct PlanEnd {
    uint16_t n_strokes;
    uint16_t crc;
};
struct StartCmd {
    float t_begin, t_end;
    uint16_t delay_ms, watchdog_ms;
};

// true for the message types a host may send (others get NACK reason 1)
bool is_host_type(uint8_t type);

ParseStatus parse_plan_begin(const uint8_t* body, size_t len, PlanBegin* out);
ParseStatus parse_plan_strokes(const uint8_t* body, size_t len, PlanStrokes* out);
ParseStatus parse_plan_end(const uint8_t* body, size_t len, PlanEnd* out);
ParseStatus parse_start(const uint8_t* body, size_t len, StartCmd* out);
// t0, duration, f_r, f_l, A_r, A_l, B_r, B_l, phase
ParseStatus parse_plan_roll(const uint8_t* body, size_t len, Roll* out);
// body without payload (HELLO, PING, STOP, STATUS_REQ): the Python board ignores extra
// bytes, so does this (always PARSE_OK); kept for symmetry.

// One 17-byte stroke record (also used for the PLAN_END CRC over all records).
void pack_stroke(const Stroke& s, uint8_t out[STROKE_SIZE]);
void unpack_stroke(const uint8_t* in, Stroke* s);

// Board -> host bodies into `out` (at least MAX_BODY bytes); return the body length.
size_t build_ack(uint8_t* out, uint8_t type_acked);
size_t build_nack(uint8_t* out, uint8_t type_nacked, uint8_t reason);
// Texts (name, error text) are ZROB_TEXT constants (text.h): in flash on an AVR.
size_t build_ready(uint8_t* out, uint8_t n_arms, uint16_t max_strokes, const char* name);  // name <= 32 chars used
size_t build_u32(uint8_t* out, uint32_t value);  // PONG, STARTED
size_t build_done(uint8_t* out, uint32_t micros, uint16_t overruns, uint16_t max_loop_us);
size_t build_telemetry(uint8_t* out, uint32_t micros, const float* angles, uint8_t n_arms);
size_t build_error(uint8_t* out, uint8_t code, uint8_t arm, const char* text);  // text <= 48 chars used
size_t build_status(uint8_t* out, uint8_t state, uint32_t micros, uint16_t dropped, const float* angles,
                    uint8_t n_arms);

}  // namespace zrob

#endif
