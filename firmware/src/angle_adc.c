/* Analog bend sensors: limb j on ADCj (A0..A4), AVCC reference, 10 bits.
 * alpha = (adc - 512) * 180 / 1024 degrees (+-90 deg over 0..5 V); a reading
 * at either rail (0 or 1023) is an open or shorted sensor: invalid. */
#include "angle.h"

#include <avr/io.h>

#include "protocol.h"

void angle_init(void) {
    ADMUX = (1 << REFS0);                                               /* AVCC */
    ADCSRA = (1 << ADEN) | (1 << ADPS2) | (1 << ADPS1) | (1 << ADPS0); /* 125 kHz */
    DIDR0 = 0x1F;
}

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
    *alpha = (int16_t)(((int32_t)adc - 512) * 18000L / 1024L);
    return 1;
}
