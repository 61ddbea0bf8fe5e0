// Explicit SIMD for the row kernels of the front end (stages 1-5), with Google Highway.
//
// Each kernel file (preprocess, gradient, cordic, kirsch, binarize) is compiled once per target
// Highway attains with this compiler (x86-64: SSSE3, SSE4, AVX2, AVX3 and the baseline; ARMv7 /
// AArch64: NEON and the baseline) and the best target the CPU supports is picked at the first
// call (runtime dispatch). The baseline is Highway's HWY_SCALAR; on x86-64 it is reported as
// "SSE2", because there the heaviest kernels (cordicRow, thresholdRow, the difference and vertical
// Gaussian rows) are hand-written SSE2 (src/kernels_sse2.h: Highway 1.0.3 has no SSE2 target) and
// the plain loops vectorize for SSE2. Highway's SSSE3 and SSE4 targets run the same SSE2 kernels
// for cordicRow, thresholdRow and the difference rows (faster there than Highway's code for them). `-DHWY_COMPILE_ONLY_STATIC` compiles only the target of the
// compiler flags (-march=...): one build, no dispatch. The kernels use integer operations only,
// so every target gives the same bits; the kernel tests run once per compiled target
// (test/support/simd_targets.h). Why Highway and not hand-written intrinsics: one source per
// kernel for SSE/AVX2/AVX-512/NEON, runtime dispatch included, and a test hook that forces each
// target.
//
// -DHWY_COMPILE_ONLY_STATIC -march=x86-64 is the x86-64 baseline build (SSE2 only), with
// -march=haswell the AVX2-only one, with -march=native this CPU's. -DRAVVEN_NO_SIMD_CLONES, the
// switch of the GCC target clones this replaced, changes nothing now (the clones are gone; Highway
// dispatches through a table, not an ifunc, so a ThreadSanitizer build needs no switch).
//
// Nothing here holds results; the forced target (forceSimdTarget) is process-wide, as the CPU
// is, and meant for tests and benchmarks.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace ravven_tag {

// One compiled target, e.g. {HWY_AVX2, "AVX2"}.
struct SimdTarget {
  int64_t bits = 0;
  std::string name;
};

// The targets compiled into this build that the CPU supports, best first (ignores a forced one).
std::vector<SimdTarget> simdTargets();
// The target the row kernels use now (a forced one, else the best of simdTargets()).
SimdTarget currentSimdTarget();
// Makes the kernels use `name` (case-insensitive: "AVX2", "SSE4", "SSE2", "NEON", "SCALAR", ...) until
// the next call; "" or "best" goes back to the CPU's best. False (and no change) when the target
// is not in simdTargets().
bool forceSimdTarget(const std::string& name);
// The names of simdTargets(), comma-separated (for the benches' reports and error messages).
std::string simdTargetList();

}  // namespace ravven_tag

