/* Ten fast-PWM outputs on the 16-bit timers 3, 4, 5 and 1 (pins in
 * firmware/README.md): PWM_PERIOD ticks of 16 MHz, 10 kHz. */
#ifndef HORTON_PWM_H
#define HORTON_PWM_H

#include <stdint.h>

#define PWM_PERIOD 1600u /* ICRn = PWM_PERIOD - 1 */

/* Every output low and driven, timers running. */
void pwm_init(void);
/* Duty counts (0..=10000) to the timers, floored: the pin is high for
 * high = counts * PWM_PERIOD / 10000 ticks of each PWM_PERIOD. In fast PWM
 * the pin is high for OCR + 1 ticks of TOP + 1, so OCR = high - 1 (the
 * protocol's `counts * TOP / 10000` would round up by up to a tick here);
 * high = 0 disconnects the compare unit and drives the pin low, since
 * OCR = 0 still gives a one-tick pulse. */
void pwm_set(const uint16_t duty_counts[10]);
/* Output i to zero at once. */
void pwm_off_one(uint8_t i);
/* Every output to zero at once; safe from an interrupt. */
void pwm_all_off(void);

#endif
