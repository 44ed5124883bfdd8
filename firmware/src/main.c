/* Horton firmware for the Arduino Mega 2560: the robot side of
 * crates/horton-protocol/PROTOCOL.md, version 2.
 *
 * Safety layers, outermost first:
 * 1. boot: every output low before anything else runs;
 * 2. the hold (tick.c): Timer 2's interrupt zeroes every output when no
 *    valid command came for HOLD_MS, whatever the main loop does;
 * 3. the onboard bound (onboard.c): nothing is driven until a valid model
 *    frame came; then every duty is capped with the bound computed from the
 *    wire's own reading, right after it is read, and Timer 2's interrupt
 *    zeroes every output when the caps rest on readings older than the
 *    frame's horizon;
 * 4. the backstop (backstop.c): a wire read above BACKSTOP_C is held at
 *    zero until it reads below BACKSTOP_RELEASE_C;
 * 5. the AVR watchdog resets a main loop that stops (about 64 ms). */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <string.h>
#include <util/atomic.h>

#include "angle.h"
#include "backstop.h"
#include "config.h"
#include "max31855.h"
#include "onboard.h"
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
    uint32_t model_frames;   /* valid model frames taken */
    uint32_t model_held;     /* 1 while a valid model frame is held */
    uint32_t bound_expiries; /* the caps outlived the horizon: all zeroed */
    uint32_t caps_cut;       /* duties the onboard bound lowered */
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
static horton_rx_frame_t rx_frame;
static backstop_t backstop;
static uint32_t sensor_seq;
/* The onboard bound: the model frame, each wire's cap from its newest
 * reading, and the duties in force (never above the caps). */
static horton_model_t model;
static uint8_t model_held;
static uint16_t cap_counts[SMA_COUNT];
static uint16_t applied[SMA_COUNT];
/* Each wire's latest reading (set as it is read), and the start of the
 * latest complete pass: no reading in last_centi_c is older than that (a
 * new model frame is applied to them at once). */
static int16_t last_centi_c[SMA_COUNT];
static uint32_t last_pass_ms;
static uint8_t have_pass;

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

/* Each duty cut to its wire's cap. */
static void cut_to_caps(uint16_t d[SMA_COUNT]) {
    for (uint8_t i = 0; i < SMA_COUNT; i++) {
        if (d[i] > cap_counts[i]) {
            horton_stats.caps_cut++;
            d[i] = cap_counts[i];
        }
    }
}

static void apply(horton_command_t *c) {
#if TEST_HANG_ON_SEQ
    if (c->seq == (uint32_t)TEST_HANG_ON_SEQ) {
        cut_to_caps(c->duty_counts);
        pwm_set(c->duty_counts); /* driven, then the loop hangs */
        tick_hold_refresh();
        for (;;) {
        }
    }
#endif
    cut_to_caps(c->duty_counts);
    backstop_apply(&backstop, c->duty_counts);
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        /* Caps older than the horizon allow nothing. */
        if (!tick_bound_fresh()) memset(c->duty_counts, 0, sizeof c->duty_counts);
        memcpy(applied, c->duty_counts, sizeof applied);
        pwm_set(applied);
        tick_hold_refresh();
    }
    horton_stats.commands++;
}

/* A new model replaces the old at once: the caps from the latest pass's
 * readings, as old as that pass (the interrupt zeroes everything if it is
 * past the horizon); without a pass yet, every cap 0. */
static void take_model(const horton_model_t *m) {
    model = *m;
    uint32_t age_ms = tick_millis() - last_pass_ms;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        if (!tick_outputs_live()) memset(applied, 0, sizeof applied);
        for (uint8_t i = 0; i < SMA_COUNT; i++) {
            cap_counts[i] = have_pass ? horton_cap_counts(&model.wires[i], last_centi_c[i]) : 0;
            if (applied[i] > cap_counts[i]) applied[i] = cap_counts[i];
        }
        pwm_set(applied);
        model_held = 1;
        tick_bound_start(model.horizon_ms);
        if (have_pass) tick_bound_refresh(age_ms > 0xFFFF ? 0xFFFF : (uint16_t)age_ms);
    }
    horton_stats.model_frames++;
    horton_stats.model_held = 1;
}

/* Wire i's cap from its reading just taken; the duty in force comes down
 * to it at once (never up: only a command raises a duty). */
static void cap_wire(uint8_t i, int16_t centi_c) {
#if ONBOARD_BOUND
    uint16_t cap = model_held ? horton_cap_counts(&model.wires[i], centi_c) : 0;
#else
    (void)centi_c;
    uint16_t cap = HORTON_DUTY_FULL; /* test build: only the backstop */
#endif
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        cap_counts[i] = cap;
        /* The hold or the horizon zeroed the pins: what applied says is gone. */
        if (!tick_outputs_live()) memset(applied, 0, sizeof applied);
        if (applied[i] > cap) {
            applied[i] = cap;
            horton_stats.caps_cut++;
            pwm_set(applied);
        }
    }
}

