# zrob firmware: portable core (core/) with host unit tests (tests/).
#   make -C firmware test-host   build and run the host unit tests (g++)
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

.PHONY: all test-host vectors clean check-core
all: test-host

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
