# Horton firmware for the Arduino Mega 2560 (ATmega2560, 16 MHz).
#   make                          build/horton.elf, horton.elf and horton.hex
#   make flash PORT=/dev/ttyACM0  upload with avrdude (the Mega's stk500v2 bootloader)
#   make test                     the host tests (codec against PROTOCOL.md's vectors)
#   make HOLD_MS=30 PERIOD_MS=5   other settings (they must match the host's config)
#   make bound_eval               the onboard bound built for the host (tests/tests/firmware_bound.rs)
#   make variant NAME=hang CFLAGS_EXTRA=-DTEST_HANG_ON_SEQ=0xDEAD
#                                 a test build into build/hang/horton.elf

MCU      ?= atmega2560
F_CPU    ?= 16000000UL
BAUD     ?= 115200UL
PORT     ?= /dev/ttyACM0
CC       := avr-gcc
OBJCOPY  := avr-objcopy
SIZE     := avr-size
HOSTCC   ?= cc

SETTINGS := -DF_CPU=$(F_CPU) -DBAUD=$(BAUD)
ifdef HOLD_MS
SETTINGS += -DHOLD_MS=$(HOLD_MS)
endif
ifdef PERIOD_MS
SETTINGS += -DPERIOD_MS=$(PERIOD_MS)
endif
ifdef BACKSTOP_C
SETTINGS += -DBACKSTOP_C=$(BACKSTOP_C)
endif
ifdef BACKSTOP_RELEASE_C
SETTINGS += -DBACKSTOP_RELEASE_C=$(BACKSTOP_RELEASE_C)
endif

CFLAGS := -mmcu=$(MCU) -Os -std=gnu99 -Wall -Wextra -Werror -ffunction-sections \
          -fdata-sections $(SETTINGS) $(CFLAGS_EXTRA)
LDFLAGS := -mmcu=$(MCU) -Wl,--gc-sections
SRC := src/main.c src/protocol.c src/onboard.c src/backstop.c src/pwm.c src/tick.c src/uart.c \
       src/max31855.c src/angle_adc.c
BUILD ?= build
OBJ := $(patsubst src/%.c,$(BUILD)/%.o,$(SRC))

all: horton.elf horton.hex

horton.elf: $(BUILD)/horton.elf
	cp $< $@
	$(SIZE) $@

horton.hex: horton.elf
	$(OBJCOPY) -O ihex -R .eeprom $< $@

$(BUILD)/horton.elf: $(OBJ)
	$(CC) $(LDFLAGS) -o $@ $^

$(BUILD)/%.o: src/%.c src/*.h Makefile | $(BUILD)
	$(CC) $(CFLAGS) -c -o $@ $<

$(BUILD):
	mkdir -p $@

# A test build with other flags, in its own directory.
variant:
	$(MAKE) BUILD=build/$(NAME) CFLAGS_EXTRA='$(CFLAGS_EXTRA)' build/$(NAME)/horton.elf

flash: horton.hex
	@command -v avrdude >/dev/null || { echo "avrdude is not installed (apt-get install avrdude)"; exit 1; }
	@test -e $(PORT) || { echo "$(PORT): no such port (is the Mega plugged in? make flash PORT=...)"; exit 1; }
	avrdude -p $(MCU) -c wiring -P $(PORT) -b 115200 -D -U flash:w:horton.hex:i

build/host/codec_test: test/codec_test.c src/protocol.c src/onboard.c src/backstop.c src/max31855.c src/*.h
	mkdir -p build/host
	$(HOSTCC) -std=c99 -Wall -Wextra -Werror -Isrc -o $@ test/codec_test.c src/protocol.c \
	    src/onboard.c src/backstop.c src/max31855.c -lm

# The onboard bound on the host, for tests/tests/firmware_bound.rs (same source file).
build/host/bound_eval: test/bound_eval.c src/protocol.c src/onboard.c src/*.h
	mkdir -p build/host
	$(HOSTCC) -std=c99 -Wall -Wextra -Werror -Isrc -o $@ test/bound_eval.c src/protocol.c \
	    src/onboard.c -lm

bound_eval: build/host/bound_eval

test: build/host/codec_test
	./build/host/codec_test ../crates/horton-protocol/PROTOCOL.md

clean:
	rm -rf build horton.elf horton.hex

.PHONY: all flash test clean variant bound_eval
