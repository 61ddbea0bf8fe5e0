#!/bin/bash
# The Zynq's ARMv7 (armhf, Cortex-A9: -mcpu=cortex-a9 -mfpu=neon -mfloat-abi=hard) as a built and
# tested target, from nothing on Debian 12: the cross toolchain and qemu-user-static (apt), an
# armhf sysroot outside the host's package database (sysroot.sh), the ROS-free core, back end,
# tools and gtests cross-built against it (toolchain-armhf.cmake), and the gtests run by CTest
# under qemu-arm-static.
#   scripts/arm/arm_test.sh SYSROOT BUILD_DIR [CTEST_REGEX]
# CTEST_REGEX: only the tests whose names match it (grep -E; all when empty); only their binaries
# and the tools are built.
# GTEST_FILTER (environment, gtest's own): e.g. "-Cordic.ExhaustiveOverGradientDomain" leaves
# out tests too slow for CI under the emulator. ARM_TEST_TIMEOUT (environment): a test's time
# limit in seconds (default 3600). Log: BUILD_DIR/ctest.log; the last line is
# "[arm] tests: N passed, N failed".
set -euo pipefail
SYSROOT=${1:?usage: arm_test.sh SYSROOT BUILD_DIR [CTEST_REGEX]}
BUILD=${2:?usage: arm_test.sh SYSROOT BUILD_DIR [CTEST_REGEX]}
REGEX=${3:-}
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
JOBS=${JOBS:-$(nproc)}
SUDO=$([ "$(id -u)" = 0 ] || echo sudo)
start=$(date +%s)

missing=$(for p in crossbuild-essential-armhf qemu-user-static debian-archive-keyring; do
  dpkg-query -W -f='${Status}\n' $p 2>/dev/null | grep -q '^install ok installed' || echo $p; done)
if [ -n "$missing" ]; then
  echo "[arm] installing:" $missing
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get update -qq
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $missing
fi
bash "$ROOT/scripts/arm/sysroot.sh" "$SYSROOT"

mkdir -p "$BUILD"
rm -f "$BUILD/ctest.log"  # (a failed build must not report an earlier run)
cmake -S "$ROOT" -B "$BUILD" -DCMAKE_TOOLCHAIN_FILE="$ROOT/scripts/arm/toolchain-armhf.cmake" \
  -DRAVVEN_ARM_SYSROOT="$SYSROOT" -DRAVVEN_CORE_ONLY=ON -DCMAKE_BUILD_TYPE=Release > "$BUILD/configure.log" 2>&1 \
  || { tail -30 "$BUILD/configure.log"; echo "[arm] configure FAILED"; exit 1; }
targets=()
ctest_regex=
if [ -n "$REGEX" ]; then
  # The test binaries the regex names (each test is its binary), and the tools.
  mapfile -t targets < <(cd "$BUILD" && ctest -N | sed -n 's/^ *Test *#[0-9]*: //p' | grep -E "$REGEX" || true)
  [ "${#targets[@]}" -gt 0 ] || { echo "[arm] no test matches $REGEX"; exit 1; }
  ctest_regex="^($(IFS='|'; echo "${targets[*]}"))\$"
  targets+=(detect frontend_bench)
fi
echo "[arm] cross build in $BUILD${REGEX:+ (tests matching $REGEX)}"
# -k: a target that fails to build is reported, and the tests of the others still run (CTest
# counts a test whose binary is missing as not run, a failure).
build_ok=1
cmake --build "$BUILD" -j"$JOBS" ${targets[@]:+--target "${targets[@]}"} -- -k > "$BUILD/build.log" 2>&1 \
  || { build_ok=0; grep -E -B4 'error:|Error [0-9]' "$BUILD/build.log" | head -40;
       echo "[arm] build FAILED for some targets (log: $BUILD/build.log); running the tests that built"; }
file "$BUILD/detect" | sed 's/^/[arm] /'
echo "[arm] $(qemu-arm-static -L "$SYSROOT" "$BUILD/detect" --simd best --help 2>&1 | grep 'simd target' || true)"
cd "$BUILD"
[ -z "${GTEST_FILTER:-}" ] || echo "[arm] GTEST_FILTER=$GTEST_FILTER"
set +e
# A test's time limit (ARM_TEST_TIMEOUT, seconds): test_localizer needs over 1500 s under qemu
# (its ResidualSigmaFollowsTheRealNoise alone about 18 minutes on a loaded host).
ctest --output-on-failure -j"$JOBS" --timeout "${ARM_TEST_TIMEOUT:-3600}" ${ctest_regex:+-R "$ctest_regex"} > ctest.log 2>&1
rc=$?
set -e
tail -25 ctest.log | sed 's/^/[arm] /'
passed=$(grep -cE 'Test +#[0-9]+: .* Passed' ctest.log || true)
# (CTest writes "test_x ....***Failed": no space before the stars)
failed=$(grep -cE 'Test +#[0-9]+: .*(\*\*\*Failed|\*\*\*Exception|\*\*\*Timeout|Not Run|Failed)' ctest.log || true)
echo "[arm] tests: $passed passed, $failed failed ($(( $(date +%s) - start )) s in all)"
[ "$rc" = 0 ] && [ "$passed" -gt 0 ] && [ "$build_ok" = 1 ]
