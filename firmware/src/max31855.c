#include "max31855.h"

#include "protocol.h"

#ifdef __AVR__
#include <avr/io.h>

/* CS of wire i: PA0..PA7 (D22..D29), then PC0 (D37), PC1 (D36). Active low. */
static void cs(uint8_t i, uint8_t low) {
    if (i < 8) {
        if (low) PORTA &= (uint8_t)~(1u << i);
        else PORTA |= (uint8_t)(1u << i);
    } else {
        uint8_t bit = (uint8_t)(1u << (i - 8));
        if (low) PORTC &= (uint8_t)~bit;
        else PORTC |= bit;
    }
}

void max31855_init(void) {
    PORTA = 0xFF;
    DDRA = 0xFF;
    PORTC |= (1 << PC0) | (1 << PC1);
    DDRC |= (1 << PC0) | (1 << PC1);
    /* SS (PB0, D53) must be an output for master mode; SCK PB1, MOSI PB2. */
    PORTB |= (1 << PB0);
    DDRB |= (1 << PB0) | (1 << PB1) | (1 << PB2);
    /* Master, mode 0, clock/4 = 4 MHz (the MAX31855 allows 5 MHz). */
    SPCR = (1 << SPE) | (1 << MSTR);
}

static uint8_t spi_byte(void) {
    SPDR = 0x00;
    while (!(SPSR & (1 << SPIF))) {
    }
    return SPDR;
}

uint32_t max31855_read_word(uint8_t i) {
    cs(i, 1);
    uint32_t w = 0;
    for (uint8_t k = 0; k < 4; k++) w = (w << 8) | spi_byte();
    cs(i, 0);
    return w;
}
#endif

int16_t max31855_centi_c(uint32_t w) {
    /* D16 fault; D17 and D3 always read 0 on a working chip. */
    if (w == 0 || (w & 0x00010000UL) || (w & 0x00020008UL)) return HORTON_FIXED_INVALID;
    int16_t quarter = (int16_t)(uint16_t)(w >> 16) >> 2; /* D31..D18, signed, 0.25 C */
    int32_t centi = (int32_t)quarter * 25;
    if (centi > 32767) centi = 32767;
    if (centi < -32767) centi = -32767;
    return (int16_t)centi;
}
