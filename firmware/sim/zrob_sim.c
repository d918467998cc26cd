/* Firmware in the loop: the compiled AVR image runs in simavr, its UART0 on a
 * pseudo-terminal (the host's SerialDriver opens it like a USB serial port), its SPI bus
 * wired to an emulated MCP2515 CAN controller whose bus carries stub AK motors.
 *
 *   zrob_sim [options] firmware.elf
 *     --mcu NAME            atmega328p (default) | atmega2560
 *     --cs PORT PIN         MCP2515 chip select, default B 2 (Uno D10); Mega D10 is B 4
 *     --osc HZ              the MCP2515's crystal, default 16000000
 *     --bitrate BPS         the bus bit rate, default 1000000; frames sent at another rate
 *                           are never acknowledged (they stay pending, as on a real bus)
 *     --link PATH           symlink PATH -> the pty (the slave name is also printed)
 *     --log FILE            event log, one line per event, simulated microseconds first
 *     --speed X             simulated seconds per wall second (default 1: real time)
 *     --no-can              nothing on the SPI bus (MISO reads 0xFF)
 *     --silent-motor ID MS  motor ID stops answering MS ms after entering motor mode
 *     --motor-error ID CODE MS   motor ID reports error CODE from MS ms after entering
 *     --motor-temp ID DEGC  motor ID reports this temperature
 *
 * The log (and stdout's first line "pty /dev/pts/N") is what tests read:
 *     <us> host_frame                 a 0x00 frame delimiter from the host reached the AVR
 *     <us> can id=<id> <hex bytes>    a frame the firmware put on the bus
 *     <us> motor <id> enter|exit|zero
 *     <us> motor <id> cmd p=<rad> v=<rad/s> kp= kd= t=<N m>
 *     <us> motor <id> reply <hex>
 *     <us> can_pending bitrate=<bps>  a frame at the wrong bit rate (never sent)
 *     <us> rx_overflow
 * Time is simulated time: cycles / F_CPU.  The simulation is throttled to --speed so the
 * host's real-time timeouts keep their meaning; "speed" at exit reports what was reached.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <simavr/avr_ioport.h>
#include <simavr/avr_spi.h>
#include <simavr/avr_uart.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_irq.h>

static avr_t* avr;
static FILE* event_log;
static double freq = 16e6;

static double sim_us(void) { return (double)avr->cycle * 1e6 / freq; }

static void logline(const char* fmt, ...) __attribute__((format(printf, 1, 2)));
static void logline(const char* fmt, ...) {
    if (!event_log) return;
    va_list ap;
    fprintf(event_log, "%.1f ", sim_us());
    va_start(ap, fmt);
    vfprintf(event_log, fmt, ap);
    va_end(ap);
    fputc('\n', event_log);
    fflush(event_log);
}

/* ------------------------------------------------------------------ UART <-> pty */

static int pty_master = -1, pty_slave = -1;
static int uart_xoff = 0;
static avr_irq_t* uart_in;
static uint8_t host_buf[4096];
static size_t host_len = 0, host_pos = 0;

static void uart_out_cb(avr_irq_t* irq, uint32_t value, void* param) {
    (void)irq, (void)param;
    uint8_t b = (uint8_t)value;
    for (;;) {
        ssize_t n = write(pty_master, &b, 1);
        if (n == 1 || (n < 0 && errno != EAGAIN && errno != EINTR)) break;
        usleep(100);  /* the host is slow to read: wait, a real USB bridge would too */
    }
}
static void uart_xon_cb(avr_irq_t* irq, uint32_t value, void* param) { (void)irq, (void)value, (void)param; uart_xoff = 0; }
static void uart_xoff_cb(avr_irq_t* irq, uint32_t value, void* param) { (void)irq, (void)value, (void)param; uart_xoff = 1; }

static void pump_host(void) {
    if (host_pos == host_len) {
        ssize_t n = read(pty_master, host_buf, sizeof(host_buf));
        if (n <= 0) return;
        host_len = (size_t)n;
        host_pos = 0;
    }
    while (host_pos < host_len && !uart_xoff) {
        uint8_t b = host_buf[host_pos++];
        if (b == 0) logline("host_frame");
        avr_raise_irq(uart_in, b);
    }
}

