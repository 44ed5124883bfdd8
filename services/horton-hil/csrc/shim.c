/* The harness's contact with libsimavr (Debian's simavr 1.6): an ATmega2560
 * running an unmodified horton.elf, with
 * - UART0: bytes out recorded with the cycle they were written at; bytes in
 *   raised into simavr's receive FIFO, which clocks them at the baud rate;
 * - SPI: ten MAX31855 converters, selected by PA0..PA7, PC0, PC1 (low);
 *   each latches the word the harness set when its chip select falls; a
 *   byte takes the 8 SCK periods it takes on the chip (fix_spi_timing);
 * - ADC0..4: the harness's millivolts;
 * - the ten PWM outputs read back from the timers' registers every
 *   SAMPLE_CYCLES, changes recorded with their cycle.
 * Everything else (time, the plant, the pty) is the Rust side's
 * (services/horton-hil/src/mcu.rs). */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <avr_adc.h>
#include <avr_ioport.h>
#include <avr_spi.h>
#include <avr_uart.h>
#include <sim_avr.h>
#include <sim_cycle_timers.h>
#include <sim_elf.h>
#include <sim_irq.h>
#include <sim_regbit.h>

#define SMA_COUNT 10
#define TX_RING 4096
#define DUTY_RING 4096
#define SAMPLE_CYCLES 160 /* 10 us at 16 MHz */

typedef struct {
    uint64_t cycle;
    uint32_t high[SMA_COUNT]; /* ticks high per period */
    uint32_t period[SMA_COUNT];
} duty_event_t;

typedef struct {
    avr_t *avr;
    /* UART out */
    uint8_t tx_byte[TX_RING];
    uint64_t tx_cycle[TX_RING];
    uint32_t tx_head, tx_tail;
    uint32_t tx_lost;
    int uart_xoff;
    /* SPI */
    uint32_t tc_word[SMA_COUNT];
    uint32_t tc_latched[SMA_COUNT];
    uint8_t tc_bytes_out[SMA_COUNT];
    uint8_t port_a, port_c;
    uint32_t spi_unselected; /* transfers with no or several chip selects */
    avr_irq_t *spi_in;
    avr_spi_t *spi;
    uint32_t spi_retimed, spi_untimed; /* bytes given their SCK time; not found */
    avr_irq_t *adc_in[5];
    avr_irq_t *uart_in;
    avr_uart_t *uart;
    /* outputs */
    duty_event_t ev[DUTY_RING];
    uint32_t ev_head, ev_tail, ev_lost;
    uint32_t last_high[SMA_COUNT], last_period[SMA_COUNT];
} hil_t;

/* ATmega2560 data-space addresses (datasheet's register summary). */
typedef struct {
    uint16_t tccra, ocr, icr;
    uint8_t com_bit;
    uint16_t port;
    uint8_t pin;
} out_regs_t;
static const out_regs_t OUT[SMA_COUNT] = {
    {0x90, 0x98, 0x96, 7, 0x2E, 3},  /* OC3A PE3 D5 */
    {0x90, 0x9A, 0x96, 5, 0x2E, 4},  /* OC3B PE4 D2 */
    {0x90, 0x9C, 0x96, 3, 0x2E, 5},  /* OC3C PE5 D3 */
    {0xA0, 0xA8, 0xA6, 7, 0x102, 3}, /* OC4A PH3 D6 */
    {0xA0, 0xAA, 0xA6, 5, 0x102, 4}, /* OC4B PH4 D7 */
    {0xA0, 0xAC, 0xA6, 3, 0x102, 5}, /* OC4C PH5 D8 */
    {0x120, 0x128, 0x126, 7, 0x10B, 3}, /* OC5A PL3 D46 */
    {0x120, 0x12A, 0x126, 5, 0x10B, 4}, /* OC5B PL4 D45 */
    {0x120, 0x12C, 0x126, 3, 0x10B, 5}, /* OC5C PL5 D44 */
    {0x80, 0x88, 0x86, 7, 0x25, 5},  /* OC1A PB5 D11 */
};

static uint16_t rd16(avr_t *avr, uint16_t a) {
    return (uint16_t)(avr->data[a] | (avr->data[a + 1] << 8));
}

/* Output i as the pin drives it: with the compare unit connected (fast PWM,
 * non-inverting, TOP = ICRn) high for OCR + 1 of ICR + 1 ticks; else the
 * PORT bit, steady. */
