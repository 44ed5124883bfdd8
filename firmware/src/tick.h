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
/* A model frame with this horizon was taken: the caps count as expired
 * until the first tick_bound_refresh. */
void tick_bound_start(uint16_t horizon_ms);
/* A sampling pass that started age_ms whole ticks ago capped every wire. */
void tick_bound_refresh(uint16_t age_ms);
/* The caps rest on readings younger than the horizon (always 1 in a build
 * without the onboard bound). */
uint8_t tick_bound_fresh(void);
/* Neither the hold nor the horizon has zeroed the outputs since. */
uint8_t tick_outputs_live(void);
/* Times the horizon zeroed the outputs. */
uint32_t tick_bound_expiries(void);

#endif
