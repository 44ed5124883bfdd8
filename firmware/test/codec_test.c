/* Host test of the firmware's codec against crates/horton-protocol/PROTOCOL.md:
 * the test vectors are parsed from that page (as the Rust crate's tests do),
 * and the firmware's encoder must produce them byte for byte; its decoder must
 * accept the host frames and reject every corruption the page lists.
 * Usage: codec_test PROTOCOL.md */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "backstop.h"
#include "max31855.h"
#include "onboard.h"
#include "protocol.h"

static int failures;
#define CHECK(cond, ...)                                                                 \
    do {                                                                                 \
        if (!(cond)) {                                                                   \
            failures++;                                                                  \
            printf("FAIL %s:%d: ", __FILE__, __LINE__);                                  \
            printf(__VA_ARGS__);                                                         \
            printf("\n");                                                                \
        }                                                                                \
    } while (0)

/* The first "name : hex..." line for name after the line starting with
 * `after` (the wire vectors come first, then the raw ones). */
static size_t vector(const char *doc, const char *section, const char *name, uint8_t *out) {
    const char *p = strstr(doc, section);
    if (!p) return 0;
    size_t nlen = strlen(name);
    for (p = strchr(p, '\n'); p; p = strchr(p + 1, '\n')) {
        const char *l = p + 1;
        if (strncmp(l, name, nlen) == 0 && (l[nlen] == ' ' || l[nlen] == ':')) {
            const char *c = strchr(l, ':');
            size_t n = 0;
            for (c++; *c && *c != '\n';) {
                while (*c == ' ') c++;
                if (*c == '\n' || !*c) break;
                out[n++] = (uint8_t)strtoul(c, (char **)&c, 16);
            }
            return n;
        }
    }
    return 0;
}

static void hex(const uint8_t *p, size_t n) {
    for (size_t i = 0; i < n; i++) printf("%02x ", p[i]);
    printf("\n");
}

static void expect_frame(const char *name, const uint8_t *got, size_t n, const uint8_t *want,
                         size_t wn) {
    CHECK(n == wn && memcmp(got, want, n) == 0, "%s: the encoder's frame differs", name);
    if (n != wn || memcmp(got, want, n) != 0) {
        printf("  got:  ");
        hex(got, n);
        printf("  want: ");
        hex(want, wn);
    }
}

static horton_rx_frame_t got_frame;

static horton_rx_result_t feed(horton_rx_t *rx, const uint8_t *p, size_t n, horton_command_t *c) {
    horton_rx_result_t r = HORTON_RX_NONE;
    for (size_t i = 0; i < n; i++) {
        horton_rx_result_t k = horton_rx_push(rx, p[i], &got_frame);
        if (k != HORTON_RX_NONE) r = k;
    }
    if (r == HORTON_RX_GOT_COMMAND) *c = got_frame.command;
    return r;
}

