/* Analog bend sensors: limb j on ADCj (A0..A4), AVCC reference, 10 bits.
 * alpha = (adc - 512) * 180 / 1024 degrees (+-90 deg over 0..5 V); a reading
 * at either rail (0 or 1023) is an open or shorted sensor: invalid. */
#include "angle.h"

#include <avr/interrupt.h>
#include <avr/io.h>

#include "protocol.h"

void angle_init(void) {
    ADMUX = (1 << REFS0); /* AVCC */
    /* 125 kHz; the conversion-complete interrupt only wakes the core (the
     * caller's idle sleeps until an interrupt). */
    ADCSRA = (1 << ADEN) | (1 << ADIE) | (1 << ADPS2) | (1 << ADPS1) | (1 << ADPS0);
    DIDR0 = 0x1F;
}

EMPTY_INTERRUPT(ADC_vect);

uint8_t angle_busy(void) { return (ADCSRA & (1 << ADSC)) != 0; }

uint8_t angle_read(uint8_t j, int16_t *alpha, void (*idle)(void)) {
    ADMUX = (uint8_t)((1 << REFS0) | (j & 0x07));
    ADCSRB &= (uint8_t)~(1 << MUX5);
    ADCSRA |= (1 << ADSC);
    while (ADCSRA & (1 << ADSC)) idle();
    uint16_t adc = ADC;
    if (adc == 0 || adc >= 1023) {
        *alpha = HORTON_FIXED_INVALID;
        return 0;
    }
    /* / 1024 rounding toward zero, as a shift of the magnitude (avr-gcc -Os
     * calls the 32-bit divide for a signed / 1024). */
    int32_t x = ((int32_t)adc - 512) * 18000L;
    *alpha = (int16_t)(x >= 0 ? x >> 10 : -((-x) >> 10));
    return 1;
}
