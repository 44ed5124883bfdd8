#include "pwm.h"

#include <avr/io.h>

_Static_assert(PWM_PERIOD % 400u == 0 && PWM_PERIOD / 400ul * 10000ul <= 65535ul,
               "pwm_set's 16-bit counts * PWM_PERIOD / 10000");

/* One output: its compare register, control register and COMnx1 bit, port. */
typedef struct {
    volatile uint16_t *ocr;
    volatile uint8_t *tccra;
    uint8_t com_bit;
    volatile uint8_t *port;
    volatile uint8_t *ddr;
    uint8_t pin;
} pwm_out_t;

/* Wire order of PROTOCOL.md: L1+ L1- L2+ L2- L3+ L3- S1+ S1- S2+ S2-. */
static const pwm_out_t OUT[10] = {
    {&OCR3A, &TCCR3A, COM3A1, &PORTE, &DDRE, PE3}, /* D5  */
    {&OCR3B, &TCCR3A, COM3B1, &PORTE, &DDRE, PE4}, /* D2  */
    {&OCR3C, &TCCR3A, COM3C1, &PORTE, &DDRE, PE5}, /* D3  */
    {&OCR4A, &TCCR4A, COM4A1, &PORTH, &DDRH, PH3}, /* D6  */
    {&OCR4B, &TCCR4A, COM4B1, &PORTH, &DDRH, PH4}, /* D7  */
    {&OCR4C, &TCCR4A, COM4C1, &PORTH, &DDRH, PH5}, /* D8  */
    {&OCR5A, &TCCR5A, COM5A1, &PORTL, &DDRL, PL3}, /* D46 */
    {&OCR5B, &TCCR5A, COM5B1, &PORTL, &DDRL, PL4}, /* D45 */
    {&OCR5C, &TCCR5A, COM5C1, &PORTL, &DDRL, PL5}, /* D44 */
    {&OCR1A, &TCCR1A, COM1A1, &PORTB, &DDRB, PB5}, /* D11 */
};

void pwm_init(void) {
    /* INT4/INT5 share PE4/PE5 with OC3B/OC3C. They stay masked (EIMSK = 0);
     * edge sense instead of the reset's low level only because simavr
     * polls a low-level INTn pin at every cycle (~10x slower), set before
     * the pins become outputs. */
    EICRB = (1 << ISC41) | (1 << ISC40) | (1 << ISC51) | (1 << ISC50);
    for (uint8_t i = 0; i < 10; i++) {
        *OUT[i].port &= (uint8_t)~(1u << OUT[i].pin);
        *OUT[i].ddr |= (uint8_t)(1u << OUT[i].pin);
        *OUT[i].ocr = 0;
    }
    PORTB &= (uint8_t)~(1 << PB7);
    DDRB |= (1 << PB7);
    /* Mode 14: fast PWM, TOP = ICRn; clock/1. Compare units disconnected. */
    TCCR1A = (1 << WGM11); ICR1 = PWM_PERIOD - 1; TCCR1B = (1 << WGM13) | (1 << WGM12) | (1 << CS10);
    TCCR3A = (1 << WGM31); ICR3 = PWM_PERIOD - 1; TCCR3B = (1 << WGM33) | (1 << WGM32) | (1 << CS30);
    TCCR4A = (1 << WGM41); ICR4 = PWM_PERIOD - 1; TCCR4B = (1 << WGM43) | (1 << WGM42) | (1 << CS40);
    TCCR5A = (1 << WGM51); ICR5 = PWM_PERIOD - 1; TCCR5B = (1 << WGM53) | (1 << WGM52) | (1 << CS50);
}

void pwm_set(const uint16_t d[10]) {
    uint16_t high[10];
    uint8_t any = 0;
    for (uint8_t i = 0; i < 10; i++) {
        uint16_t counts = d[i] > 10000u ? 10000u : d[i];
        /* counts * PWM_PERIOD / 10000 = counts * 4 / 25, floored; 16-bit
         * (<= 40000): a 32-bit divide per output per command was avoidable. */
        high[i] = (uint16_t)(counts * (uint16_t)(PWM_PERIOD / 400u)) / 25u;
        if (high[i]) any = 1;
    }
    /* Outputs on first, then off: a change from some outputs to others never
     * passes through all of them off (an instant a sampler of the pins, or
     * horton-hil's, would take for a zero). */
    for (uint8_t i = 0; i < 10; i++) {
        if (high[i]) {
            *OUT[i].ocr = high[i] - 1;
            *OUT[i].tccra |= (uint8_t)(1u << OUT[i].com_bit);
        }
    }
    for (uint8_t i = 0; i < 10; i++) {
        if (!high[i]) {
            *OUT[i].tccra &= (uint8_t)~(1u << OUT[i].com_bit);
            *OUT[i].port &= (uint8_t)~(1u << OUT[i].pin);
            *OUT[i].ocr = 0;
        }
    }
    /* The L LED (D13, PB7): on while any output is driven. */
    if (any) PORTB |= (1 << PB7);
    else PORTB &= (uint8_t)~(1 << PB7);
}

void pwm_off_one(uint8_t i) {
    *OUT[i].tccra &= (uint8_t)~(1u << OUT[i].com_bit);
    *OUT[i].port &= (uint8_t)~(1u << OUT[i].pin);
    *OUT[i].ocr = 0;
}

void pwm_all_off(void) {
    for (uint8_t i = 0; i < 10; i++) pwm_off_one(i);
    PORTB &= (uint8_t)~(1 << PB7);
}
