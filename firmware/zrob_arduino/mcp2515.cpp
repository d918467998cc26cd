#include "mcp2515.h"

#include <Arduino.h>
#include <SPI.h>

#include "text.h"

namespace {

// SPI instructions
const uint8_t I_RESET = 0xC0, I_READ = 0x03, I_WRITE = 0x02, I_MODIFY = 0x05, I_STATUS = 0xA0;
const uint8_t I_LOAD_TX = 0x40, I_RTS = 0x80, I_READ_RX = 0x90;
// registers
const uint8_t R_CANSTAT = 0x0E, R_CANCTRL = 0x0F, R_CNF3 = 0x28, R_CNF2 = 0x29, R_CNF1 = 0x2A;
const uint8_t R_CANINTE = 0x2B, R_CANINTF = 0x2C, R_EFLG = 0x2D, R_RXB0CTRL = 0x60, R_RXB1CTRL = 0x70;
const uint8_t MODE_MASK = 0xE0, MODE_NORMAL = 0x00, MODE_CONFIG = 0x80, ABAT = 0x10;
// READ STATUS bits
const uint8_t ST_RX0 = 0x01, ST_RX1 = 0x02, ST_TXREQ0 = 0x04, ST_TXREQ1 = 0x10, ST_TXREQ2 = 0x40;

const SPISettings SPI_CFG(8000000, MSBFIRST, SPI_MODE0);  // the MCP2515 takes up to 10 MHz

}  // namespace

bool mcp2515_timing(uint32_t osc_hz, uint32_t bitrate, CanTiming* out) {
    for (uint8_t brp = 0; brp < 64; ++brp) {
        uint32_t per_bit = 2u * (brp + 1u) * bitrate;
        if (osc_hz % per_bit) continue;
        uint32_t n = osc_hz / per_bit;  // time quanta per bit
        if (n < 5 || n > 25) continue;
        uint8_t ps2 = (uint8_t)((n + 2) / 4);  // sample point ~75 %
        if (ps2 < 2) ps2 = 2;
        uint8_t rest = (uint8_t)(n - 1 - ps2);  // propagation + phase 1
        uint8_t prop = (uint8_t)(rest / 2);
        uint8_t ps1 = (uint8_t)(rest - prop);
        if (prop > 8) {
            ps1 = (uint8_t)(ps1 + prop - 8);
            prop = 8;
        }
        if (prop < 1 || ps1 < 1 || ps1 > 8 || ps2 > 8) continue;
        out->cnf1 = brp;                                                  // SJW = 1 TQ
        out->cnf2 = (uint8_t)(0x80 | ((ps1 - 1) << 3) | (prop - 1));    // BTLMODE: PS2 from CNF3
        out->cnf3 = (uint8_t)(ps2 - 1);
        return true;
    }
    return false;
}

void Mcp2515::select() {
    SPI.beginTransaction(SPI_CFG);
    digitalWrite(cs_, LOW);
}

void Mcp2515::deselect() {
    digitalWrite(cs_, HIGH);
    SPI.endTransaction();
}

uint8_t Mcp2515::read(uint8_t reg) {
    select();
    SPI.transfer(I_READ);
    SPI.transfer(reg);
    uint8_t v = SPI.transfer(0);
    deselect();
    return v;
}

void Mcp2515::write(uint8_t reg, uint8_t value) {
    select();
    SPI.transfer(I_WRITE);
    SPI.transfer(reg);
    SPI.transfer(value);
    deselect();
}

void Mcp2515::modify(uint8_t reg, uint8_t mask, uint8_t value) {
    select();
    SPI.transfer(I_MODIFY);
    SPI.transfer(reg);
    SPI.transfer(mask);
    SPI.transfer(value);
    deselect();
}

uint8_t Mcp2515::status() {
    select();
    SPI.transfer(I_STATUS);
    uint8_t v = SPI.transfer(0);
    deselect();
    return v;
}

uint8_t Mcp2515::error_flags() { return read(R_EFLG); }