/* Decodes what the UART received; called often, also while sampling, so a
 * command's hold starts within ~0.15 ms of its delimiter. */
static void serve_rx(void) {
    int16_t b;
    while ((b = uart_read()) >= 0) {
        switch (horton_rx_push(&rx, (uint8_t)b, &rx_frame)) {
        case HORTON_RX_GOT_COMMAND: apply(&rx_frame.command); break;
        case HORTON_RX_GOT_MODEL: take_model(&rx_frame.model); break;
        case HORTON_RX_GOT_HELLO_REQUEST: send_hello(); break;
        default: break;
        }
        /* The counts change only at a delimiter; copied per byte, not per
         * call: this runs in every wait. */
        if (b == 0) horton_stats.rx = rx.stats;
    }
}

/* Sleeps (idle: timers, PWM and the UART run on) until the next interrupt
 * if no byte waits and `still_waiting()` holds. Both are checked with
 * interrupts off, and the instruction after `sei` (the sleep) runs before
 * any interrupt, so one that comes in between still wakes the core at once.
 * Saves the Mega's power; simavr skips the idle cycles instead of
 * interpreting a polling loop (several times faster). */
static void idle_while(uint8_t (*still_waiting)(void)) {
    cli();
    if (!uart_rx_pending() && still_waiting()) {
        sleep_enable();
        sei();
        sleep_cpu();
        sleep_disable();
    }
    sei();
}

/* When the next sensor pass is due (main's loop). */
static uint32_t next_ms;
static uint8_t pass_not_due(void) { return (int32_t)(tick_millis() - next_ms) < 0; }

/* The ADC's wait: the UART served, and the core idle between interrupts
 * (the conversion's own, ADC_vect, wakes it) instead of polling: quieter
 * for the ADC on a real Mega. */
static void serve_rx_then_idle(void) {
    serve_rx();
    idle_while(angle_busy);
}

static void sample_and_send(void) {
    horton_sensor_t s;
    s.seq = sensor_seq++;
    uint32_t pass_start_ms = tick_millis(); /* before any reading of this pass */
    s.mcu_time_us = tick_micros(); /* stamped as the measurement starts */
    s.valid = model_held ? HORTON_VALID_MODEL_HELD : 0;
    for (uint8_t i = 0; i < SMA_COUNT; i++) {
        int16_t t = max31855_centi_c(max31855_read_word(i));
        s.temperature_centi_c[i] = t;
        if (t != HORTON_FIXED_INVALID) s.valid |= (uint16_t)(1u << i);
        last_centi_c[i] = t;
        cap_wire(i, t);
        serve_rx();
    }
    /* Every cap now rests on a reading of this pass, none older than its start. */
    tick_bound_refresh((uint16_t)(tick_millis() - pass_start_ms));
    last_pass_ms = pass_start_ms;
    have_pass = 1;
    for (uint8_t j = 0; j < LIMB_COUNT; j++) {
        if (angle_read(j, &s.alpha_centi_deg[j], serve_rx_then_idle)) s.valid |= (uint16_t)(1u << (10 + j));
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
#if !ONBOARD_BOUND
    for (uint8_t i = 0; i < SMA_COUNT; i++) cap_counts[i] = HORTON_DUTY_FULL;
#endif
    uart_init();
    max31855_init();
    angle_init();
    wdt_enable(WDTO_60MS);
    set_sleep_mode(SLEEP_MODE_IDLE);
    sei();

    static const uint8_t idle = 0x00; /* ends whatever the host had buffered */
    uart_write(&idle, 1);
    send_hello();

    next_ms = tick_millis();
    uint32_t petted_ms = next_ms;
    for (;;) {
        serve_rx();
        uint32_t now = tick_millis();
        /* Once per ms, not per pass: the watchdog sees a loop that stopped
         * all the same (and simavr runs ~15x slower with a wdr per pass). */
        if (now != petted_ms) {
            wdt_reset();
            petted_ms = now;
            /* The interrupts' counts, once a ms too, not per wake-up (the
             * loop wakes for every UART byte). */
            horton_stats.hold_expiries = tick_hold_expiries();
            horton_stats.bound_expiries = tick_bound_expiries();
            horton_stats.rx_overruns = uart_rx_overruns();
        }
        if ((int32_t)(now - next_ms) >= 0) {
            if ((int32_t)(now - next_ms) >= PERIOD_MS) { /* fell behind: skip, no burst */
                horton_stats.frames_skipped++;
                next_ms = now;
            }
            next_ms += PERIOD_MS;
            sample_and_send();
        }
        /* Until the 1-ms tick or a byte in or out, unless the next pass is
         * due: nothing in the loop can be due before one of those. */
        idle_while(pass_not_due);
    }
}
