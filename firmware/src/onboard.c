#include "onboard.h"

#include <math.h>

static int finite(float x) { return isfinite(x); }

int horton_model_usable(const horton_model_t *m) {
    if (m->horizon_ms < 1 || m->horizon_ms > HORTON_HORIZON_MS_MAX) return 0;
    for (uint8_t i = 0; i < 10; i++) {
        const horton_wire_bound_t *w = &m->wires[i];
        if (!(finite(w->switch_c) && finite(w->hot_k0) && finite(w->hot_k1) &&
              finite(w->cold_k0) && finite(w->cold_k1)))
            return 0;
        if (!(w->hot_k1 >= 0.0f && w->cold_k1 >= 0.0f)) return 0;
    }
    return 1;
}

float horton_u_max(const horton_wire_bound_t *w, float t_c) {
    if (t_c >= w->switch_c) return w->hot_k0 - w->hot_k1 * t_c;
    return w->cold_k0 - w->cold_k1 * t_c;
}

uint16_t horton_cap_counts(const horton_wire_bound_t *w, int16_t centi_c) {
    if (centi_c == HORTON_FIXED_INVALID) return 0;
    float t_c = (float)centi_c / 100.0f;
    /* One count less than the bound covers the float evaluation. */
    float c = horton_u_max(w, t_c) * (float)HORTON_DUTY_FULL - 1.0f;
    if (c >= (float)HORTON_DUTY_FULL) return HORTON_DUTY_FULL;
    if (c > 0.0f) return (uint16_t)c;
    return 0; /* also NaN */
}
