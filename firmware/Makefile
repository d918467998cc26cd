# zrob firmware: portable core (core/), Arduino sketch (zrob_arduino/), host unit tests
# (tests/) and the firmware-in-the-loop simulator (sim/).
#   make -C firmware test-host   build and run the host unit tests (g++)
#   make -C firmware avr         build the AVR images (Uno and Mega), print flash and RAM use
#   make -C firmware sim         build the simavr harness (sim/zrob_sim.c on libsimavr)
#   make -C firmware test        host tests, then the Uno image in simavr driven by SerialDriver
#   make -C firmware ide         a self-contained sketch folder for the Arduino IDE
#   make -C firmware flash PORT=/dev/ttyACM0 [BOARD=mega]   upload with avrdude
#   make -C firmware vectors     regenerate tests/vectors/*.json from the Python code
#   make -C firmware clean
# Build output goes to build/ only.  The shared vectors tests/vectors/*.json are the
# single source; build/vectors.h is generated from them.

PYTHON ?= python3
CXX ?= g++
BUILD := build
VECTOR_DIR := ../tests/vectors
VECTOR_JSON := $(wildcard $(VECTOR_DIR)/*.json)

CORE_SRC := $(wildcard core/*.cpp)
TEST_SRC := $(wildcard tests/*.cpp)
CXXFLAGS_HOST := -std=c++11 -O2 -Wall -Wextra -Werror -fno-exceptions -fno-rtti -Icore -Itests -I$(BUILD)
# the core must stay Arduino-friendly: no STL, no exceptions, no dynamic allocation
CORE_FLAGS := -Wdouble-promotion -Wconversion -Wno-sign-conversion

CORE_OBJ := $(patsubst core/%.cpp,$(BUILD)/core/%.o,$(CORE_SRC))
TEST_OBJ := $(patsubst tests/%.cpp,$(BUILD)/tests/%.o,$(TEST_SRC))
TEST_BIN := $(BUILD)/test_host

.PHONY: all test-host vectors clean check-core avr sim test ide flash
all: test-host avr

test-host: $(TEST_BIN)
	$(abspath $(TEST_BIN))

$(BUILD)/vectors.h: tools/vectors_to_header.py $(VECTOR_JSON)
	@mkdir -p $(BUILD)
	$(PYTHON) tools/vectors_to_header.py $(VECTOR_DIR) $@

$(BUILD)/core/%.o: core/%.cpp $(wildcard core/*.h)
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS_HOST) $(CORE_FLAGS) -c $< -o $@

$(BUILD)/tests/%.o: tests/%.cpp $(wildcard core/*.h tests/*.h) $(BUILD)/vectors.h
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS_HOST) -c $< -o $@

$(TEST_BIN): $(CORE_OBJ) $(TEST_OBJ)
	$(CXX) $^ -o $@ -lm
	@# the core must not need the C++ runtime's allocator or exceptions
	@if nm -C $(CORE_OBJ) | grep -E ' U (operator new|operator delete|__cxa_throw|malloc|free)' ; then \
	  echo "core uses dynamic allocation or exceptions" ; exit 1 ; fi

vectors:
	cd .. && $(PYTHON) firmware/tools/make_vectors.py

clean:
	rm -rf $(BUILD)

# ------------------------------------------------------------------------------- AVR
# Debian's gcc-avr, avr-libc and arduino-core-avr; headless, no Arduino IDE needed.
ARDUINO_AVR ?= /usr/share/arduino/hardware/arduino/avr
AVR_CC := avr-gcc
AVR_CXX := avr-g++
AVR_DIR := $(BUILD)/avr
AVR_CORE_DIR := $(ARDUINO_AVR)/cores/arduino
SPI_DIR := $(ARDUINO_AVR)/libraries/SPI/src
SKETCH := zrob_arduino
# gcc-avr 5.4 does not define DECIMAL_DIG, which avr-libc's <float.h> users expect
# AVR_USER: your own -D settings of zrob_arduino/config.h
AVR_USER ?=
AVR_COMMON := -Os -g -ffunction-sections -fdata-sections -DF_CPU=16000000L -DARDUINO=10807 \
	-DARDUINO_ARCH_AVR -DDECIMAL_DIG=__DECIMAL_DIG__ $(AVR_USER)
AVR_CFLAGS := -std=gnu11 -w
AVR_CXXFLAGS := -std=gnu++11 -fno-exceptions -fno-threadsafe-statics -fno-rtti
AVR_OWN_WARN := -Wall -Wextra -Werror -Wno-unused-parameter
# board: mcu, variant, define, flash for the sketch (bootloader excluded), RAM
uno_MCU := atmega328p
uno_VARIANT := standard
uno_DEF := -DARDUINO_AVR_UNO
uno_FLASH := 32256
uno_RAM := 2048
mega_MCU := atmega2560
mega_VARIANT := mega
mega_DEF := -DARDUINO_AVR_MEGA2560
mega_FLASH := 253952
mega_RAM := 8192
# RAM kept free for the stack (deepest path: poll -> tick -> fault -> send, ~400 bytes)
STACK_RESERVE := 512

ARDUINO_C := $(wildcard $(AVR_CORE_DIR)/*.c)
ARDUINO_CPP := $(wildcard $(AVR_CORE_DIR)/*.cpp) $(SPI_DIR)/SPI.cpp
ARDUINO_S := $(wildcard $(AVR_CORE_DIR)/*.S)
OWN_CPP := $(CORE_SRC) $(wildcard $(SKETCH)/*.cpp)
OWN_HDR := $(wildcard core/*.h $(SKETCH)/*.h)

define avr_board
$(1)_FLAGS := -mmcu=$$($(1)_MCU) $$($(1)_DEF) $(AVR_COMMON) -I$(AVR_CORE_DIR) -I$(ARDUINO_AVR)/variants/$$($(1)_VARIANT) -I$(SPI_DIR)
$(1)_OBJ := $$(patsubst $(AVR_CORE_DIR)/%.c,$(AVR_DIR)/$(1)/arduino/%.c.o,$(ARDUINO_C)) \
	$$(patsubst %.cpp,$(AVR_DIR)/$(1)/arduino/%.cpp.o,$$(notdir $(ARDUINO_CPP))) \
	$$(patsubst $(AVR_CORE_DIR)/%.S,$(AVR_DIR)/$(1)/arduino/%.S.o,$(ARDUINO_S)) \
	$$(patsubst %.cpp,$(AVR_DIR)/$(1)/own/%.o,$$(notdir $(OWN_CPP))) $(AVR_DIR)/$(1)/own/$(SKETCH).ino.o

$(AVR_DIR)/$(1)/arduino/%.c.o: $(AVR_CORE_DIR)/%.c
	@mkdir -p $$(dir $$@)
	@echo "  AVR $(1)  $$<"
	@$(AVR_CC) $$($(1)_FLAGS) $(AVR_CFLAGS) -c $$< -o $$@
$(AVR_DIR)/$(1)/arduino/%.cpp.o: $(AVR_CORE_DIR)/%.cpp
	@mkdir -p $$(dir $$@)
	@echo "  AVR $(1)  $$<"
	@$(AVR_CXX) $$($(1)_FLAGS) $(AVR_CXXFLAGS) -w -c $$< -o $$@
$(AVR_DIR)/$(1)/arduino/SPI.cpp.o: $(SPI_DIR)/SPI.cpp
	@mkdir -p $$(dir $$@)
	@echo "  AVR $(1)  $$<"
	@$(AVR_CXX) $$($(1)_FLAGS) $(AVR_CXXFLAGS) -w -c $$< -o $$@
$(AVR_DIR)/$(1)/arduino/%.S.o: $(AVR_CORE_DIR)/%.S
	@mkdir -p $$(dir $$@)
	@echo "  AVR $(1)  $$<"
	@$(AVR_CC) $$($(1)_FLAGS) -x assembler-with-cpp -c $$< -o $$@
$(AVR_DIR)/$(1)/own/%.o: core/%.cpp $(OWN_HDR)
	@mkdir -p $$(dir $$@)
	@echo "  AVR $(1)  $$<"
	@$(AVR_CXX) $$($(1)_FLAGS) $(AVR_CXXFLAGS) $(AVR_OWN_WARN) -Icore -c $$< -o $$@
$(AVR_DIR)/$(1)/own/%.o: $(SKETCH)/%.cpp $(OWN_HDR)
	@mkdir -p $$(dir $$@)
	@echo "  AVR $(1)  $$<"
	@$(AVR_CXX) $$($(1)_FLAGS) $(AVR_CXXFLAGS) $(AVR_OWN_WARN) -Icore -I$(SKETCH) -c $$< -o $$@
$(AVR_DIR)/$(1)/own/$(SKETCH).ino.o: $(SKETCH)/$(SKETCH).ino $(OWN_HDR)
	@mkdir -p $$(dir $$@)
	@echo "  AVR $(1)  $$<"
	@$(AVR_CXX) $$($(1)_FLAGS) $(AVR_CXXFLAGS) $(AVR_OWN_WARN) -Icore -I$(SKETCH) -x c++ -c $$< -o $$@

$(AVR_DIR)/$(1)/zrob.elf: $$($(1)_OBJ)
	$(AVR_CC) -mmcu=$$($(1)_MCU) -Os -Wl,--gc-sections $$^ -o $$@ -lm
	@python3 tools/avr_size.py $$@ $(1) $$($(1)_FLASH) $$($(1)_RAM) $(STACK_RESERVE)

$(AVR_DIR)/$(1)/zrob.hex: $(AVR_DIR)/$(1)/zrob.elf
	avr-objcopy -O ihex -R .eeprom $$< $$@
endef

$(eval $(call avr_board,uno))
$(eval $(call avr_board,mega))

avr: $(AVR_DIR)/uno/zrob.hex $(AVR_DIR)/mega/zrob.hex

# --------------------------------------------------------------- flashing, Arduino IDE
BOARD ?= uno
PORT ?= /dev/ttyACM0
uno_AVRDUDE := -p atmega328p -c arduino -b 115200
mega_AVRDUDE := -p atmega2560 -c wiring -b 115200 -D
flash: $(AVR_DIR)/$(BOARD)/zrob.hex
	avrdude $($(BOARD)_AVRDUDE) -P $(PORT) -U flash:w:$<:i

ide:
	rm -rf $(BUILD)/ide/$(SKETCH) && mkdir -p $(BUILD)/ide/$(SKETCH)
	cp $(SKETCH)/* core/*.h core/*.cpp $(BUILD)/ide/$(SKETCH)/
	@echo "open $(abspath $(BUILD)/ide/$(SKETCH)/$(SKETCH).ino) in the Arduino IDE"

# ------------------------------------------------------------------ firmware in the loop
SIM_BIN := $(BUILD)/sim/zrob_sim
$(SIM_BIN): sim/zrob_sim.c
	@mkdir -p $(dir $@)
	$(CC) -std=gnu11 -O2 -Wall -Wextra -Werror -I/usr/include/simavr $< -o $@ -lsimavr -lelf -lm

sim: $(SIM_BIN)

# the loop test drives the Uno image through zrob_imrl's SerialDriver: `python` must be
# the interpreter that has the package installed (the README's test command installs it)
PYTEST_PYTHON ?= python
test: test-host avr sim
	cd .. && $(PYTEST_PYTHON) -m pytest -q firmware/tests/test_loop.py
