/* Timer 2: a 1 kHz tick that keeps the microsecond clock and runs the hold
 * watchdog, in its interrupt, whatever the main loop is doing. */
#ifndef HORTON_TICK_H
#define HORTON_TICK_H

#include <stdint.h>

void tick_init(void);
/* micros() since boot, 4 us resolution; wraps every 2^32 us. */
uint32_t tick_micros(void);
/* Milliseconds since boot. */
uint32_t tick_millis(void);
/* A valid command was applied: the hold starts again. Call with the
 * outputs set, interrupts off (see main.c). */
void tick_hold_refresh(void);
/* Times the hold zeroed the outputs. */
uint32_t tick_hold_expiries(void);

#endif