const char* Mcp2515::begin(uint32_t osc_hz, uint32_t bitrate) {
    CanTiming t;
    if (!mcp2515_timing(osc_hz, bitrate, &t)) return ZROB_TEXT("CAN bit rate not reachable with this crystal");
    pinMode(cs_, OUTPUT);
    digitalWrite(cs_, HIGH);
    SPI.begin();
    select();
    SPI.transfer(I_RESET);
    deselect();
    delayMicroseconds(100);  // oscillator start-up after reset
    if ((read(R_CANSTAT) & MODE_MASK) != MODE_CONFIG) return ZROB_TEXT("MCP2515 CAN controller not answering on SPI");
    write(R_CNF1, t.cnf1);
    write(R_CNF2, t.cnf2);
    write(R_CNF3, t.cnf3);
    if (read(R_CNF2) != t.cnf2) return ZROB_TEXT("MCP2515 CAN controller not answering on SPI");
    write(R_RXB0CTRL, 0x64);  // any frame, roll over into RXB1
    write(R_RXB1CTRL, 0x60);
    write(R_CANINTE, 0x00);   // polled
    write(R_CANINTF, 0x00);
    write(R_CANCTRL, MODE_NORMAL);
    for (uint8_t i = 0; i < 10; ++i) {
        if ((read(R_CANSTAT) & MODE_MASK) == MODE_NORMAL) return 0;
        delayMicroseconds(100);
    }
    return ZROB_TEXT("MCP2515 did not enter normal mode");
}

bool Mcp2515::send(uint16_t id, const uint8_t* data, uint8_t len, uint16_t wait_us) {
    if (len > 8) len = 8;
    uint32_t t0 = micros();
    for (;;) {
        uint8_t st = status();
        int8_t buf = !(st & ST_TXREQ0) ? 0 : !(st & ST_TXREQ1) ? 1 : !(st & ST_TXREQ2) ? 2 : -1;
        if (buf >= 0) {
            select();
            SPI.transfer((uint8_t)(I_LOAD_TX | (buf << 1)));  // from TXBnSIDH
            SPI.transfer((uint8_t)(id >> 3));
            SPI.transfer((uint8_t)((id & 7) << 5));
            SPI.transfer(0);
            SPI.transfer(0);
            SPI.transfer(len);
            for (uint8_t i = 0; i < len; ++i) SPI.transfer(data[i]);
            deselect();
            select();
            SPI.transfer((uint8_t)(I_RTS | (1 << buf)));
            deselect();
            return true;
        }
        if ((uint32_t)(micros() - t0) >= wait_us) {
            modify(R_CANCTRL, ABAT, ABAT);  // nobody acknowledges: drop what is pending
            modify(R_CANCTRL, ABAT, 0);
            return false;
        }
    }
}

bool Mcp2515::receive(uint16_t* id, uint8_t* data, uint8_t* len) {
    for (uint8_t tries = 0; tries < 2; ++tries) {  // two receive buffers; bounded if SPI reads garbage
        uint8_t st = status();
        if (!(st & (ST_RX0 | ST_RX1))) return false;
        uint8_t which = (st & ST_RX0) ? 0 : 1;
        uint8_t hdr[5];
        select();
        SPI.transfer((uint8_t)(I_READ_RX | (which << 2)));  // from RXBnSIDH; the flag clears at CS high
        for (uint8_t i = 0; i < 5; ++i) hdr[i] = SPI.transfer(0);
        uint8_t n = hdr[4] & 0x0F;
        if (n > 8) n = 8;
        for (uint8_t i = 0; i < n; ++i) data[i] = SPI.transfer(0);
        deselect();
        bool extended = hdr[1] & 0x08;
        bool remote = hdr[4] & 0x40;
        if (extended || remote) continue;  // AK motors send standard data frames only
        *id = (uint16_t)((hdr[0] << 3) | (hdr[1] >> 5));
        *len = n;
        return true;
    }
    return false;
}