static void read_output(hil_t *h, int i, uint32_t *high, uint32_t *period) {
    avr_t *avr = h->avr;
    const out_regs_t *o = &OUT[i];
    uint32_t top = rd16(avr, o->icr);
    if (avr->data[o->tccra] & (1u << o->com_bit)) {
        uint32_t ocr = rd16(avr, o->ocr);
        *period = top + 1;
        *high = ocr >= top ? top + 1 : ocr + 1;
    } else {
        *period = 1;
        *high = (avr->data[o->port] >> o->pin) & 1u;
    }
}

static void sample_outputs(hil_t *h) {
    uint32_t high[SMA_COUNT], period[SMA_COUNT];
    int changed = 0;
    for (int i = 0; i < SMA_COUNT; i++) {
        read_output(h, i, &high[i], &period[i]);
        /* Compare as fractions: 0/1 and 0/1600 are both off. */
        if ((uint64_t)high[i] * h->last_period[i] != (uint64_t)h->last_high[i] * period[i])
            changed = 1;
    }
    if (!changed) return;
    uint32_t next = (h->ev_head + 1) % DUTY_RING;
    if (next == h->ev_tail) {
        h->ev_lost++;
        return;
    }
    duty_event_t *e = &h->ev[h->ev_head];
    e->cycle = h->avr->cycle;
    memcpy(e->high, high, sizeof high);
    memcpy(e->period, period, sizeof period);
    memcpy(h->last_high, high, sizeof high);
    memcpy(h->last_period, period, sizeof period);
    h->ev_head = next;
}

static avr_cycle_count_t sample_timer(avr_t *avr, avr_cycle_count_t when, void *param) {
    (void)avr;
    sample_outputs((hil_t *)param);
    return when + SAMPLE_CYCLES;
}

/* A reset (the watchdog's, or the port opening) clears simavr's cycle
 * timers: the outputs' sampler is put back, or the plant would keep the
 * duties of before the reset. */
static void keep_sampling(hil_t *h) {
    if (avr_cycle_timer_status(h->avr, sample_timer, h) == 0) {
        sample_outputs(h);
        avr_cycle_timer_register(h->avr, SAMPLE_CYCLES, sample_timer, h);
    }
}

static void on_uart_out(avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    hil_t *h = param;
    uint32_t next = (h->tx_head + 1) % TX_RING;
    if (next == h->tx_tail) {
        h->tx_lost++;
        return;
    }
    h->tx_byte[h->tx_head] = (uint8_t)value;
    h->tx_cycle[h->tx_head] = h->avr->cycle;
    h->tx_head = next;
}
static void on_xon(avr_irq_t *irq, uint32_t v, void *param) {
    (void)irq; (void)v;
    ((hil_t *)param)->uart_xoff = 0;
}
static void on_xoff(avr_irq_t *irq, uint32_t v, void *param) {
    (void)irq; (void)v;
    ((hil_t *)param)->uart_xoff = 1;
}

/* Chip select of converter i is low now. */
static int selected(hil_t *h, int i) {
    return i < 8 ? !((h->port_a >> i) & 1) : !((h->port_c >> (i - 8)) & 1);
}

static void on_port(hil_t *h, uint8_t *port, uint8_t value) {
    uint8_t before_a = h->port_a, before_c = h->port_c;
    *port = value;
    for (int i = 0; i < SMA_COUNT; i++) {
        int was = i < 8 ? !((before_a >> i) & 1) : !((before_c >> (i - 8)) & 1);
        if (!was && selected(h, i)) { /* falling edge: the converter latches */
            h->tc_latched[i] = h->tc_word[i];
            h->tc_bytes_out[i] = 0;
        }
    }
}
static void on_port_a(avr_irq_t *irq, uint32_t v, void *param) {
    (void)irq;
    hil_t *h = param;
    on_port(h, &h->port_a, (uint8_t)v);
}
static void on_port_c(avr_irq_t *irq, uint32_t v, void *param) {
    (void)irq;
    hil_t *h = param;
    on_port(h, &h->port_c, (uint8_t)v);
}

/* A byte clocked out by the MCU: the selected converter shifts its word out,
 * MSB first; MISO floats high with nothing selected. */
static void on_spi_out(avr_irq_t *irq, uint32_t v, void *param) {
    (void)irq; (void)v;
    hil_t *h = param;
    int which = -1, count = 0;
    for (int i = 0; i < SMA_COUNT; i++)
        if (selected(h, i)) {
            which = i;
            count++;
        }
    uint8_t reply = 0xFF;
    if (count == 1) {
        uint8_t k = h->tc_bytes_out[which];
        reply = k < 4 ? (uint8_t)(h->tc_latched[which] >> (24 - 8 * k)) : 0x00;
        h->tc_bytes_out[which] = (uint8_t)(k + 1);
    } else {
        h->spi_unselected++;
    }
    avr_raise_irq(h->spi_in, reply);
}

