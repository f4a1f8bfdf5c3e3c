# The C test harness of the kinematics kernels, on this machine and on the Pi's two ABIs under qemu.
#   make check            host build (x86_64: SSE2 and AVX2 paths, both tested)
#   make check-aarch64    Raspberry Pi OS 64-bit: float64 NEON, cortex-a72
#   make check-armhf      Raspberry Pi OS 32-bit: float32 NEON only (the double path is scalar)
# qemu is called explicitly (binfmt is usually not registered); its timings mean nothing.
CC ?= cc
CFLAGS ?= -O3 -Wall -Wextra -std=gnu11
PYTHON ?= python3
AARCH64_CC ?= aarch64-linux-gnu-gcc
ARMHF_CC ?= arm-linux-gnueabihf-gcc
QEMU_AARCH64 ?= qemu-aarch64 -L /usr/aarch64-linux-gnu
QEMU_ARM ?= qemu-arm -L /usr/arm-linux-gnueabihf
BUILD ?= build

SRCS := fk_dispatch.c fk_scalar.c fk_sse2.c fk_avx2.c fk_avx512.c fk_neon.c fk_iterative.c fk_f32.c fk_bench.c
HDRS := $(wildcard *.h)
MODEL_ARGS = $(shell $(PYTHON) model_args.py)

all: check

$(BUILD)/test_fk-host: $(SRCS) test_fk.c $(HDRS)
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -o $@ test_fk.c $(SRCS) -lm

$(BUILD)/test_fk-aarch64: $(SRCS) test_fk.c $(HDRS)
	@mkdir -p $(BUILD)
	$(AARCH64_CC) $(CFLAGS) -mcpu=cortex-a72 -o $@ test_fk.c $(SRCS) -lm

$(BUILD)/test_fk-armhf: $(SRCS) test_fk.c $(HDRS)
	@mkdir -p $(BUILD)
	$(ARMHF_CC) $(CFLAGS) -mcpu=cortex-a72 -mfpu=neon-fp-armv8 -mfloat-abi=hard -o $@ test_fk.c $(SRCS) -lm

check: $(BUILD)/test_fk-host
	$(abspath $<) $(MODEL_ARGS)

check-aarch64: $(BUILD)/test_fk-aarch64
	$(QEMU_AARCH64) $(abspath $<) $(MODEL_ARGS)

check-armhf: $(BUILD)/test_fk-armhf
	$(QEMU_ARM) $(abspath $<) $(MODEL_ARGS)

check-all: check check-aarch64 check-armhf

clean:
	rm -rf $(BUILD)

.PHONY: all check check-aarch64 check-armhf check-all clean
