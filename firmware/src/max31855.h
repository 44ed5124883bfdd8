/* Ten MAX31855 thermocouple converters on the hardware SPI (chip selects in
 * firmware/README.md). */
#ifndef HORTON_MAX31855_H
#define HORTON_MAX31855_H

#include <stdint.h>

void max31855_init(void);
/* The raw 32-bit word of converter i (0..9). */
uint32_t max31855_read_word(uint8_t i);
/* A word to centi-degrees C; HORTON_FIXED_INVALID for a fault bit, a
 * reserved bit set or an all-zero word (no chip answering). Pure. */
int16_t max31855_centi_c(uint32_t word);

#endif
