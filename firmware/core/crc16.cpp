#include "crc16.h"

namespace zrob {

// Bitwise (no 512-byte table: RAM/flash matter more than speed on an Uno).
uint16_t crc16_byte(uint16_t crc, uint8_t b) {
    crc ^= (uint16_t)((uint16_t)b << 8);
    for (uint8_t i = 0; i < 8; ++i)
        crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x1021) : (uint16_t)(crc << 1);
    return crc;
}

uint16_t crc16_update(uint16_t crc, const uint8_t* data, size_t len) {
    for (size_t i = 0; i < len; ++i) crc = crc16_byte(crc, data[i]);
    return crc;
}

}  // namespace zrob
