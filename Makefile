# ravven_tag: set-up, build, test and demo from nothing on Debian 12.
#   make demo   install what is missing, build, render the built-in scene, write the stage pictures
#   make test   install what is missing, build, run every gtest/rostest and the sanitizer build
# Other targets: deps, build, sanitize, fuzz, soak, callgrind, clean.

SHELL := /bin/bash
ROOT := $(abspath $(dir $(lastword $(MAKEFILE_LIST))))
WS ?= $(ROOT)/.ws
ASAN_DIR := $(WS)/asan
OUT ?= $(ROOT)/out
# Debian's ROS tools need Debian's python3 (a pyenv python3 may come first on PATH).
export PATH := /usr/bin:/bin:/usr/sbin:/sbin:$(PATH)
JOBS ?= $(shell nproc)
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

DEB_PACKAGES := build-essential cmake libgtest-dev ros-core-dev catkin \
  libnodeletlib-dev libnodeletlib-tools libnodelet-dev libtf2-ros-dev libtf2-eigen-dev \
  libtf2-geometry-msgs-dev libcv-bridge-dev libimage-transport-dev libimage-geometry-dev \
  librosbag-dev python3-rosbag python3-rostest librostest-dev \
  libdynamic-reconfigure-config-init-mutex-dev python3-dynamic-reconfigure \
  libdiagnostic-updater-dev libmessage-filters-dev libvisualization-msgs-dev libnav-msgs-dev \
  libapriltag-dev libopencv-dev libeigen3-dev libyaml-cpp-dev libhwy-dev rosbash valgrind \
  clang-14 libfuzzer-14-dev libclang-rt-14-dev

.PHONY: deps build test unit sanitize demo callgrind clean fuzz soak