static void open_pty(const char* link) {
    pty_master = posix_openpt(O_RDWR | O_NOCTTY);
    if (pty_master < 0 || grantpt(pty_master) || unlockpt(pty_master)) {
        perror("zrob_sim: pty");
        exit(1);
    }
    const char* name = ptsname(pty_master);
    pty_slave = open(name, O_RDWR | O_NOCTTY);  /* kept open: the host may close and reopen */
    struct termios tio;
    tcgetattr(pty_slave, &tio);
    cfmakeraw(&tio);
    tcsetattr(pty_slave, TCSANOW, &tio);
    fcntl(pty_master, F_SETFL, fcntl(pty_master, F_GETFL) | O_NONBLOCK);
    if (link) {
        unlink(link);
        if (symlink(name, link)) {
            perror("zrob_sim: symlink");
            exit(1);
        }
    }
    printf("pty %s\n", name);
    fflush(stdout);
}

/* ------------------------------------------------------------------ stub AK motors */

#define N_MOTORS 8
typedef struct {
    int present, on;
    double p, v, i;            /* rad, rad/s, A-equivalent torque */
    double t_cmd_us;           /* last command */
    double on_since_us;
    double silent_after_ms;    /* < 0: never silent, 0: never answers */
    int silenced;              /* went silent: answers nothing any more */
    int error_code;
    double error_after_ms;
    int temperature;
} motor_t;
static motor_t motors[N_MOTORS];
/* AK80-6 MIT ranges (zrob_imrl.robot.mit.MODELS), the firmware's default model */
static const double P_MAX = 12.5, V_MAX = 76.0, T_MAX = 12.0, KP_MAX = 500.0, KD_MAX = 5.0;

static double u2f(unsigned u, double lo, double hi, int bits) { return lo + u * (hi - lo) / ((1 << bits) - 1); }
static unsigned f2u(double x, double lo, double hi, int bits) {
    if (x < lo) x = lo;
    if (x > hi) x = hi;
    return (unsigned)lround((x - lo) * ((1 << bits) - 1) / (hi - lo));
}

static void can_deliver(uint16_t id, const uint8_t* data, uint8_t len, double delay_us);

static void motor_frame(int id, const uint8_t* d, uint8_t len) {
    motor_t* m = &motors[id];
    double now = sim_us();
    if (m->on && m->silent_after_ms > 0 && (now - m->on_since_us) / 1e3 >= m->silent_after_ms) m->silenced = 1;
    int special = len == 8 && d[0] == 0xFF && d[1] == 0xFF && d[2] == 0xFF && d[3] == 0xFF && d[4] == 0xFF &&
                  d[5] == 0xFF && d[6] == 0xFF && (d[7] == 0xFC || d[7] == 0xFD || d[7] == 0xFE);
    if (special) {
        if (d[7] == 0xFC) {
            if (!m->on) m->on_since_us = now;
            m->on = 1;
            logline("motor %d enter", id);
        } else if (d[7] == 0xFD) {
            m->on = 0;
            m->v = m->i = 0;
            logline("motor %d exit", id);
        } else {
            m->p = 0;
            logline("motor %d zero", id);
        }
    } else if (len == 8) {
        double p = u2f((unsigned)(d[0] << 8 | d[1]), -P_MAX, P_MAX, 16);
        double v = u2f((unsigned)(d[2] << 4 | d[3] >> 4), -V_MAX, V_MAX, 12);
        double kp = u2f((unsigned)((d[3] & 15) << 8 | d[4]), 0, KP_MAX, 12);
        double kd = u2f((unsigned)(d[5] << 4 | d[6] >> 4), 0, KD_MAX, 12);
        double t = u2f((unsigned)((d[6] & 15) << 8 | d[7]), -T_MAX, T_MAX, 12);
        logline("motor %d cmd p=%.5f v=%.4f kp=%.3f kd=%.4f t=%.4f%s", id, p, v, kp, kd, t, m->on ? "" : " (off)");
        if (!m->on) return;  /* MIT commands do nothing outside motor mode, and get no reply */
        /* a stiff servo: the shaft follows the setpoint with a 5 ms lag when kp > 0 */
        double dt = m->t_cmd_us > 0 ? (now - m->t_cmd_us) * 1e-6 : 0.0;
        if (dt > 0.05) dt = 0.05;
        double p0 = m->p;
        if (kp > 0) m->p += (p - m->p) * (1.0 - exp(-dt / 0.005));
        m->v = dt > 0 ? (m->p - p0) / dt : 0.0;
        m->i = kp * (p - m->p) + kd * (v - m->v) + t;
    } else {
        return;
    }
    m->t_cmd_us = now;
    if (m->silenced || m->silent_after_ms == 0) return;
    double on_ms = m->on ? (now - m->on_since_us) / 1e3 : 0.0;
    uint8_t r[8];
    unsigned pu = f2u(m->p, -P_MAX, P_MAX, 16), vu = f2u(m->v, -V_MAX, V_MAX, 12), iu = f2u(m->i, -T_MAX, T_MAX, 12);
    r[0] = (uint8_t)id;
    r[1] = (uint8_t)(pu >> 8);
    r[2] = (uint8_t)pu;
    r[3] = (uint8_t)(vu >> 4);
    r[4] = (uint8_t)((vu & 15) << 4 | iu >> 8);
    r[5] = (uint8_t)iu;
    r[6] = (uint8_t)(int8_t)m->temperature;
    r[7] = (uint8_t)(m->error_code && m->on && on_ms >= m->error_after_ms ? m->error_code : 0);
    logline("motor %d reply %02x%02x%02x%02x%02x%02x%02x%02x", id, r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7]);
    can_deliver(0, r, 8, 150.0);  /* AK motors answer on the master id within ~0.1-0.3 ms */
}

