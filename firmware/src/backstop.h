/* The fixed backstop: a wire read above BACKSTOP_C is forced to zero until it
 * reads below BACKSTOP_RELEASE_C; a wire whose thermocouple failed is forced
 * to zero too (the board cannot see it). Pure, host-testable. */
#ifndef HORTON_BACKSTOP_H
#define HORTON_BACKSTOP_H

#include <stdint.h>

typedef struct {
    uint16_t tripped; /* bit i: wire i forced to zero */
    uint32_t trips;   /* times a wire tripped */
} backstop_t;

/* A fresh reading (centi-C, HORTON_FIXED_INVALID for a failed read). */
void backstop_update(backstop_t *b, const int16_t temperature_centi_c[10], uint16_t valid,
                     int16_t trip_centi_c, int16_t release_centi_c);
/* Zeroes the duties of tripped wires. */
void backstop_apply(const backstop_t *b, uint16_t duty_counts[10]);

#endif
