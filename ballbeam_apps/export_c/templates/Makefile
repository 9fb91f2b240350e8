# The exported controller (ballbeam export-c).
#   make avr     build/controller.elf: the whole firmware for the ATmega328P (avr-gcc)
#   make host    build/libcontroller.so: the controller step for this machine
#   make cycles  build/cycles.elf: the controller step timed by Timer1, for simavr
#   make size    avr-size of build/controller.elf
# REAL=double builds the host library in binary64 (the AVR's double is binary32 anyway);
# CAPACITY=avr gives it the AVR's smaller update-clock capacities (ctl_params.h).
CTL_SRC := controller.c ctl_lqr.c ctl_clock.c ctl_mlp.c
HDR := $(wildcard *.h)
REAL ?= float
MCU ?= atmega328p
F_CPU ?= 16000000UL
CC ?= cc
AVR_CC ?= avr-gcc
AVR_CFLAGS := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -std=gnu99 -Wall -Wextra -ffunction-sections \
	-fdata-sections -fno-fat-lto-objects -flto

CAPACITY ?= host
HOST_CFLAGS := -O2 -std=gnu99 -Wall -Wextra -fPIC -ffp-contract=off -DCTL_REAL=$(REAL) \
	$(if $(filter avr,$(CAPACITY)),-DCTL_AVR_CAPACITY)

.PHONY: all avr host cycles size clean
all: avr host

avr: build/controller.elf
host: build/libcontroller.so
cycles: build/cycles.elf

build/controller.elf: $(CTL_SRC) firmware.c $(HDR) | build
	$(AVR_CC) $(AVR_CFLAGS) -o $@ $(CTL_SRC) firmware.c -lm

build/cycles.elf: $(CTL_SRC) cycles.c $(HDR) | build
	$(AVR_CC) $(AVR_CFLAGS) -o $@ $(CTL_SRC) cycles.c -lm

build/libcontroller.so: $(CTL_SRC) $(HDR) | build
	$(CC) $(HOST_CFLAGS) -shared -o $@ $(CTL_SRC) -lm

size: build/controller.elf
	avr-size -A $<

build:
	mkdir -p build

clean:
	rm -rf build
