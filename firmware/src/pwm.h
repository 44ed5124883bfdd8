/* Ten fast-PWM outputs on the 16-bit timers 3, 4, 5 and 1 (pins in
 * firmware/README.md). TOP = PWM_TOP at no prescaling: 10 kHz. */
#ifndef HORTON_PWM_H
#define HORTON_PWM_H

#include <stdint.h>

#define PWM_TOP 1600u

/* Every output low and driven, timers running. */
void pwm_init(void);
/* Duty counts (0..=10000) to the compare registers, floored:
 * ocr = counts * PWM_TOP / 10000. A zero duty disconnects the compare unit
 * and drives the pin low (fast PWM at OCR = 0 still gives a one-tick spike). */
void pwm_set(const uint16_t duty_counts[10]);
/* Output i to zero at once. */
void pwm_off_one(uint8_t i);
/* Every output to zero at once; safe from an interrupt. */
void pwm_all_off(void);

#endif
