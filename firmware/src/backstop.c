#include "backstop.h"

#include "protocol.h"

void backstop_update(backstop_t *b, const int16_t t[10], uint16_t valid, int16_t trip_centi_c,
                     int16_t release_centi_c) {
    for (uint8_t i = 0; i < 10; i++) {
        uint16_t bit = (uint16_t)1u << i;
        uint8_t ok = (valid & bit) && t[i] != HORTON_FIXED_INVALID;
        if (!ok || t[i] > trip_centi_c) {
            if (!(b->tripped & bit)) b->trips++;
            b->tripped |= bit;
        } else if (t[i] < release_centi_c) {
            b->tripped &= (uint16_t)~bit;
        }
    }
}

void backstop_apply(const backstop_t *b, uint16_t d[10]) {
    for (uint8_t i = 0; i < 10; i++)
        if (b->tripped & ((uint16_t)1u << i)) d[i] = 0;
}
