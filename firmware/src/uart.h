/* UART0 (the USB serial of the Mega), 8N1, interrupt-driven ring buffers. */
#ifndef HORTON_UART_H
#define HORTON_UART_H

#include <stddef.h>
#include <stdint.h>

void uart_init(void);
/* The next received byte, or -1. */
int16_t uart_read(void);
/* Whether a received byte waits to be read. */
uint8_t uart_rx_pending(void);
/* Queues bytes; returns 0 if they do not fit (nothing queued). */
uint8_t uart_write(const uint8_t *p, size_t n);
/* Bytes lost because the receive ring was full. */
uint32_t uart_rx_overruns(void);

#endif
