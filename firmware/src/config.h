/* Compile-time settings of the Horton firmware. Every value can be overridden
 * on the make command line (make HOLD_MS=30 ...); the host's config must
 * agree with what the hello says (hold_ms, period_ms; see
 * crates/horton-protocol/PROTOCOL.md). */
#ifndef HORTON_CONFIG_H
#define HORTON_CONFIG_H

#ifndef F_CPU
#define F_CPU 16000000UL
#endif
#ifndef BAUD
#define BAUD 115200UL
#endif
/* supervisor.hold_s of config/hardware.toml, in ms. */
#ifndef HOLD_MS
#define HOLD_MS 20
#endif
/* robot.period_ms. */
#ifndef PERIOD_MS
#define PERIOD_MS 10
#endif
/* supervisor.t_max_c, in whole C: the backstop releases a wire below it. */
#ifndef T_MAX_C
#define T_MAX_C 90
#endif
/* A wire read above this is forced to zero until it reads below
 * BACKSTOP_RELEASE_C. */
#ifndef BACKSTOP_C
#define BACKSTOP_C (T_MAX_C + 10)
#endif
#ifndef BACKSTOP_RELEASE_C
#define BACKSTOP_RELEASE_C T_MAX_C
#endif
/* 1: the onboard bound (onboard.c) caps every duty and nothing is driven
 * without a model frame. 0 is a test build only (the backstop shown on its
 * own): every duty as commanded, no model needed. */
#ifndef ONBOARD_BOUND
#define ONBOARD_BOUND 1
#endif
/* Test build only: the main loop hangs (interrupts on) when a command with
 * this seq arrives, to show the AVR watchdog resetting it. 0 = never. */
#ifndef TEST_HANG_ON_SEQ
#define TEST_HANG_ON_SEQ 0
#endif

#define SMA_COUNT 10
#define LIMB_COUNT 5

#endif
