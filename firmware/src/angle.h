/* The five bend-sensor readers, one interface for either implementation:
 * angle_adc.c (analog sensors on A0..A4, the build's default) or an I2C
 * BendLabs reader (not written yet; see firmware/README.md). */
#ifndef HORTON_ANGLE_H
#define HORTON_ANGLE_H

#include <stdint.h>

void angle_init(void);
/* Tip angle alpha of limb j (0..4) in centi-degrees; returns 0 for a failed
 * read (then the value is HORTON_FIXED_INVALID). Calls idle() while it waits
 * so that the caller can serve the UART. */
uint8_t angle_read(uint8_t j, int16_t *alpha_centi_deg, void (*idle)(void));
/* Whether a reading is in progress (idle() may sleep until it ends). */
uint8_t angle_busy(void);

#endif