static int16_t centi(double v) { return (int16_t)lround(v * 100.0); }

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: %s PROTOCOL.md\n", argv[0]);
        return 2;
    }
    FILE *f = fopen(argv[1], "rb");
    if (!f) {
        perror(argv[1]);
        return 2;
    }
    static char doc[1 << 17];
    size_t dn = fread(doc, 1, sizeof doc - 1, f);
    doc[dn] = 0;
    fclose(f);

    uint8_t want[256], raw_want[256], wire[256];
    const char *WIRE = "Each line is a whole frame", *RAW = "The same frames before COBS";

    CHECK(horton_crc32((const uint8_t *)"123456789", 9) == 0xCBF43926UL, "CRC check value");
    for (uint32_t i = 0; i < 256; i++) {
        uint32_t c = i;
        for (int k = 0; k < 8; k++) c = (c >> 1) ^ (0xEDB88320UL & (0UL - (c & 1UL)));
        CHECK(CRC32_TABLE[i] == c, "CRC32_TABLE[%u] is %08lx, the bitwise step gives %08lx", (unsigned)i,
              (unsigned long)CRC32_TABLE[i], (unsigned long)c);
    }

    /* hello */
    horton_hello_t h = {HORTON_VERSION, 10, 5, 20, 10};
    size_t wn = vector(doc, WIRE, "hello", want);
    CHECK(wn == 15, "hello vector not found in %s", argv[1]);
    expect_frame("hello", wire, horton_frame(HORTON_HELLO, &h, sizeof h, wire), want, wn);

    /* sensor */
    horton_sensor_t s = {1, 123456, {0}, {0}, 0};
    const double temps[10] = {25.0, 25.5, 30.25, -1.0, 0.0, 100.0, NAN, 42.42, 20.0, 21.0};
    const double alpha[5] = {0.0, 12.5, -12.5, 90.0, NAN};
    for (int i = 0; i < 10; i++) {
        s.temperature_centi_c[i] = isnan(temps[i]) ? HORTON_FIXED_INVALID : centi(temps[i]);
        if (!isnan(temps[i])) s.valid |= (uint16_t)(1u << i);
    }
    for (int j = 0; j < 5; j++) {
        s.alpha_centi_deg[j] = isnan(alpha[j]) ? HORTON_FIXED_INVALID : centi(alpha[j]);
        if (!isnan(alpha[j])) s.valid |= (uint16_t)(1u << (10 + j));
    }
    CHECK(s.valid == 0x3FBF, "sensor valid = %#x", s.valid);
    wn = vector(doc, WIRE, "sensor", want);
    CHECK(wn == 48, "sensor vector not found");
    expect_frame("sensor", wire, horton_frame(HORTON_SENSOR, &s, sizeof s, wire), want, wn);

    /* The raw (pre-COBS) vectors decode from the wire ones. */
    const char *names[] = {"hello", "sensor", "hello_request", "command", "model"};
    for (int k = 0; k < 5; k++) {
        size_t n = vector(doc, WIRE, names[k], want);
        size_t rn = vector(doc, RAW, names[k], raw_want);
        CHECK(n > 0 && rn > 0, "%s vector not found", names[k]);
        uint8_t raw[256];
        int got = horton_cobs_decode(want, n - 1, raw);
        CHECK(got == (int)rn && memcmp(raw, raw_want, rn) == 0, "%s: COBS decode", names[k]);
        CHECK(horton_cobs_encode(raw_want, rn, raw) == n - 1 && memcmp(raw, want, n - 1) == 0,
              "%s: COBS encode", names[k]);
    }

    /* Host frames decode. */
    horton_rx_t rx;
    horton_rx_init(&rx);
    horton_command_t c;
    wn = vector(doc, WIRE, "hello_request", want);
    CHECK(feed(&rx, want, wn, &c) == HORTON_RX_GOT_HELLO_REQUEST, "hello_request not decoded");
    uint8_t cmd[64];
    size_t cn = vector(doc, WIRE, "command", cmd);
    memset(&c, 0, sizeof c);
    CHECK(feed(&rx, cmd, cn, &c) == HORTON_RX_GOT_COMMAND, "command not decoded");
    const uint16_t counts[10] = {0, 2500, 5000, 10000, 3000, 0, 0, 0, 0, 6999};
    CHECK(c.seq == 258 && memcmp(c.duty_counts, counts, sizeof counts) == 0, "command fields");
    CHECK(rx.stats.ok == 2, "ok = %u", rx.stats.ok);

    /* The model vector decodes to its documented numbers. */
    uint8_t mw[256];
    size_t mn = vector(doc, WIRE, "model", mw);
    CHECK(mn == 210, "model vector: %zu bytes", mn);
    CHECK(feed(&rx, mw, mn, &c) == HORTON_RX_GOT_MODEL, "model not decoded");
    {
        const horton_model_t *m = &got_frame.model;
        CHECK(sizeof *m == 202 && m->horizon_ms == 20, "model horizon");
        for (int i = 0; i < 10; i++) {
            const horton_wire_bound_t *w = &m->wires[i];
            CHECK(w->switch_c == 25.0f + (float)i && w->hot_k0 == 20.0f && w->hot_k1 == 0.25f &&
                      w->cold_k0 == 30.0f && w->cold_k1 == 0.5f,
                  "model wire %d", i);
        }
        /* Wire 0 (switch 25 C): hot line at 40 C: 20 - 10 = 10 -> full;
         * at 79 C: 20 - 19.75 = 0.25 -> 2500 - 1 counts; cold at 24 C:
         * 30 - 12 = 18 -> full; at 80 C: 0. */
        CHECK(horton_cap_counts(&m->wires[0], 4000) == 10000, "cap at 40 C");
        CHECK(horton_cap_counts(&m->wires[0], 7900) == 2499, "cap at 79 C: %u",
              horton_cap_counts(&m->wires[0], 7900));
        CHECK(horton_cap_counts(&m->wires[0], 2400) == 10000, "cap at 24 C");
        CHECK(horton_cap_counts(&m->wires[0], 8000) == 0, "cap at 80 C");
        CHECK(horton_cap_counts(&m->wires[0], HORTON_FIXED_INVALID) == 0, "cap, invalid reading");
        /* A NaN or a negative slope makes the frame malformed. */
        uint8_t raw[256], w2[256];
        size_t rn = vector(doc, RAW, "model", raw);
        for (int kind = 0; kind < 3; kind++) {
            uint8_t bad[256];
            memcpy(bad, raw, rn);
            if (kind == 0) { bad[2 + 2 + 4 + 3] = 0x7F; bad[2 + 2 + 4 + 2] = 0xC0; } /* hot_k0 0 = NaN */
            if (kind == 1) bad[2 + 2 + 20 * 9 + 19] |= 0x80;                          /* cold_k1 9 < 0 */
            if (kind == 2) { bad[2] = 0; bad[3] = 0; }                                 /* horizon 0 */
            uint32_t crc = horton_crc32(bad, rn - 4);
            for (int b = 0; b < 4; b++) bad[rn - 4 + b] = (uint8_t)(crc >> (8 * b));
            size_t n = horton_cobs_encode(bad, rn, w2);
            w2[n++] = 0;
            uint32_t before = rx.stats.malformed;
            CHECK(feed(&rx, w2, n, &c) == HORTON_RX_NONE && rx.stats.malformed == before + 1,
                  "bad model %d accepted", kind);
        }
    }

    /* Every single bit flip of the command is dropped and counted. */
    for (size_t i = 0; i + 1 < cn; i++) {
        for (int b = 0; b < 8; b++) {
            uint8_t bad[64];
            memcpy(bad, cmd, cn);
            bad[i] ^= (uint8_t)(1u << b);
            horton_rx_t r2;
            horton_rx_init(&r2);
            horton_rx_result_t res = feed(&r2, bad, cn, &c);
            /* A flip to 0x00 splits the frame: two runs, both dropped. */
            horton_rx_stats_t st = r2.stats;
            CHECK(res == HORTON_RX_NONE && st.ok == 0 &&
                      st.malformed + st.bad_crc + st.bad_version + st.oversize >= 1,
                  "flip byte %zu bit %d accepted", i, b);
        }
    }
    /* Oversize: 220 non-zero bytes (the longest frame is 209), then a good
     * command still decodes. */
    horton_rx_init(&rx);
    uint8_t junk[220];
    memset(junk, 0x55, sizeof junk);
    CHECK(feed(&rx, junk, sizeof junk, &c) == HORTON_RX_NONE, "junk");
    CHECK(feed(&rx, (const uint8_t *)"\0", 1, &c) == HORTON_RX_NONE && rx.stats.oversize == 1,
          "oversize counted");
    CHECK(feed(&rx, cmd, cn, &c) == HORTON_RX_GOT_COMMAND, "resync after oversize");
    /* Bad version with a good CRC. */
    {
        uint8_t raw[30], w[40];
        size_t rn = vector(doc, RAW, "command", raw);
        raw[0] = 0x01; /* version 1 */
        uint32_t crc = horton_crc32(raw, rn - 4);
        for (int b = 0; b < 4; b++) raw[rn - 4 + b] = (uint8_t)(crc >> (8 * b));
        size_t n = horton_cobs_encode(raw, rn, w);
        w[n++] = 0;
        horton_rx_init(&rx);
        CHECK(feed(&rx, w, n, &c) == HORTON_RX_NONE && rx.stats.bad_version == 1, "bad version");
        /* A count above 10000 is malformed. */
        raw[0] = HORTON_VERSION;
        raw[2 + 4] = 0x11; /* duty 0 = 0x2711 = 10001 */
        raw[2 + 5] = 0x27;
        crc = horton_crc32(raw, rn - 4);
        for (int b = 0; b < 4; b++) raw[rn - 4 + b] = (uint8_t)(crc >> (8 * b));
        n = horton_cobs_encode(raw, rn, w);
        w[n++] = 0;
        CHECK(feed(&rx, w, n, &c) == HORTON_RX_NONE && rx.stats.malformed == 1, "count > 10000");
    }

    /* MAX31855 words. */
    CHECK(max31855_centi_c((uint32_t)(100 << 2) << 16 | 0x1900) == 2500, "25 C");
    CHECK(max31855_centi_c((uint32_t)0xFFF0u << 16 | 0x1900) == -100, "-1 C");
    CHECK(max31855_centi_c(0x00010001UL | (100u << 18)) == HORTON_FIXED_INVALID, "fault bit");
    CHECK(max31855_centi_c(0) == HORTON_FIXED_INVALID, "no chip");
    CHECK(max31855_centi_c(0xFFFFFFFFUL) == HORTON_FIXED_INVALID, "MISO high");
    CHECK(max31855_centi_c((uint32_t)(1800 * 4) << 18) == 32767, "saturated");

    /* Backstop: trips above 100 C, releases below 90 C, an invalid reading trips. */
    backstop_t b = {0, 0};
    int16_t t[10];
    for (int i = 0; i < 10; i++) t[i] = 5000;
    t[3] = 10001;
    backstop_update(&b, t, 0x3FF, 10000, 9000);
    CHECK(b.tripped == (1u << 3) && b.trips == 1, "trip");
    t[3] = 9500;
    backstop_update(&b, t, 0x3FF, 10000, 9000);
    CHECK(b.tripped == (1u << 3), "still tripped between release and trip");
    uint16_t d[10] = {10000, 10000, 10000, 10000, 10000, 10000, 10000, 10000, 10000, 10000};
    backstop_apply(&b, d);
    CHECK(d[3] == 0 && d[2] == 10000, "apply");
    t[3] = 8999;
    backstop_update(&b, t, 0x3FF, 10000, 9000);
    CHECK(b.tripped == 0, "released");
    backstop_update(&b, t, 0x3FF & ~(1u << 7), 10000, 9000);
    CHECK(b.tripped == (1u << 7), "invalid reading forces the wire off");

    if (failures) {
        printf("codec_test: %d failure(s)\n", failures);
        return 1;
    }
    printf("codec_test: ok (vectors from %s)\n", argv[1]);
    return 0;
}
