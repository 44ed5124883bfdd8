/* The robot side of the Horton serial protocol, version 2
 * (crates/horton-protocol/PROTOCOL.md): CRC-32, COBS, frame building and the
 * host -> robot frame decoder. Pure C99, no AVR registers: it is also built
 * on the host for the codec test (firmware/test/codec_test.c). */
#ifndef HORTON_PROTOCOL_H
#define HORTON_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

#define HORTON_VERSION 0x02
#define HORTON_HELLO 0x01
#define HORTON_SENSOR 0x02
#define HORTON_HELLO_REQUEST 0x81
#define HORTON_COMMAND 0x82
#define HORTON_MODEL 0x83
#define HORTON_DUTY_FULL 10000u
#define HORTON_FIXED_INVALID INT16_MIN
#define HORTON_RX_MAX 209 /* longest host -> robot frame (model), COBS, no delimiter */
#define HORTON_HORIZON_MS_MAX 1000
/* Sensor valid bit 15: the robot holds a valid model frame. */
#define HORTON_VALID_MODEL_HELD 0x8000u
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

/* One wire's bound: u_max = k0 - k1 * T, the hot line where T >= switch_c
 * (PROTOCOL.md "Model"). */
typedef struct __attribute__((packed)) {
    float switch_c, hot_k0, hot_k1, cold_k0, cold_k1;
} horton_wire_bound_t;

typedef struct __attribute__((packed)) {
    uint16_t horizon_ms;
    horton_wire_bound_t wires[10];
} horton_model_t; /* 202 bytes */

/* Why a run was dropped; counted in horton_rx_t. */
typedef struct {
    uint32_t ok, oversize, malformed, bad_crc, bad_version;
} horton_rx_stats_t;

/* What a completed run turned out to be. */
typedef enum {
    HORTON_RX_NONE = 0, /* idle line, or a dropped run */
    HORTON_RX_GOT_HELLO_REQUEST,
    HORTON_RX_GOT_COMMAND,
    HORTON_RX_GOT_MODEL,
} horton_rx_result_t;

/* Where a completed run's payload goes. */
typedef struct {
    horton_command_t command;
    horton_model_t model;
} horton_rx_frame_t;

typedef struct {
    uint8_t buf[HORTON_RX_MAX];
    uint8_t len; /* HORTON_RX_MAX < 256 */
    uint8_t oversize; /* discarding up to the next 0x00 */
    horton_rx_stats_t stats;
} horton_rx_t;

uint32_t horton_crc32(const uint8_t *p, size_t n);
/* Its table, for the codec test (on the AVR it is in flash: pgm_read_dword). */
extern const uint32_t CRC32_TABLE[256];
size_t horton_cobs_encode(const uint8_t *in, size_t n, uint8_t *out);
int horton_cobs_decode(const uint8_t *in, size_t n, uint8_t *out);
/* A whole wire frame (COBS + 0x00) into wire (>= HORTON_WIRE_MAX bytes). */
size_t horton_frame(uint8_t type, const void *payload, size_t n, uint8_t *wire);

void horton_rx_init(horton_rx_t *rx);
/* Feeds one byte; at a frame's 0x00 returns what it was, filling
 * out->command for a command, out->model for a model frame. */
horton_rx_result_t horton_rx_push(horton_rx_t *rx, uint8_t byte, horton_rx_frame_t *out);

#endif
