// CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor).
// crc16("123456789") == 0x29B1.  Same as zrob_imrl.robot.protocol.crc16.
#ifndef ZROB_CRC16_H
#define ZROB_CRC16_H

#include <stddef.h>
#include <stdint.h>

namespace zrob {

const uint16_t CRC16_INIT = 0xFFFF;

// Continue a CRC over `len` bytes (start with CRC16_INIT).
uint16_t crc16_update(uint16_t crc, const uint8_t* data, size_t len);
uint16_t crc16_byte(uint16_t crc, uint8_t b);
inline uint16_t crc16(const uint8_t* data, size_t len) { return crc16_update(CRC16_INIT, data, len); }

}  // namespace zrob

#endif