/* simavr 1.6 finishes every SPI byte 100 us after the write to SPDR, a
 * fixed delay whatever SPCR says (its avr_spi.c: "should be speed
 * dependent"): at the firmware's clock/4 a byte takes 2 us, and ten
 * MAX31855 reads took 4 ms of each 10-ms pass instead of 0.1 ms, the MCU
 * busy-waiting on SPIF for all of it. Called after simavr's own SPDR write
 * handler (simavr chains them), this moves the byte's completion, the one
 * cycle timer simavr just queued with the SPI module as its parameter, to
 * 8 SCK periods: SPCR's SPR1:0 give clock/4, /16, /64, /128, SPSR's SPI2X
 * halves that (ATmega2560 datasheet, SPCR/SPSR). */
static void fix_spi_timing(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param) {
    (void)addr; (void)v;
    hil_t *h = param;
    avr_spi_t *spi = h->spi;
    avr_cycle_timer_t finish = NULL;
    for (avr_cycle_timer_slot_p t = avr->cycle_timers.timer; t; t = t->next)
        if (t->param == spi) finish = t->timer;
    if (!finish) {
        h->spi_untimed++;
        return;
    }
    static const uint8_t div[4] = {4, 16, 64, 128};
    avr_cycle_count_t sck = div[avr->data[spi->r_spcr] & 0x03];
    if (avr->data[spi->r_spsr] & 0x01) sck /= 2; /* SPI2X */
    avr_cycle_timer_cancel(avr, finish, spi);
    avr_cycle_timer_register(avr, 8 * sck, finish, spi);
    h->spi_retimed++;
}

static void no_sleep(avr_t *avr, avr_cycle_count_t how_long) { (void)avr; (void)how_long; }

static hil_t the_hil; /* one MCU per process */

hil_t *hil_new(const char *elf_path, uint32_t freq_hz, char *err, size_t err_len) {
    hil_t *h = &the_hil;
    memset(h, 0, sizeof *h);
    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(elf_path, &fw) != 0) {
        snprintf(err, err_len, "%s: simavr cannot read this ELF file", elf_path);
        return NULL;
    }
    avr_t *avr = avr_make_mcu_by_name("atmega2560");
    if (!avr) {
        snprintf(err, err_len, "this libsimavr has no atmega2560 core");
        return NULL;
    }
    avr_init(avr);
    avr_load_firmware(avr, &fw);
    avr->frequency = freq_hz;
    avr->vcc = avr->avcc = avr->aref = 5000;
    avr->sleep = no_sleep; /* the harness paces the MCU itself */
    avr->log = 1;          /* errors only */
    h->avr = avr;
    h->port_a = h->port_c = 0xFF;
    for (int i = 0; i < SMA_COUNT; i++) h->last_period[i] = 1;

    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(uint32_t)(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            on_uart_out, h);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
                            on_xon, h);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
                            on_xoff, h);
    h->uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);

    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('A'), IOPORT_IRQ_PIN_ALL),
                            on_port_a, h);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('C'), IOPORT_IRQ_PIN_ALL),
                            on_port_c, h);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_OUTPUT),
                            on_spi_out, h);
    h->spi_in = avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_INPUT);
    for (avr_io_t *io = avr->io_port; io; io = io->next)
        if (io->kind && strcmp(io->kind, "spi") == 0) h->spi = (avr_spi_t *)io;
    if (!h->spi) {
        snprintf(err, err_len, "this libsimavr's atmega2560 has no SPI module");
        return NULL;
    }
    avr_register_io_write(avr, h->spi->r_spdr, fix_spi_timing, h);
    for (int j = 0; j < 5; j++) h->adc_in[j] = avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0 + j);
    avr_cycle_timer_register(avr, SAMPLE_CYCLES, sample_timer, h);
    return h;
}

/* simavr 1.6 clocks UART0 at ~53 kbaud for the firmware's 115200 (U2X,
 * UBRR0 = 16: it ignores U2X and counts the byte long), so a sensor frame
 * took 9 ms instead of 4.2. This sets the byte time a real USART has, 10
 * bits of 8 (U2X) or 16 clocks times UBRR0 + 1, after simavr recomputed it
 * from the registers; returns it (0 before the firmware set a baud). */
