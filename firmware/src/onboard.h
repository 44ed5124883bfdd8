/* The second gate: the robot's own bound from the host's model frame
 * (crates/horton-protocol/PROTOCOL.md "Model"), evaluated on each fresh
 * reading. Pure C99, no AVR registers: the host test
 * (tests/tests/firmware_bound.rs) compiles this same file with gcc and
 * compares it with crates/horton-safety's bound. The Rust twin is
 * crates/horton-protocol/src/onboard.rs. */
#ifndef HORTON_ONBOARD_H
#define HORTON_ONBOARD_H

#include <stdint.h>

#include "protocol.h"

/* A horizon in 1..=HORTON_HORIZON_MS_MAX, every number finite, every slope >= 0. */
int horton_model_usable(const horton_model_t *m);
/* u_max of wire bound w at the reading t_c (C), unclamped, in float. */
float horton_u_max(const horton_wire_bound_t *w, float t_c);
/* The cap in duty counts for a reading in 0.01 C: u_max less one count,
 * floored, in 0..=10000; 0 for an invalid reading. */
uint16_t horton_cap_counts(const horton_wire_bound_t *w, int16_t centi_c);

#endif