/* ------------------------------------------------------------ MCP2515 on the SPI bus */

enum { CANSTAT = 0x0E, CANCTRL = 0x0F, CNF3 = 0x28, CNF2 = 0x29, CNF1 = 0x2A, CANINTF = 0x2C, EFLG = 0x2D,
       TXB0CTRL = 0x30, RXB0CTRL = 0x60, RXB1CTRL = 0x70 };
static uint8_t reg[128];
static int no_can = 0;
static double osc = 16e6, bus_rate = 1e6;
static avr_irq_t* spi_in;
static int cs_low = 0;
static int spi_index = 0;       /* bytes in this transaction */
static uint8_t spi_instr = 0, spi_addr = 0, spi_mask = 0;
static int bus_busy = 0;        /* a frame is on the wire */
static int tx_order[3], tx_queued = 0;

static void mcp_reset(void) {
    memset(reg, 0, sizeof(reg));
    reg[CANSTAT] = 0x80;  /* configuration mode */
    reg[CANCTRL] = 0x87;
    bus_busy = 0;
    tx_queued = 0;
}

static double configured_rate(void) {
    int brp = reg[CNF1] & 0x3F, prop = (reg[CNF2] & 7) + 1, ps1 = ((reg[CNF2] >> 3) & 7) + 1;
    int ps2 = (reg[CNF2] & 0x80) ? (reg[CNF3] & 7) + 1 : (ps1 > 2 ? ps1 : 2);
    return osc / (2.0 * (brp + 1) * (1 + prop + ps1 + ps2));
}

static void start_next_tx(void);

static avr_cycle_count_t tx_done(avr_t* a, avr_cycle_count_t when, void* param) {
    (void)a, (void)when, (void)param;
    int b = tx_order[0];
    memmove(tx_order, tx_order + 1, sizeof(int) * 2);
    --tx_queued;
    bus_busy = 0;
    uint8_t* base = &reg[TXB0CTRL + 0x10 * b];
    if (base[0] & 0x08) {  /* not aborted meanwhile */
        uint16_t id = (uint16_t)(base[1] << 3 | base[2] >> 5);
        uint8_t len = base[5] & 0x0F;
        if (len > 8) len = 8;
        base[0] &= (uint8_t)~0x08;
        reg[CANINTF] |= (uint8_t)(0x04 << b);
        char hex[17] = {0};
        for (int k = 0; k < len; ++k) sprintf(hex + 2 * k, "%02x", base[6 + k]);
        logline("can id=%u %s", id, hex);
        if (id < N_MOTORS && motors[id].present) motor_frame(id, base + 6, len);
    }
    start_next_tx();
    return 0;
}

static void start_next_tx(void) {
    if (bus_busy || !tx_queued) return;
    if ((reg[CANSTAT] >> 5) != 0) return;  /* not in normal mode: nothing goes out */
    double rate = configured_rate();
    if (fabs(rate - bus_rate) > 1.0) {
        logline("can_pending bitrate=%.0f", rate);  /* nobody on the bus acknowledges */
        return;
    }
    int b = tx_order[0];
    uint8_t len = reg[TXB0CTRL + 0x10 * b + 5] & 0x0F;
    double us = (47 + 8 * (len > 8 ? 8 : len)) * 1.2 / (bus_rate / 1e6);  /* bits with stuffing */
    bus_busy = 1;
    avr_cycle_timer_register_usec(avr, (uint32_t)us, tx_done, NULL);
}

