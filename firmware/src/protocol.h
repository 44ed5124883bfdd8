/* The robot side of the Horton serial protocol, version 1
 * (crates/horton-protocol/PROTOCOL.md): CRC-32, COBS, frame building and the
 * host -> robot frame decoder. Pure C99, no AVR registers: it is also built
 * on the host for the codec test (firmware/test/codec_test.c). */
#ifndef HORTON_PROTOCOL_H
#define HORTON_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

#define HORTON_VERSION 0x01
#define HORTON_HELLO 0x01
#define HORTON_SENSOR 0x02
#define HORTON_HELLO_REQUEST 0x81
#define HORTON_COMMAND 0x82
#define HORTON_DUTY_FULL 10000u
#define HORTON_FIXED_INVALID INT16_MIN
#define HORTON_RX_MAX 31 /* longest host -> robot frame, COBS, no delimiter */
#define HORTON_WIRE_MAX 48 /* longest robot -> host frame on the wire */

typedef struct __attribute__((packed)) {
    uint8_t protocol_version, sma_count, limb_count;
    uint16_t hold_ms, period_ms;
} horton_hello_t;

typedef struct __attribute__((packed)) {
    uint32_t seq, mcu_time_us;
    int16_t temperature_centi_c[10];
    int16_t alpha_centi_deg[5];
    uint16_t valid;
} horton_sensor_t;

typedef struct __attribute__((packed)) {
    uint32_t seq;
    uint16_t duty_counts[10];
} horton_command_t;

/* Why a run was dropped; counted in horton_rx_t. */
typedef struct {
    uint32_t ok, oversize, malformed, bad_crc, bad_version;
} horton_rx_stats_t;

/* What a completed run turned out to be. */
typedef enum {
    HORTON_RX_NONE = 0, /* idle line, or a dropped run */
    HORTON_RX_GOT_HELLO_REQUEST,
    HORTON_RX_GOT_COMMAND,
} horton_rx_result_t;

typedef struct {
    uint8_t buf[HORTON_RX_MAX];
    uint8_t len;
    uint8_t oversize; /* discarding up to the next 0x00 */
    horton_rx_stats_t stats;
} horton_rx_t;

uint32_t horton_crc32(const uint8_t *p, size_t n);
size_t horton_cobs_encode(const uint8_t *in, size_t n, uint8_t *out);
int horton_cobs_decode(const uint8_t *in, size_t n, uint8_t *out);
/* A whole wire frame (COBS + 0x00) into wire (>= HORTON_WIRE_MAX bytes). */
size_t horton_frame(uint8_t type, const void *payload, size_t n, uint8_t *wire);

void horton_rx_init(horton_rx_t *rx);
/* Feeds one byte; at a frame's 0x00 returns what it was, filling *cmd for
 * a command. */
horton_rx_result_t horton_rx_push(horton_rx_t *rx, uint8_t byte, horton_command_t *cmd);

#endif