# Idempotent: asks apt only for what dpkg does not already have.
deps:
	@missing=$$(for p in $(DEB_PACKAGES); do dpkg-query -W -f='$${Status}\n' $$p 2>/dev/null | grep -q '^install ok installed' || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "[deps] installing:" $$missing; \
	  $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get update -qq && \
	  $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	else echo "[deps] all Debian packages present"; fi

# The package as catkin sees it: .ws/src/ravven_tag holds a link to every top-level entry of the
# checkout but .ws itself. Why not one link to the checkout: rosrun searches the package
# directory for executables (find -L), and through .ws it would find every tool twice and loop.
.PHONY: link
link:
	@mkdir -p $(WS)/src/ravven_tag
	@[ ! -L $(WS)/src/ravven_tag ] || { rm -f $(WS)/src/ravven_tag; mkdir -p $(WS)/src/ravven_tag; }
	@find $(WS)/src/ravven_tag -maxdepth 1 -type l -delete
	@for e in $(ROOT)/* $(ROOT)/.clang-format; do \
	  n=$$(basename $$e); [ "$$n" = out ] || ln -sfn $$e $(WS)/src/ravven_tag/$$n; done

build: deps link
	@cd $(WS) && catkin_make -j$(JOBS) -DCMAKE_BUILD_TYPE=Release -DPYTHON_EXECUTABLE=/usr/bin/python3 \
	  --cmake-args -DCATKIN_ENABLE_TESTING=ON > $(WS)/build.log 2>&1 \
	  || { tail -60 $(WS)/build.log; echo "[build] FAILED (full log: $(WS)/build.log)"; exit 1; }
	@echo "[build] ok: source $(WS)/devel/setup.bash, then rosrun ravven_tag <tool>"

# gtests and rostests through catkin, then the sanitizer build of the core.
test: build
	@rm -rf $(WS)/build/test_results
	@cd $(WS) && catkin_make -j$(JOBS) run_tests > $(WS)/test.log 2>&1 \
	  || { grep -E -B2 -A6 'error:|Error [0-9]' $(WS)/test.log | head -60; echo "[test] catkin run_tests failed (log: $(WS)/test.log)"; }; \
	  grep -E '^\[ *(OK|FAILED|SKIPPED|PASSED) *\]|^\[=+\]|^\[[a-z_]+\]' $(WS)/test.log | tail -250
	@$(MAKE) --no-print-directory sanitize
	@GTEST_FILTER='$(CI_ARM_GTEST_FILTER)' $(MAKE) --no-print-directory arm-test ARM_TESTS='$(CI_ARM_TESTS)' || true
	@$(MAKE) --no-print-directory rtl-test RTL_CORE=$(WS)/devel/lib/libravven_tag_core.so \
	  RTL_JUNIT=$(WS)/build/test_results/rtl/rtl.xml || true
	@rm -rf $(WS)/fuzz-ci; $(MAKE) --no-print-directory fuzz FUZZ_SECONDS=$(CI_FUZZ_SECONDS) FUZZ_RUNS= \
	  FUZZ_TIMEOUT=$(CI_FUZZ_TIMEOUT) FUZZ_CORPUS=$(WS)/fuzz-ci FUZZ_JUNIT=$(WS)/build/test_results/fuzz FUZZ_HARNESS= || true
	@bash $(ROOT)/scripts/test_summary.sh $(WS)/build/test_results $(ASAN_DIR)/ctest.log $(ARM_BUILD)/ctest.log

unit: build
	@rm -rf $(WS)/build/test_results
	@cd $(WS) && catkin_make -j$(JOBS) run_tests > $(WS)/test.log 2>&1 \
	  || { grep -E -B2 -A6 'error:|Error [0-9]' $(WS)/test.log | head -60; echo "[test] catkin run_tests failed (log: $(WS)/test.log)"; }
	@bash $(ROOT)/scripts/test_summary.sh $(WS)/build/test_results

# The ROS-free core and its gtests under AddressSanitizer + UndefinedBehaviorSanitizer.
sanitize: deps
	@cmake -S $(ROOT) -B $(ASAN_DIR) -DRAVVEN_CORE_ONLY=ON -DRAVVEN_SANITIZE=ON -DCMAKE_CXX_FLAGS=-O1 \
	  -DCMAKE_BUILD_TYPE=None > $(ASAN_DIR).configure.log 2>&1 \
	  || { cat $(ASAN_DIR).configure.log; exit 1; }
	@cmake --build $(ASAN_DIR) -j$(JOBS) > $(ASAN_DIR).build.log 2>&1 \
	  || { tail -60 $(ASAN_DIR).build.log; echo "[sanitize] build FAILED"; exit 1; }
	@cd $(ASAN_DIR) && ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1 \
	  ctest --output-on-failure -j$(JOBS) > ctest.log 2>&1; rc=$$?; \
	  tail -15 ctest.log | sed 's/^/[sanitize] /'; exit 0

# libFuzzer harnesses of test/fuzz (clang-14, ASan + UBSan), one at a time: FUZZ_SECONDS each
# (0: no time limit) or FUZZ_RUNS executions each; FUZZ_HARNESS= a subset (e.g. "stream tag_map");
# FUZZ_TIMEOUT= seconds (wall) an input may take before it counts as a hang (1).
# The corpora grow in FUZZ_CORPUS (outside the tree), findings in FUZZ_CORPUS/findings/<harness>/.
# `make sanitize` replays the checked-in seeds and regressions (test/fuzz/corpus, regressions);
# `make test` also fuzzes each harness for CI_FUZZ_SECONDS from the seeds.
FUZZ_BUILD ?= $(WS)/fuzz
FUZZ_CORPUS ?= $(WS)/fuzz-corpus
FUZZ_SECONDS ?= 60
FUZZ_RUNS ?=
FUZZ_HARNESS ?=
FUZZ_JUNIT ?=
FUZZ_TIMEOUT ?= 1
CI_FUZZ_SECONDS ?= 15
# make test's hang limit: libFuzzer's -timeout is wall time, and on a loaded machine an input of
# 80 ms was once held past 1 s; a real hang still shows at 10 s.
CI_FUZZ_TIMEOUT ?= 10
fuzz: deps
	@JOBS=$(JOBS) FUZZ_TIMEOUT=$(FUZZ_TIMEOUT) bash $(ROOT)/scripts/fuzz.sh $(FUZZ_BUILD) $(FUZZ_CORPUS) $(FUZZ_SECONDS) "$(FUZZ_RUNS)" "$(FUZZ_JUNIT)" $(FUZZ_HARNESS)

# The long soak run (ros_tools/soak.h): fused, chain and fpga in one manager over
# SOAK_FRAMES frames with faults interleaved; memory, descriptors, threads every 10,000 frames.
# A roscore of its own on port SOAK_PORT. `make test` runs the short one (test/ros/soak.test).
SOAK_FRAMES ?= 100000
SOAK_ARGS ?=
SOAK_PORT ?= 11391
soak: build
	@source $(WS)/devel/setup.bash && export ROS_MASTER_URI=http://localhost:$(SOAK_PORT) && \
	  { roscore -p $(SOAK_PORT) > $(WS)/soak_roscore.log 2>&1 & core=$$!; }; \
	  for i in $$(seq 100); do rosparam list > /dev/null 2>&1 && break; sleep 0.2; done; \
	  rosrun ravven_tag soak --frames $(SOAK_FRAMES) --report-every 10000 $(SOAK_ARGS); rc=$$?; \
	  kill -INT $$core; wait $$core 2>/dev/null; exit $$rc

# The Zynq's ARMv7 (armhf, Cortex-A9 with NEON) as a built and tested target: the ROS-free core,
# back end, tools and gtests cross-built against an armhf sysroot (Debian 12's packages, unpacked
# outside the checkout and the host's package database, reused while its package list holds),
# the gtests run under qemu-arm-static (scripts/arm/arm_test.sh; docs/zynq.md). ARM_TESTS: a
# grep -E regex for a subset; `make test` runs CI_ARM_TESTS, less the tests of CI_ARM_GTEST_FILTER
# (the whole CORDIC domain twice: minutes under the emulator; test_gradient compares the NEON
# CORDIC with the model per pixel, and `make arm-test` runs them).
ARM_SYSROOT ?= $(HOME)/.cache/ravven_tag/armhf-sysroot
ARM_BUILD ?= $(WS)/arm
ARM_TESTS ?=
CI_ARM_TESTS ?= ^test_(simd|cordic|binarize|kirsch|gradient|preprocess|front_end)\b
CI_ARM_GTEST_FILTER ?= -Cordic.ExhaustiveOverGradientDomain:Cordic.RowKernelBitIdenticalOverGradientDomain:Cordic.RowKernelIterationRanges
.PHONY: arm-test
arm-test:
	@JOBS=$(JOBS) bash $(ROOT)/scripts/arm/arm_test.sh $(ARM_SYSROOT) $(ARM_BUILD) "$(ARM_TESTS)"

demo: build
	@source $(WS)/devel/setup.bash && bash $(ROOT)/scripts/demo.sh $(OUT)

# Instructions per 752x480 frame for stages 1-5 (repeatable, unlike wall time).
callgrind: build
	@source $(WS)/devel/setup.bash && bash $(ROOT)/scripts/callgrind.sh $(OUT)/callgrind

clean:
	rm -rf $(WS) $(OUT)

# ---- the RTL of the FPGA front end (hw/, hw/README.md) ----------------------------------------
# Verilator and Yosys from Debian.
DEB_PACKAGES += verilator yosys
.PHONY: rtl-test synth
RTL_BUILD ?= $(WS)/rtl
RTL_CORE ?=
RTL_JUNIT ?=
RTL_FULL ?=
# Verilator testbenches against the C++ model: the CI slice of frames, RTL_FULL=1 the full set.
# RTL_CORE: a built libravven_tag_core (`make test` passes the workspace's); default a CMake build
# of the core in RTL_BUILD. RTL_JUNIT: a JUnit XML for the test summary (a build failure writes a
# failing one).
rtl-test: deps
	@$(MAKE) --no-print-directory -C $(ROOT)/hw/sim BUILD=$(RTL_BUILD) JOBS=$(JOBS) \
	  $(if $(RTL_CORE),CORE_LIB=$(RTL_CORE)) $(if $(RTL_FULL),FULL=1) $(if $(RTL_JUNIT),JUNIT=$(RTL_JUNIT)) \
	  || { if [ -n "$(RTL_JUNIT)" ] && [ ! -f "$(RTL_JUNIT)" ]; then mkdir -p $(dir $(RTL_JUNIT)); \
	       echo '<testsuite name="rtl"><testcase classname="rtl" name="build"><failure message="rtl-test failed"/></testcase></testsuite>' \
	       > "$(RTL_JUNIT)"; fi; echo "[rtl-test] FAILED"; exit 1; }

# yosys synth_xilinx of the top for the xc7z020: cell counts and logic levels into hw/synth/report.md.
synth: deps
	@cd $(ROOT) && bash hw/synth/report.sh
