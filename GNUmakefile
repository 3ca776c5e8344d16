# GNUmakefile — the two commands of the README, over CMake (the way neovim wraps its build).
#   make demo   install what is missing, build, run the main job on the embedded default scene
#   make test   install what is missing, build a normal tree, run the thread tests under TSan and
#               a 60-second fuzz smoke run,
#               build an ASan+UBSan tree and run every test there (the output ends with ctest's summary)
# Other targets: make build, make deps, make tsan, make clean.

JOBS ?= $(shell nproc 2>/dev/null || echo 2)
BUILD ?= build
ASAN_BUILD ?= build-asan
TSAN_BUILD ?= build-tsan
CMAKE_FLAGS ?=

# Debian packages the full build and its tests need; `deps` installs only those missing.
DEB_PACKAGES := cmake make gcc pkg-config libcjson-dev libstb-dev \
  libglfw3-dev libepoxy-dev libegl-dev libegl-mesa0 libgl1-mesa-dri libgles2 \
  xvfb xauth xdotool clang libclang-rt-14-dev

SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: all deps build demo test tsan clean

all: build

deps:
	@missing=""; for p in $(DEB_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q 'install ok installed' || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "deps: installing$$missing"; \
	  $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get update -q && \
	  $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends $$missing; \
	else echo "deps: all Debian packages present"; fi

build: deps
	cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=RelWithDebInfo $(CMAKE_FLAGS)
	cmake --build $(BUILD) -j $(JOBS)

demo: build
	./$(BUILD)/cumulus

test: build tsan fuzz-smoke
	cmake -S . -B $(ASAN_BUILD) -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCUMULUS_SANITIZE=ON $(CMAKE_FLAGS)
	cmake --build $(ASAN_BUILD) -j $(JOBS)
	cd $(ASAN_BUILD) && ASAN_OPTIONS=detect_leaks=1:abort_on_error=0 \
	  LSAN_OPTIONS=suppressions=$(CURDIR)/tests/lsan.supp \
	  UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
	  ctest --output-on-failure -j $(JOBS)

tsan: deps
	cmake -S . -B $(TSAN_BUILD) -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCUMULUS_TSAN=ON -DCUMULUS_GL=OFF $(CMAKE_FLAGS)
	cmake --build $(TSAN_BUILD) -j $(JOBS)
	cd $(TSAN_BUILD) && TSAN_OPTIONS=halt_on_error=1 ctest --output-on-failure -L tsan

clean:
	rm -rf $(BUILD) $(ASAN_BUILD) $(TSAN_BUILD) $(FUZZ_BUILD)

# ---- fuzzing (tests/fuzz/, written by the "fuzz" engineer) -----------------------------------
# make fuzz         build the libFuzzer targets (clang, ASan+UBSan, no GL) and run each for
#                   FUZZ_SECONDS (default 300 s); the grown corpus stays in $(FUZZ_BUILD)/fuzz-work
# make fuzz-smoke   the same for FUZZ_SMOKE_SECONDS per target (10 s x 6 targets = 60 s), for
#                   `make test`; exit 1 and the crash file's name when a target crashes
FUZZ_BUILD ?= build-fuzz
FUZZ_SECONDS ?= 300
FUZZ_SMOKE_SECONDS ?= 10

.PHONY: fuzz fuzz-build fuzz-smoke

fuzz-build: deps
	CC=clang cmake -S . -B $(FUZZ_BUILD) -DCMAKE_BUILD_TYPE=RelWithDebInfo \
	  -DCUMULUS_GL=OFF -DCUMULUS_SANITIZE=ON -DCUMULUS_FUZZ=ON -DCUMULUS_TESTS=OFF $(CMAKE_FLAGS)
	cmake --build $(FUZZ_BUILD) -j $(JOBS) --target fuzz_targets

fuzz: fuzz-build
	tests/fuzz/smoke.sh $(FUZZ_BUILD) $(FUZZ_SECONDS) $(FUZZ_BUILD)/fuzz-work

fuzz-smoke: fuzz-build
	tests/fuzz/smoke.sh $(FUZZ_BUILD) $(FUZZ_SMOKE_SECONDS) $(FUZZ_BUILD)/fuzz-smoke