static void request_tx(int b) {
    for (int k = 0; k < tx_queued; ++k)
        if (tx_order[k] == b) return;
    tx_order[tx_queued++] = b;
    start_next_tx();
}

typedef struct { int used; uint16_t id; uint8_t len, data[8]; } rx_event_t;
static rx_event_t rx_pool[32];

static avr_cycle_count_t rx_arrive(avr_t* a, avr_cycle_count_t when, void* param) {
    (void)a, (void)when;
    rx_event_t* e = (rx_event_t*)param;
    e->used = 0;
    int buf;
    if ((reg[RXB0CTRL] & 0x60) != 0x60 && (reg[RXB0CTRL] & 0x60) != 0) {
        /* filters/masks are not emulated: the firmware must accept everything (RXM = 11) */
    }
    if (!(reg[CANINTF] & 0x01)) buf = 0;
    else if ((reg[RXB0CTRL] & 0x04) && !(reg[CANINTF] & 0x02)) buf = 1;
    else {
        reg[EFLG] |= 0x40;
        logline("rx_overflow");
        return 0;
    }
    uint8_t* r = &reg[RXB0CTRL + 0x10 * buf];
    r[1] = (uint8_t)(e->id >> 3);
    r[2] = (uint8_t)((e->id & 7) << 5);
    r[3] = r[4] = 0;
    r[5] = e->len;
    memcpy(r + 6, e->data, e->len);
    reg[CANINTF] |= (uint8_t)(1 << buf);
    return 0;
}

static void can_deliver(uint16_t id, const uint8_t* data, uint8_t len, double delay_us) {
    for (int k = 0; k < 32; ++k) {
        if (rx_pool[k].used) continue;
        rx_event_t* e = &rx_pool[k];
        e->used = 1;
        e->id = id;
        e->len = len;
        memcpy(e->data, data, len);
        avr_cycle_timer_register_usec(avr, (uint32_t)delay_us, rx_arrive, e);
        return;
    }
    logline("rx_overflow");
}

static void reg_write(uint8_t a, uint8_t v) {
    a &= 0x7F;
    if ((a & 0x0F) == 0x0F) a = CANCTRL;  /* CANCTRL and CANSTAT appear at every xF / xE */
    if ((a & 0x0F) == 0x0E) return;
    if (a == CANCTRL) {
        reg[CANCTRL] = v;
        reg[CANSTAT] = (uint8_t)((reg[CANSTAT] & 0x1F) | (v & 0xE0));
        if (v & 0x10) {  /* ABAT: abort everything pending */
            for (int b = 0; b < 3; ++b) reg[TXB0CTRL + 0x10 * b] &= (uint8_t)~0x08;
        }
        start_next_tx();
        return;
    }
    if (a == TXB0CTRL || a == TXB0CTRL + 0x10 || a == TXB0CTRL + 0x20) {
        int b = (a - TXB0CTRL) >> 4;
        reg[a] = (uint8_t)((reg[a] & ~0x0B) | (v & 0x0B));
        if (v & 0x08) request_tx(b);
        return;
    }
    reg[a] = v;
}

static uint8_t reg_read(uint8_t a) {
    a &= 0x7F;
    if ((a & 0x0F) == 0x0F) return reg[CANCTRL];
    if ((a & 0x0F) == 0x0E) return reg[CANSTAT];
    return reg[a];
}

static uint8_t read_status(void) {
    uint8_t f = reg[CANINTF], s = 0;
    s |= f & 0x01 ? 0x01 : 0;
    s |= f & 0x02 ? 0x02 : 0;
    s |= reg[0x30] & 0x08 ? 0x04 : 0;
    s |= f & 0x04 ? 0x08 : 0;
    s |= reg[0x40] & 0x08 ? 0x10 : 0;
    s |= f & 0x08 ? 0x20 : 0;
    s |= reg[0x50] & 0x08 ? 0x40 : 0;
    s |= f & 0x10 ? 0x80 : 0;
    return s;
}

