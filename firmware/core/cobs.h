// Consistent Overhead Byte Stuffing (Cheshire & Baker), exactly as
// zrob_imrl.robot.protocol.cobs_encode / cobs_decode.
#ifndef ZROB_COBS_H
#define ZROB_COBS_H

#include <stddef.h>
#include <stdint.h>

namespace zrob {

// Worst-case encoded size of `len` raw bytes (no delimiter).
inline size_t cobs_max_encoded(size_t len) { return len + len / 254 + 1; }

// Encode `len` bytes into `out` (capacity `cap`, must not overlap `in`).
// Returns the encoded length, or 0 if it does not fit (an encoding is never empty).
size_t cobs_encode(const uint8_t* in, size_t len, uint8_t* out, size_t cap);

// Decode one block (delimiter excluded).  `out` may equal `in` (in-place decoding);
// the output is never longer than the input.  Returns false for an empty block, a zero
// byte inside it or a truncated block (Python raises FrameError in these cases).
bool cobs_decode(const uint8_t* in, size_t len, uint8_t* out, size_t* out_len);

}  // namespace zrob

#endif
