// A minimal driver for the Microchip MCP2515 CAN controller on SPI (the usual Arduino
// CAN shield), written from the datasheet (DS20001801): standard 11-bit data frames,
// three transmit buffers, both receive buffers polled through READ STATUS (the INT pin
// is not needed), bit timing computed from the crystal and the bit rate.
#ifndef ZROB_MCP2515_H
#define ZROB_MCP2515_H

#include <stdint.h>

struct CanTiming {   // CNF1..CNF3 register values
    uint8_t cnf1, cnf2, cnf3;
};

// Bit timing for `bitrate` with an `osc_hz` crystal: sample point near 75 %, within the
// datasheet's limits (5..25 time quanta, PS2 >= 2).  False if no exact setting exists
// (1 Mbit/s needs a 16 MHz crystal; 8 MHz shields reach 500 kbit/s).
bool mcp2515_timing(uint32_t osc_hz, uint32_t bitrate, CanTiming* out);

class Mcp2515 {
public:
    explicit Mcp2515(uint8_t cs_pin) : cs_(cs_pin) {}
    // Reset, set the bit timing, accept every frame, enter normal mode.
    // Returns 0 on success, else a short error text for the host (a ZROB_TEXT, in flash).
    const char* begin(uint32_t osc_hz, uint32_t bitrate);
    // Queue one standard data frame; waits up to `wait_us` for a free transmit buffer,
    // then aborts the pending ones (nobody acknowledges them) and returns false.
    bool send(uint16_t id, const uint8_t* data, uint8_t len, uint16_t wait_us);
    // The next received standard data frame, if any.
    bool receive(uint16_t* id, uint8_t* data, uint8_t* len);
    uint8_t error_flags();  // EFLG

private:
    void select();
    void deselect();
    uint8_t read(uint8_t reg);
    void write(uint8_t reg, uint8_t value);
    void modify(uint8_t reg, uint8_t mask, uint8_t value);
    uint8_t status();
    uint8_t cs_;
};

#endif