static uint8_t mcp_byte(uint8_t b) {
    int k = spi_index++;
    if (k == 0) {
        spi_instr = b;
        if (b == 0xC0) mcp_reset();
        else if ((b & 0xF8) == 0x40) spi_addr = (uint8_t)((b & 1) ? 0x36 + 0x10 * ((b >> 1) & 3) : 0x31 + 0x10 * ((b >> 1) & 3));
        else if ((b & 0xF9) == 0x90) spi_addr = (uint8_t)(((b >> 2) & 1 ? 0x71 : 0x61) + ((b & 2) ? 5 : 0));
        else if ((b & 0xF8) == 0x80) {
            for (int t = 0; t < 3; ++t)
                if (b & (1 << t)) reg_write((uint8_t)(TXB0CTRL + 0x10 * t), (uint8_t)(reg[TXB0CTRL + 0x10 * t] | 0x08));
        }
        return 0xFF;
    }
    switch (spi_instr) {
        case 0x03:  /* READ */
            if (k == 1) { spi_addr = b; return 0xFF; }
            return reg_read(spi_addr++);
        case 0x02:  /* WRITE */
            if (k == 1) { spi_addr = b; return 0xFF; }
            reg_write(spi_addr++, b);
            return 0xFF;
        case 0x05:  /* BIT MODIFY */
            if (k == 1) spi_addr = b;
            else if (k == 2) spi_mask = b;
            else if (k == 3) reg_write(spi_addr, (uint8_t)((reg_read(spi_addr) & ~spi_mask) | (b & spi_mask)));
            return 0xFF;
        case 0xA0:  /* READ STATUS (repeats) */
            return read_status();
        default:
            if ((spi_instr & 0xF8) == 0x40) {  /* LOAD TX BUFFER */
                reg_write(spi_addr++, b);
                return 0xFF;
            }
            if ((spi_instr & 0xF9) == 0x90) return reg_read(spi_addr++);  /* READ RX BUFFER */
            return 0xFF;
    }
}

/* SPI master timing.  simavr 1.6 completes every SPI byte after a fixed 100 us (later
 * simavr releases use the clock divider); the MCP2515 driver sends ~20 bytes per frame,
 * so that would make one CAN frame cost 2 ms of simulated time where a real Uno at
 * F_CPU/2 needs ~25 us.  The harness therefore takes over SPDR writes and completes each
 * byte after 8 SPI clocks at the rate SPCR/SPSR select, as the hardware does. */
enum { SPCR = 0x4C, SPSR = 0x4D, SPDR = 0x4E };  /* data addresses, ATmega328P and 2560 alike */
static uint8_t spi_shift;

static avr_cycle_count_t spi_done(avr_t* a, avr_cycle_count_t when, void* param) {
    (void)a, (void)when, (void)param;
    uint8_t reply = (!no_can && cs_low) ? mcp_byte(spi_shift) : 0xFF;
    avr_raise_irq(spi_in, reply);  /* simavr's SPI input: SPDR = reply, SPIF set */
    return 0;
}

static void spdr_write(avr_t* a, avr_io_addr_t addr, uint8_t v, void* param) {
    (void)param;
    static const int div[4] = {4, 16, 64, 128};
    a->data[addr] = v;
    a->data[SPSR] &= (uint8_t)~0x80;  /* writing SPDR clears SPIF */
    if (!(a->data[SPCR] & 0x40) || !(a->data[SPCR] & 0x10)) return;  /* SPE and MSTR */
    int d = div[a->data[SPCR] & 3];
    if (a->data[SPSR] & 1) d >>= 1;  /* SPI2X */
    spi_shift = v;
    avr_cycle_timer_register(a, (avr_cycle_count_t)(8 * d), spi_done, NULL);
}

static void cs_cb(avr_irq_t* irq, uint32_t value, void* param) {
    (void)irq, (void)param;
    int low = value == 0;
    if (low && !cs_low) spi_index = 0;
    if (!low && cs_low && (spi_instr & 0xF9) == 0x90 && spi_index > 1)  /* READ RX clears its flag */
        reg[CANINTF] &= (uint8_t)~(((spi_instr >> 2) & 1) ? 0x02 : 0x01);
    cs_low = low;
}

/* ----------------------------------------------------------------------------- main */

static volatile sig_atomic_t stop_flag = 0;
static void on_signal(int s) { (void)s; stop_flag = 1; }

static double wall_us(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e6 + ts.tv_nsec / 1e3;
}

