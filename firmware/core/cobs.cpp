#include "cobs.h"

namespace zrob {

size_t cobs_encode(const uint8_t* in, size_t len, uint8_t* out, size_t cap) {
    if (cap == 0) return 0;
    size_t code_at = 0, o = 1;
    uint8_t code = 1;
    for (size_t i = 0; i < len; ++i) {
        uint8_t b = in[i];
        if (b == 0) {
            out[code_at] = code;
            code_at = o++;
            if (code_at >= cap) return 0;
            code = 1;
        } else {
            if (o >= cap) return 0;
            out[o++] = b;
            ++code;
            if (code == 255) {
                out[code_at] = code;
                code_at = o++;
                if (code_at >= cap) return 0;
                code = 1;
            }
        }
    }
    out[code_at] = code;
    return o;
}

bool cobs_decode(const uint8_t* in, size_t len, uint8_t* out, size_t* out_len) {
    size_t i = 0, o = 0;
    if (len == 0) return false;
    while (i < len) {
        uint8_t code = in[i];
        if (code == 0) return false;
        size_t end = i + code;
        if (end > len) return false;
        for (size_t j = i + 1; j < end; ++j) {
            uint8_t b = in[j];
            if (b == 0) return false;
            out[o++] = b;  // o < j always: safe in place
        }
        i = end;
        if (code != 255 && i < len) out[o++] = 0;
    }
    *out_len = o;
    return true;
}

}  // namespace zrob
