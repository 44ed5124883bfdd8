/* The onboard bound (src/onboard.c) on the host, driven by
 * tests/tests/firmware_bound.rs: stdin is one model frame as it goes on the
 * wire (hex bytes on the first line), then one query per line,
 * "wire centi_c"; stdout is one line per query, "u_max cap_counts" (u_max
 * with 9 significant digits: exact for a float). The frame goes through the
 * firmware's own decoder (src/protocol.c); a frame it refuses prints
 * "refused" and exits 1. */
#include <stdio.h>
#include <stdlib.h>

#include "onboard.h"
#include "protocol.h"

int main(void) {
    static char line[4096];
    if (!fgets(line, sizeof line, stdin)) return 2;
    horton_rx_t rx;
    horton_rx_init(&rx);
    static horton_rx_frame_t frame;
    int got = 0;
    for (char *p = line; *p && *p != '\n';) {
        char *end;
        unsigned long b = strtoul(p, &end, 16);
        if (end == p) break;
        p = end;
        if (horton_rx_push(&rx, (uint8_t)b, &frame) == HORTON_RX_GOT_MODEL) got = 1;
    }
    if (!got) {
        printf("refused\n");
        return 1;
    }
    int wire, centi;
    while (scanf("%d %d", &wire, &centi) == 2) {
        if (wire < 0 || wire > 9) return 2;
        const horton_wire_bound_t *w = &frame.model.wires[wire];
        printf("%.9g %u\n", (double)horton_u_max(w, (float)(int16_t)centi / 100.0f),
               horton_cap_counts(w, (int16_t)centi));
    }
    return 0;
}