static void usage(void) {
    fprintf(stderr, "usage: zrob_sim [--mcu NAME] [--cs PORT PIN] [--osc HZ] [--bitrate BPS] [--link PATH] "
                    "[--log FILE] [--speed X] [--no-can] [--silent-motor ID MS] [--motor-error ID CODE MS] "
                    "[--motor-temp ID DEGC] firmware.elf\n");
    exit(2);
}

static int motor_arg(const char* s) {
    int id = atoi(s);
    if (id <= 0 || id >= N_MOTORS) usage();
    return id;
}

int main(int argc, char** argv) {
    const char* mcu = "atmega328p";
    const char* link = NULL;
    const char* elf = NULL;
    char cs_port = 'B';
    int cs_pin = 2;
    double speed = 1.0;
    for (int id = 1; id <= 2; ++id) {
        motors[id].present = 1;
        motors[id].silent_after_ms = -1;
        motors[id].temperature = 30;
    }
    for (int i = 1; i < argc; ++i) {
        const char* a = argv[i];
#define NEXT() (i + 1 < argc ? argv[++i] : (usage(), ""))
        if (!strcmp(a, "--mcu")) mcu = NEXT();
        else if (!strcmp(a, "--cs")) { cs_port = NEXT()[0]; cs_pin = atoi(NEXT()); }
        else if (!strcmp(a, "--osc")) osc = atof(NEXT());
        else if (!strcmp(a, "--bitrate")) bus_rate = atof(NEXT());
        else if (!strcmp(a, "--link")) link = NEXT();
        else if (!strcmp(a, "--log")) { event_log = fopen(NEXT(), "w"); if (!event_log) { perror("zrob_sim: log"); return 1; } }
        else if (!strcmp(a, "--speed")) speed = atof(NEXT());
        else if (!strcmp(a, "--no-can")) no_can = 1;
        else if (!strcmp(a, "--silent-motor")) { int id = motor_arg(NEXT()); motors[id].silent_after_ms = atof(NEXT()); }
        else if (!strcmp(a, "--motor-error")) {
            int id = motor_arg(NEXT());
            motors[id].error_code = atoi(NEXT());
            motors[id].error_after_ms = atof(NEXT());
        } else if (!strcmp(a, "--motor-temp")) { int id = motor_arg(NEXT()); motors[id].temperature = atoi(NEXT()); }
        else if (a[0] == '-') usage();
        else elf = a;
    }
    if (!elf || speed <= 0) usage();

    elf_firmware_t fw;
    memset(&fw, 0, sizeof(fw));
    if (elf_read_firmware(elf, &fw)) {
        fprintf(stderr, "zrob_sim: cannot read %s\n", elf);
        return 1;
    }
    avr = avr_make_mcu_by_name(mcu);
    if (!avr) {
        fprintf(stderr, "zrob_sim: unknown mcu %s\n", mcu);
        return 1;
    }
    avr_init(avr);
    fw.frequency = (uint32_t)freq;
    avr->frequency = (uint32_t)freq;
    avr_load_firmware(avr, &fw);
    avr->log = 0;

    open_pty(link);
    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(uint32_t)(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), uart_out_cb, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), uart_xon_cb, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), uart_xoff_cb, NULL);
    uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    spi_in = avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_INPUT);
    avr->io[AVR_DATA_TO_IO(SPDR)].w.c = spdr_write;  /* see spdr_write */
    avr->io[AVR_DATA_TO_IO(SPDR)].w.param = NULL;
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(cs_port), cs_pin), cs_cb, NULL);
    mcp_reset();

    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);
    signal(SIGPIPE, SIG_IGN);
    double w0 = wall_us();
    int state = cpu_Running;
    while (!stop_flag && state != cpu_Done && state != cpu_Crashed) {
        for (int k = 0; k < 2000 && state != cpu_Done && state != cpu_Crashed; ++k) state = avr_run(avr);
        pump_host();
        double ahead = sim_us() / speed - (wall_us() - w0);
        if (ahead > 1000) usleep((useconds_t)ahead);
    }
    double wall = wall_us() - w0;
    logline("exit state=%d speed=%.3f", state, wall > 0 ? sim_us() / wall : 0.0);
    fprintf(stderr, "zrob_sim: %.3f s simulated in %.3f s (state %d)\n", sim_us() / 1e6, wall / 1e6, state);
    if (link) unlink(link);
    return state == cpu_Crashed ? 1 : 0;
}
