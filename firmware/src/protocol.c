/* See protocol.h. The receive checks follow PROTOCOL.md "Receiving", in its
 * order. */
#include "protocol.h"

#include <string.h>

#include "onboard.h"

uint32_t horton_crc32(const uint8_t *p, size_t n) {
    uint32_t crc = 0xFFFFFFFFUL;
    while (n--) {
        crc ^= *p++;
        for (uint8_t k = 0; k < 8; k++)
            crc = (crc >> 1) ^ (0xEDB88320UL & (0UL - (crc & 1UL)));
    }
    return ~crc;
}

size_t horton_cobs_encode(const uint8_t *in, size_t n, uint8_t *out) {
    uint8_t *code_p = out, *o = out + 1, code = 1;
    for (size_t i = 0; i < n; i++) {
        if (in[i]) {
            *o++ = in[i];
            code++;
        }
        if (!in[i] || code == 0xFF) {
            *code_p = code;
            code = 1;
            code_p = o;
            if (!in[i] || i + 1 < n) o++;
        }
    }
    if (code_p != o) *code_p = code;
    return (size_t)(o - out);
}

int horton_cobs_decode(const uint8_t *in, size_t n, uint8_t *out) {
    size_t i = 0, o = 0;
    while (i < n) {
        uint8_t code = in[i++];
        if (code == 0 || i + code - 1 > n) return -1;
        for (uint8_t k = 1; k < code; k++) out[o++] = in[i++];
        if (code != 0xFF && i < n) out[o++] = 0;
    }
    return (int)o;
}

size_t horton_frame(uint8_t type, const void *payload, size_t n, uint8_t *wire) {
    uint8_t raw[2 + 40 + 4]; /* robot -> host frames only */
    raw[0] = HORTON_VERSION;
    raw[1] = type;
    memcpy(raw + 2, payload, n);
    uint32_t crc = horton_crc32(raw, 2 + n);
    for (uint8_t b = 0; b < 4; b++) raw[2 + n + b] = (uint8_t)(crc >> (8 * b));
    size_t len = horton_cobs_encode(raw, 2 + n + 4, wire);
    wire[len++] = 0x00;
    return len;
}

void horton_rx_init(horton_rx_t *rx) { memset(rx, 0, sizeof *rx); }

static uint32_t le32(const uint8_t *p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static horton_rx_result_t finish(horton_rx_t *rx, horton_rx_frame_t *out) {
    uint8_t raw[HORTON_RX_MAX];
    int n = horton_cobs_decode(rx->buf, rx->len, raw);
    if (n < 6) { /* a code byte past the end, or too short */
        rx->stats.malformed++;
        return HORTON_RX_NONE;
    }
    if (horton_crc32(raw, (size_t)n - 4) != le32(raw + n - 4)) {
        rx->stats.bad_crc++;
        return HORTON_RX_NONE;
    }
    if (raw[0] != HORTON_VERSION) {
        rx->stats.bad_version++;
        return HORTON_RX_NONE;
    }
    size_t payload = (size_t)n - 6;
    if (raw[1] == HORTON_HELLO_REQUEST && payload == 0) {
        rx->stats.ok++;
        return HORTON_RX_GOT_HELLO_REQUEST;
    }
    if (raw[1] == HORTON_COMMAND && payload == sizeof(horton_command_t)) {
        horton_command_t c;
        memcpy(&c, raw + 2, sizeof c); /* little-endian, as on the AVR and x86 */
        for (uint8_t i = 0; i < 10; i++) {
            if (c.duty_counts[i] > HORTON_DUTY_FULL) {
                rx->stats.malformed++;
                return HORTON_RX_NONE;
            }
        }
        out->command = c;
        rx->stats.ok++;
        return HORTON_RX_GOT_COMMAND;
    }
    if (raw[1] == HORTON_MODEL && payload == sizeof(horton_model_t)) {
        memcpy(&out->model, raw + 2, sizeof out->model);
        if (!horton_model_usable(&out->model)) {
            rx->stats.malformed++;
            return HORTON_RX_NONE;
        }
        rx->stats.ok++;
        return HORTON_RX_GOT_MODEL;
    }
    rx->stats.malformed++;
    return HORTON_RX_NONE;
}

horton_rx_result_t horton_rx_push(horton_rx_t *rx, uint8_t byte, horton_rx_frame_t *out) {
    if (byte != 0x00) {
        if (rx->oversize) return HORTON_RX_NONE;
        if (rx->len >= HORTON_RX_MAX) {
            rx->oversize = 1;
            rx->len = 0;
            rx->stats.oversize++;
            return HORTON_RX_NONE;
        }
        rx->buf[rx->len++] = byte;
        return HORTON_RX_NONE;
    }
    if (rx->oversize) {
        rx->oversize = 0;
        return HORTON_RX_NONE;
    }
    if (rx->len == 0) return HORTON_RX_NONE; /* idle line */
    horton_rx_result_t r = finish(rx, out);
    rx->len = 0;
    return r;
}
