/* Horton firmware for the Arduino Mega 2560: the robot side of
 * crates/horton-protocol/PROTOCOL.md, version 1.
 *
 * Safety layers, outermost first:
 * 1. boot: every output low before anything else runs;
 * 2. the hold (tick.c): Timer 2's interrupt zeroes every output when no
 *    valid command came for HOLD_MS, whatever the main loop does;
 * 3. the backstop (backstop.c): a wire read above BACKSTOP_C is held at
 *    zero until it reads below BACKSTOP_RELEASE_C;
 * 4. the AVR watchdog resets a main loop that stops (about 64 ms). */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/wdt.h>
#include <string.h>
#include <util/atomic.h>

#include "angle.h"
#include "backstop.h"
#include "config.h"
#include "max31855.h"
#include "protocol.h"
#include "pwm.h"
#include "tick.h"
#include "uart.h"

/* What the firmware did, for a debugger or the simavr harness (which reads
 * it by symbol; keep the layout: services/horton-hil reads these fields). */
typedef struct __attribute__((packed)) {
    uint32_t boots;          /* survives resets (.noinit) */
    uint8_t reset_cause;     /* MCUSR at this boot: bit 3 watchdog */
    uint8_t pad[3];
    horton_rx_stats_t rx;    /* ok, oversize, malformed, bad_crc, bad_version */
    uint32_t rx_overruns;
    uint32_t commands;
    uint32_t hold_expiries;
    uint32_t backstop_trips;
    uint32_t sensor_frames;
    uint32_t frames_skipped; /* a period missed: the next is sent, not a burst */
    uint32_t tx_full;        /* a frame that did not fit the UART ring */
} horton_stats_t;

horton_stats_t horton_stats;
uint32_t horton_boots __attribute__((section(".noinit")));
uint32_t horton_boot_magic __attribute__((section(".noinit")));
static uint8_t mcusr_at_boot __attribute__((section(".noinit")));

/* Runs before main (before .data exists): the watchdog off, as after a
 * watchdog reset it stays armed at its shortest timeout. The outputs are
 * inputs at reset, held off by each gate's pull-down (firmware/README.md);
 * main drives them low first thing. */
void early_init(void) __attribute__((naked, used, section(".init3")));
void early_init(void) {
    mcusr_at_boot = MCUSR;
    MCUSR = 0;
    wdt_disable();
}

static horton_rx_t rx;
static backstop_t backstop;
static uint32_t sensor_seq;

static void send(uint8_t type, const void *payload, size_t n) {
    uint8_t wire[HORTON_WIRE_MAX];
    size_t len = horton_frame(type, payload, n, wire);
    if (!uart_write(wire, len)) horton_stats.tx_full++;
}

static void send_hello(void) {
    horton_hello_t h = {HORTON_VERSION, SMA_COUNT, LIMB_COUNT, HOLD_MS, PERIOD_MS};
    send(HORTON_HELLO, &h, sizeof h);
}

static void backstop_led(void) {
    /* D4 (PG5): on while the backstop holds any wire. */
    if (backstop.tripped) PORTG |= (1 << PG5);
    else PORTG &= (uint8_t)~(1 << PG5);
}

static void apply(horton_command_t *c) {
#if TEST_HANG_ON_SEQ
    if (c->seq == (uint32_t)TEST_HANG_ON_SEQ) {
        pwm_set(c->duty_counts); /* driven, then the loop hangs */
        tick_hold_refresh();
        for (;;) {
        }
    }
#endif
    backstop_apply(&backstop, c->duty_counts);
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        pwm_set(c->duty_counts);
        tick_hold_refresh();
    }
    horton_stats.commands++;
}

/* Decodes what the UART received; called often, also while sampling, so a
 * command's hold starts within ~0.15 ms of its delimiter. */
static void serve_rx(void) {
    int16_t b;
    horton_command_t cmd;
    while ((b = uart_read()) >= 0) {
        switch (horton_rx_push(&rx, (uint8_t)b, &cmd)) {
        case HORTON_RX_GOT_COMMAND: apply(&cmd); break;
        case HORTON_RX_GOT_HELLO_REQUEST: send_hello(); break;
        default: break;
        }
    }
    horton_stats.rx = rx.stats;
}

static void sample_and_send(void) {
    horton_sensor_t s;
    s.seq = sensor_seq++;
    s.mcu_time_us = tick_micros(); /* stamped as the measurement starts */
    s.valid = 0;
    for (uint8_t i = 0; i < SMA_COUNT; i++) {
        int16_t t = max31855_centi_c(max31855_read_word(i));
        s.temperature_centi_c[i] = t;
        if (t != HORTON_FIXED_INVALID) s.valid |= (uint16_t)(1u << i);
        serve_rx();
    }
    for (uint8_t j = 0; j < LIMB_COUNT; j++) {
        if (angle_read(j, &s.alpha_centi_deg[j], serve_rx)) s.valid |= (uint16_t)(1u << (10 + j));
    }
    uint16_t before = backstop.tripped;
    backstop_update(&backstop, s.temperature_centi_c, s.valid, (int16_t)(BACKSTOP_C * 100),
                    (int16_t)(BACKSTOP_RELEASE_C * 100));
    if (backstop.tripped & (uint16_t)~before) {
        /* A wire just tripped: zero it now, not at the next command. */
        ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
            for (uint8_t i = 0; i < SMA_COUNT; i++)
                if (backstop.tripped & (1u << i)) pwm_off_one(i);
        }
    }
    horton_stats.backstop_trips = backstop.trips;
    backstop_led();
    send(HORTON_SENSOR, &s, sizeof s);
    horton_stats.sensor_frames++;
}

int main(void) {
    pwm_init();
    if (horton_boot_magic != 0x484F5254UL) { /* "HORT": first power-up */
        horton_boot_magic = 0x484F5254UL;
        horton_boots = 0;
    }
    horton_boots++;
    memset(&horton_stats, 0, sizeof horton_stats);
    horton_stats.boots = horton_boots;
    horton_stats.reset_cause = mcusr_at_boot;
    DDRG |= (1 << PG5);
    horton_rx_init(&rx);
    tick_init();
    uart_init();
    max31855_init();
    angle_init();
    wdt_enable(WDTO_60MS);
    sei();

    static const uint8_t idle = 0x00; /* ends whatever the host had buffered */
    uart_write(&idle, 1);
    send_hello();

    uint32_t next_ms = tick_millis(), petted_ms = next_ms;
    for (;;) {
        serve_rx();
        uint32_t now = tick_millis();
        /* Once per ms, not per pass: the watchdog sees a loop that stopped
         * all the same (and simavr runs ~15x slower with a wdr per pass). */
        if (now != petted_ms) {
            wdt_reset();
            petted_ms = now;
        }
        if ((int32_t)(now - next_ms) >= 0) {
            if ((int32_t)(now - next_ms) >= PERIOD_MS) { /* fell behind: skip, no burst */
                horton_stats.frames_skipped++;
                next_ms = now;
            }
            next_ms += PERIOD_MS;
            sample_and_send();
        }
        horton_stats.hold_expiries = tick_hold_expiries();
        horton_stats.rx_overruns = uart_rx_overruns();
    }
}
