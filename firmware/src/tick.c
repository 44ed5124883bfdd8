#include "tick.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "config.h"
#include "pwm.h"

static volatile uint32_t millis_count;
/* Ticks since the last valid command; saturates. Starts expired: boot is
 * all-zero anyway. */
static volatile uint16_t ticks_since_command = HOLD_MS;
static volatile uint32_t hold_expiries;
/* The onboard bound's horizon (0: none held) and the age in ticks of the
 * oldest reading the caps rest on; saturates at the horizon. */
static volatile uint16_t horizon_ticks;
static volatile uint16_t ticks_since_bound;
static volatile uint32_t bound_expiries;

void tick_init(void) {
    /* CTC, clock/64, 250 counts: 1 ms. */
    TCCR2A = (1 << WGM21);
    OCR2A = 249;
    TCNT2 = 0;
    TIMSK2 = (1 << OCIE2A);
    TCCR2B = (1 << CS22);
}

/* A command applied k ticks ago arrived between k-1 and k ms ago; zeroing at
 * k = HOLD_MS never holds it longer than HOLD_MS. */
ISR(TIMER2_COMPA_vect) {
    millis_count++;
    uint16_t t = ticks_since_command;
    if (t < HOLD_MS) {
        t++;
        ticks_since_command = t;
        if (t == HOLD_MS) {
            pwm_all_off();
            hold_expiries++;
        }
    }
    /* Same counting for the caps' age: zeroed never later than the horizon
     * after the reading (tick_bound_refresh is given whole ticks since the
     * pass started, before its first reading). */
    uint16_t b = ticks_since_bound, h = horizon_ticks;
    if (h && b < h) {
        b++;
        ticks_since_bound = b;
        if (b == h) {
            pwm_all_off();
            bound_expiries++;
        }
    }
}

uint32_t tick_micros(void) {
    uint32_t ms;
    uint8_t cnt, pending;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        ms = millis_count;
        cnt = TCNT2;
        pending = TIFR2 & (1 << OCF2A);
        if (pending && cnt < 249) ms++; /* the tick came while we read */
    }
    return ms * 1000UL + (uint32_t)cnt * 4UL;
}

uint32_t tick_millis(void) {
    uint32_t ms;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { ms = millis_count; }
    return ms;
}

void tick_hold_refresh(void) { ticks_since_command = 0; }

void tick_bound_start(uint16_t horizon_ms) {
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        horizon_ticks = horizon_ms;
        ticks_since_bound = horizon_ms; /* expired until the first pass */
    }
}

void tick_bound_refresh(uint16_t age_ms) {
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        uint16_t h = horizon_ticks;
        ticks_since_bound = age_ms < h ? age_ms : h;
    }
}

uint8_t tick_bound_fresh(void) {
    uint8_t fresh;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
#if ONBOARD_BOUND
        fresh = horizon_ticks != 0 && ticks_since_bound < horizon_ticks;
#else
        fresh = 1;
#endif
    }
    return fresh;
}

uint8_t tick_outputs_live(void) {
    uint8_t live;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { live = ticks_since_command < HOLD_MS && tick_bound_fresh(); }
    return live;
}

uint32_t tick_bound_expiries(void) {
    uint32_t n;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { n = bound_expiries; }
    return n;
}

uint32_t tick_hold_expiries(void) {
    uint32_t n;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { n = hold_expiries; }
    return n;
}
