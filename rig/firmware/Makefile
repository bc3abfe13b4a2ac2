# Build the rig firmware with Debian's gcc-avr + avr-libc + arduino-core-avr (no Arduino IDE).
#   make            -> build/softwrist_fw.elf and build/softwrist_fw.hex
#   make flash PORT=/dev/ttyACM0   (needs avrdude; Uno bootloader at 115200)
# Install the toolchain with rig/install-system-deps.sh.

MCU      ?= atmega328p
F_CPU    ?= 16000000UL
ARDUINO_DIR ?= /usr/share/arduino/hardware/arduino/avr
CORE_DIR    := $(ARDUINO_DIR)/cores/arduino
VARIANT_DIR := $(ARDUINO_DIR)/variants/standard
BUILD    := build
SKETCH   := softwrist_fw/softwrist_fw.ino
TARGET   := $(BUILD)/softwrist_fw

CC      := avr-gcc
CXX     := avr-g++
AR      := avr-gcc-ar
OBJCOPY := avr-objcopy
SIZE    := avr-size

BAUD     ?= 1000000
COMMON  := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -DSWRIG_BAUD=$(BAUD)UL -DARDUINO=10807 -DARDUINO_AVR_UNO -DARDUINO_ARCH_AVR \
           -Os -g -Wall -ffunction-sections -fdata-sections -MMD -MP \
           -I$(CORE_DIR) -I$(VARIANT_DIR)
CFLAGS   := $(COMMON) -std=gnu11
CXXFLAGS := $(COMMON) -std=gnu++11 -fno-exceptions -fno-threadsafe-statics -fno-rtti
ASFLAGS  := $(COMMON) -x assembler-with-cpp
LDFLAGS  := -mmcu=$(MCU) -Os -Wl,--gc-sections

CORE_C   := $(wildcard $(CORE_DIR)/*.c)
CORE_CPP := $(wildcard $(CORE_DIR)/*.cpp)
CORE_S   := $(wildcard $(CORE_DIR)/*.S)
CORE_OBJ := $(patsubst $(CORE_DIR)/%,$(BUILD)/core/%.o,$(CORE_C) $(CORE_CPP) $(CORE_S))

.PHONY: all check-tools clean flash size

all: check-tools $(TARGET).hex size

check-tools:
	@command -v $(CC) >/dev/null || { echo "error: $(CC) not found; run rig/install-system-deps.sh (gcc-avr, avr-libc)" >&2; exit 1; }
	@test -f $(CORE_DIR)/Arduino.h || { echo "error: Arduino core not found at $(CORE_DIR); install arduino-core-avr or set ARDUINO_DIR" >&2; exit 1; }

# gcc-avr 5.4's float.h lacks DECIMAL_DIG, which this core's WString.cpp uses.
$(BUILD)/core/WString.cpp.o: CXXFLAGS += -DDECIMAL_DIG=__DECIMAL_DIG__

$(BUILD)/core/%.c.o: $(CORE_DIR)/%.c
	@mkdir -p $(@D)
	$(CC) $(CFLAGS) -c $< -o $@

$(BUILD)/core/%.cpp.o: $(CORE_DIR)/%.cpp
	@mkdir -p $(@D)
	$(CXX) $(CXXFLAGS) -c $< -o $@

$(BUILD)/core/%.S.o: $(CORE_DIR)/%.S
	@mkdir -p $(@D)
	$(CC) $(ASFLAGS) -c $< -o $@

$(BUILD)/core.a: $(CORE_OBJ)
	rm -f $@
	$(AR) rcs $@ $^

# The sketch is plain C++ once Arduino.h is included (it does so itself).
$(BUILD)/sketch.o: $(SKETCH)
	@mkdir -p $(@D)
	$(CXX) $(CXXFLAGS) -x c++ -c $< -o $@

$(TARGET).elf: $(BUILD)/sketch.o $(BUILD)/core.a
	$(CC) $(LDFLAGS) -o $@ $(BUILD)/sketch.o $(BUILD)/core.a -lm

$(TARGET).hex: $(TARGET).elf
	$(OBJCOPY) -O ihex -R .eeprom $< $@

size: $(TARGET).elf
	@$(SIZE) $<

flash: $(TARGET).hex
	avrdude -p $(MCU) -c arduino -P $(PORT) -b 115200 -U flash:w:$<:i

clean:
	rm -rf $(BUILD)

-include $(wildcard $(BUILD)/*.d $(BUILD)/core/*.d)