static avr_cycle_count_t fix_uart_timing(hil_t *h) {
    avr_t *avr = h->avr;
    if (!h->uart) {
        for (avr_io_t *io = avr->io_port; io; io = io->next)
            if (io->kind && strcmp(io->kind, "uart") == 0 &&
                io->irq_ioctl_get == AVR_IOCTL_UART_GETIRQ('0'))
                h->uart = (avr_uart_t *)io;
        if (!h->uart) return 0;
    }
    uint16_t ubrr = (uint16_t)((avr->data[0xC4] | (avr->data[0xC5] << 8)) & 0x0FFF);
    uint8_t u2x = avr->data[0xC0] & 0x02;
    if (!(avr->data[0xC1] & 0x18)) return 0; /* neither RX nor TX enabled yet */
    avr_cycle_count_t c = (avr_cycle_count_t)10 * (u2x ? 8 : 16) * (ubrr + 1u);
    h->uart->cycles_per_byte = c;
    return c;
}

/* Runs until the cycle counter reaches `cycle`; returns simavr's state
 * (cpu_Done or cpu_Crashed end the run). */
int hil_run_until(hil_t *h, uint64_t cycle) {
    int state = h->avr->state;
    while (h->avr->cycle < cycle) {
        /* Cheap, and catches a reset's or the firmware's baud change soon. */
        if ((h->avr->cycle & 0x3FF) < 8) {
            fix_uart_timing(h);
            keep_sampling(h);
        }
        state = avr_run(h->avr);
        if (state == cpu_Done || state == cpu_Crashed) break;
    }
    fix_uart_timing(h);
    return state;
}

uint64_t hil_cycle(const hil_t *h) { return h->avr->cycle; }
int hil_state_done(int state) { return state == cpu_Done || state == cpu_Crashed; }

/* Bytes the MCU wrote since the last call, with their cycles. */
size_t hil_uart_take(hil_t *h, uint8_t *bytes, uint64_t *cycles, size_t max) {
    size_t n = 0;
    while (n < max && h->tx_tail != h->tx_head) {
        bytes[n] = h->tx_byte[h->tx_tail];
        cycles[n] = h->tx_cycle[h->tx_tail];
        h->tx_tail = (h->tx_tail + 1) % TX_RING;
        n++;
    }
    return n;
}

/* Whether simavr's receive FIFO takes another byte. */
int hil_uart_ready(const hil_t *h) { return !h->uart_xoff; }
void hil_uart_send(hil_t *h, uint8_t byte) { avr_raise_irq(h->uart_in, byte); }

void hil_set_thermocouple(hil_t *h, int i, uint32_t word) {
    if (i >= 0 && i < SMA_COUNT) h->tc_word[i] = word;
}
void hil_set_adc_mv(hil_t *h, int j, uint32_t mv) {
    if (j >= 0 && j < 5) avr_raise_irq(h->adc_in[j], mv);
}

/* The next output change; 0 when there is none. */
int hil_next_duty_event(hil_t *h, uint64_t *cycle, uint32_t *high, uint32_t *period) {
    if (h->ev_tail == h->ev_head) return 0;
    duty_event_t *e = &h->ev[h->ev_tail];
    *cycle = e->cycle;
    memcpy(high, e->high, sizeof e->high);
    memcpy(period, e->period, sizeof e->period);
    h->ev_tail = (h->ev_tail + 1) % DUTY_RING;
    return 1;
}

uint8_t hil_read_data(const hil_t *h, uint32_t addr) {
    return addr <= h->avr->ramend ? h->avr->data[addr] : 0;
}

void hil_counts(const hil_t *h, uint32_t *tx_lost, uint32_t *ev_lost, uint32_t *spi_unselected,
                uint32_t *spi_untimed) {
    *tx_lost = h->tx_lost;
    *ev_lost = h->ev_lost;
    *spi_unselected = h->spi_unselected;
    *spi_untimed = h->spi_untimed;
}

/* The board's RESET pulled low and released: what DTR does to a Mega when
 * the host opens its port (through the 100 nF on RESET). simavr's reset
 * keeps SRAM (the firmware's .noinit boot count survives, as on the chip);
 * MCUSR gets EXTRF, as an external reset sets it. */
void hil_external_reset(hil_t *h) {
    avr_reset(h->avr);
    if (h->avr->reset_flags.extrf.reg) avr_regbit_set(h->avr, h->avr->reset_flags.extrf);
    keep_sampling(h);
}
