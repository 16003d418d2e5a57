# Thin wrapper around CMake. `make demo` and `make test` are the two commands in the README.
BUILD ?= build
JOBS ?= $(shell nproc)
CMAKE_FLAGS ?=

.PHONY: all deps configure build demo test test-asan tables bench speed clean

all: build

deps:
	@./scripts/install-deps.sh

$(BUILD)/CMakeCache.txt: | deps
	@cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=Release $(CMAKE_FLAGS) >/dev/null

configure: $(BUILD)/CMakeCache.txt

build: deps configure
	@cmake --build $(BUILD) -j$(JOBS)

demo: build
	@./scripts/demo.sh $(BUILD)

test: build
	@cd $(BUILD) && ctest --output-on-failure -j$(JOBS)

# The whole suite under ASan + UBSan (CMakePresets.json "asan": Debug, MDT_SANITIZE=ON; leaks
# inside Mesa are suppressed by tests/sanitizer/lsan.supp, nothing of ours).
test-asan: deps
	@cmake --preset asan >/dev/null
	@cmake --build --preset asan -j$(JOBS)
	@ctest --preset asan -j$(JOBS)

bench: build
	@$(BUILD)/bin/mdt_bench

# Issue 4 library speed table (bench/results/speed_library.md), about 15 minutes.
speed: build
	@./scripts/install-deps.sh --tables
	@MDT_SECTIONS=library ./bench/make_tables.sh $(BUILD)

tables: build
	@./scripts/install-deps.sh --tables
	@./bench/make_tables.sh $(BUILD)

clean:
	rm -rf $(BUILD) build-asan
