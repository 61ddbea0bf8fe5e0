#!/usr/bin/env bash
# Builds the libFuzzer harnesses of test/fuzz with clang (ASan + UBSan, the core instrumented)
# and runs each for a time or a number of runs, one at a time. See `make fuzz` (Makefile) and
# docs/bad_input.md.
#   scripts/fuzz.sh BUILD_DIR CORPUS_DIR SECONDS RUNS JUNIT_DIR [HARNESS ...]
# BUILD_DIR  clang build (configured here); CORPUS_DIR/<harness>/ grows run to run (outside the
#            tree); CORPUS_DIR/findings/<harness>/ gets crash-*, leak-*, timeout-*, oom-* files.
# SECONDS    per harness (0 = no time limit); RUNS per harness (empty = no run limit).
# JUNIT_DIR  when not empty, one JUnit XML per harness there (scripts/test_summary.sh reads it).
# FUZZ_TIMEOUT (environment): seconds of wall time an input may take (default 1; libFuzzer's
#            -timeout); test/fuzz/options/<harness> may set its own.
# Prints per harness: executions, rate, coverage (edges, features), corpus size and findings;
# exits non-zero when a harness had a finding or did not run.
set -u
root=$(cd "$(dirname "$0")/.." && pwd)
build=${1:?build dir}; corpus=${2:?corpus dir}; seconds=${3:-60}; runs=${4:-}; junit=${5:-}
shift 5 || shift $#
harnesses=("$@")
if [ ${#harnesses[@]} -eq 0 ]; then
  for f in "$root"/test/fuzz/fuzz_*.cpp; do n=$(basename "$f" .cpp); harnesses+=("${n#fuzz_}"); done
  # test/fuzz/ros/: the ROS message conversions, built where Debian's ROS message headers are
  # (test/fuzz/CMakeLists.txt); configured without them, they are left out with a line saying so.
  for f in "$root"/test/fuzz/ros/fuzz_*.cpp; do n=$(basename "$f" .cpp); harnesses+=("${n#fuzz_}"); done
fi
cxx=${FUZZ_CXX:-clang++-14}; cc=${FUZZ_CC:-clang-14}
# A build that fails is a failed test too (JUnit), so that `make test` counts it.
fail_build() {
  echo "[fuzz] $1"
  if [ -n "$junit" ]; then
    mkdir -p "$junit"
    printf '<?xml version="1.0" encoding="UTF-8"?>\n<testsuite name="fuzz" tests="1" failures="1">\n  <testcase classname="fuzz" name="build"><failure message="%s"/></testcase>\n</testsuite>\n' "$1" > "$junit/fuzz_build.xml"
  fi
  exit 1
}
command -v "$cxx" >/dev/null || fail_build "$cxx not found (make deps installs clang-14)"
mkdir -p "$build" "$corpus"
# -O2 with every sanitizer check still in (with the options below and in-memory harnesses the
# fuzzers ran 2-3.5x more inputs per CPU second than at -O1). A build configured with other
# flags (an older -O1 one) is configured again.
flags="-O2 -gline-tables-only"
if [ ! -f "$build/CMakeCache.txt" ] || ! grep -qx "CMAKE_CXX_FLAGS:STRING=$flags" "$build/CMakeCache.txt"; then
  cmake -S "$root" -B "$build" -DRAVVEN_CORE_ONLY=ON -DRAVVEN_SANITIZE=ON -DRAVVEN_FUZZ=ON \
    -DCMAKE_CXX_COMPILER="$cxx" -DCMAKE_C_COMPILER="$cc" "-DCMAKE_CXX_FLAGS=$flags" \
    -DCMAKE_BUILD_TYPE=None > "$build/configure.log" 2>&1 || { cat "$build/configure.log"; fail_build "configure FAILED"; }
fi
if [ -f "$build/Makefile" ] && ! grep -q 'fuzz_ros_conversions' "$build/Makefile" 2>/dev/null; then
  kept=(); for h in "${harnesses[@]}"; do
    if [ "$h" = ros_conversions ]; then echo "[fuzz] ros_conversions: not built here (no ROS message headers or gencpp; see $build/configure.log)"
    else kept+=("$h"); fi
  done; harnesses=("${kept[@]}")
fi
targets=(); for h in "${harnesses[@]}"; do targets+=("fuzz_$h"); done
cmake --build "$build" -j"${JOBS:-$(nproc)}" --target "${targets[@]}" > "$build/build.log" 2>&1 \
  || { tail -40 "$build/build.log"; fail_build "build FAILED (log: $build/build.log)"; }

# ASan and UBSan fully on, leaks too; a 16 MB quarantine (use after free is caught while the block
# is among the last 16 MB freed: an input frees far less) and 5 frames per allocation's stack
# (enough to name the allocating code) instead of 64 MB and 20: each malloc's unwinding and the
# recycling of the quarantine were 5-10% of tag_map's time (yaml-cpp allocates a lot).
asan_options=${FUZZ_ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:quarantine_size_mb=16:malloc_context_size=5}
status=0
[ -n "$junit" ] && mkdir -p "$junit" && rm -f "$junit/fuzz_build.xml"
for h in "${harnesses[@]}"; do
  bin="$build/test/fuzz/fuzz_$h"
  out="$corpus/$h"; findings="$corpus/findings/$h"; log="$corpus/$h.log"
  mkdir -p "$out" "$findings"
  args=(-rss_limit_mb=512 -malloc_limit_mb=512 -timeout="${FUZZ_TIMEOUT:-1}" -print_final_stats=1 -reload=0
        -artifact_prefix="$findings/")
  [ "$seconds" != 0 ] && args+=(-max_total_time="$seconds")
  [ -n "$runs" ] && args+=(-runs="$runs")
  [ -f "$root/test/fuzz/dict/$h.dict" ] && args+=(-dict="$root/test/fuzz/dict/$h.dict")
  [ -f "$root/test/fuzz/options/$h" ] && args+=($(cat "$root/test/fuzz/options/$h"))
  seeds=("$root/test/fuzz/corpus/$h"); [ -d "$root/test/fuzz/regressions/$h" ] && seeds+=("$root/test/fuzz/regressions/$h")
  before=$(ls "$findings" | wc -l)
  t0=$(date +%s)
  ASAN_OPTIONS=$asan_options UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    "$bin" "${args[@]}" "$out" "${seeds[@]}" > "$log" 2>&1
  rc=$?
  t=$(( $(date +%s) - t0 ))
  execs=$(grep -o 'stat::number_of_executed_units: [0-9]*' "$log" | tail -1 | awk '{print $2}')
  # A run stopped by a finding prints no final stats: its last status line's count.
  [ -z "$execs" ] && execs=$(grep -oE '^#[0-9]+' "$log" | tail -1 | tr -d '#')
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | awk '{print $2}')
  ft=$(grep -o 'ft: [0-9]*' "$log" | tail -1 | awk '{print $2}')
  ncorp=$(ls "$out" | wc -l)
  after=$(ls "$findings" | wc -l)
  new=$(( after - before ))
  rate=$(( ${execs:-0} / (t > 0 ? t : 1) ))
  line="$h: ${execs:-0} execs in ${t} s (${rate}/s), coverage ${cov:-?} edges / ${ft:-?} features, corpus ${ncorp}, findings ${new}"
  ok=1
  if [ $rc -ne 0 ] || [ "$new" -gt 0 ] || [ -z "$execs" ]; then
    execs=${execs:-0}
    ok=0; status=1
    line="$line, FAILED (exit $rc; log $log)"
    grep -E '^(==[0-9]+==ERROR|SUMMARY|.*runtime error)' "$log" | head -5 | sed 's/^/[fuzz]   /'
    ls "$findings" | tail -n "$new" | sed "s|^|[fuzz]   finding: $findings/|"
  fi
  echo "[fuzz] $line"
  if [ -n "$junit" ]; then
    {
      echo '<?xml version="1.0" encoding="UTF-8"?>'
      echo "<testsuite name=\"fuzz\" tests=\"1\" failures=\"$((1 - ok))\">"
      echo "  <testcase classname=\"fuzz\" name=\"$h\" time=\"$t\">"
      [ $ok = 0 ] && echo "    <failure message=\"$(echo "$line" | sed 's/[<>&"]/_/g')\"/>"
      echo "  </testcase>"
      echo "</testsuite>"
    } > "$junit/fuzz_$h.xml"
  fi
done
exit $status
