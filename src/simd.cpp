// The targets of the row kernels (simd.h, simd_dispatch.h): what this build compiled, what the
// CPU runs, and the forced target of tests and benchmarks.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "src/simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

HWY_BEFORE_NAMESPACE();
namespace ravven_tag {
namespace HWY_NAMESPACE {
// The target this copy was compiled for: dispatched like a kernel, it says which copy runs.
int64_t compiledTarget() { return HWY_TARGET; }
}  // namespace HWY_NAMESPACE
}  // namespace ravven_tag
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
#include <atomic>
#include <cctype>

#if HWY_ARCH_X86 && defined(__clang__)
#include <cpuid.h>
#endif
#if HWY_ARCH_ARM && defined(__linux__)
#include <sys/auxv.h>
#endif

#include "ravven_tag/simd.h"
#include "src/simd_dispatch.h"

namespace ravven_tag {

RAVVEN_SIMD_EXPORT(compiledTarget);

namespace {

std::string upper(std::string s) {
  for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return s;
}

// Highway's names, but its x86-64 baseline (HWY_SCALAR) is named for what runs there: the SSE2
// kernels of kernels_sse2.h and the plain loops, which GCC vectorizes for SSE2.
std::string targetName(int64_t bit) {
#if HWY_ARCH_X86_64
  if (bit == HWY_SCALAR) return "SSE2";
#endif
  return hwy::TargetName(bit);
}

#if HWY_ARCH_X86 && (defined(__GNUC__) || defined(__clang__))
// clang 14's __builtin_cpu_supports knows no "f16c" (the fuzz build is clang): CPUID.1:ECX.29.
bool cpuHasF16c() {
#if defined(__clang__) && __clang_major__ < 15
  unsigned a = 0, b = 0, c = 0, d = 0;
  return __get_cpuid(1, &a, &b, &c, &d) != 0 && (c & bit_F16C) != 0;
#else
  return __builtin_cpu_supports("f16c");
#endif
}
#endif

// The targets this CPU (and its OS) can run, as HWY_TARGETS bits, by the instruction sets each
// of Highway's targets is compiled with (hwy/ops/set_macros-inl.h). The baseline target of the
// compiler flags and the scalar fallback always.
int64_t detectCpuTargets() {
  int64_t t = HWY_STATIC_TARGET | HWY_SCALAR | HWY_EMU128;
#if HWY_ARCH_X86 && (defined(__GNUC__) || defined(__clang__))
  __builtin_cpu_init();  // (the AVX / AVX-512 checks include the OS's register state)
  const bool ssse3 = __builtin_cpu_supports("ssse3");
#if defined(HWY_DISABLE_PCLMUL_AES)  // (CMakeLists.txt: no kernel uses them)
  const bool sse4 = ssse3 && __builtin_cpu_supports("sse4.1") && __builtin_cpu_supports("sse4.2");
#else
  const bool sse4 = ssse3 && __builtin_cpu_supports("sse4.1") && __builtin_cpu_supports("sse4.2") &&
                    __builtin_cpu_supports("pclmul") && __builtin_cpu_supports("aes");
#endif
  const bool avx2 = sse4 && __builtin_cpu_supports("avx") && __builtin_cpu_supports("avx2") &&
                    __builtin_cpu_supports("bmi") && __builtin_cpu_supports("bmi2") &&
                    __builtin_cpu_supports("fma") && cpuHasF16c();
  const bool avx3 = avx2 && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
                    __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512bw");
  if (ssse3) t |= HWY_SSSE3;
  if (sse4) t |= HWY_SSE4;
  if (avx2) t |= HWY_AVX2;
  if (avx3) t |= HWY_AVX3;
#elif HWY_ARCH_ARM_A64 && defined(__linux__)
  t |= HWY_NEON;  // Advanced SIMD is part of AArch64 (SVE targets are not picked)
#elif HWY_ARCH_ARM_V7 && defined(__linux__)
  // Highway's ARMv7 NEON target is compiled for neon-vfpv4.
  const unsigned long hwcap = getauxval(AT_HWCAP);
  if ((hwcap & HWCAP_ARM_NEON) && (hwcap & HWCAP_ARM_VFPv4)) t |= HWY_NEON;
#endif
  return t;
}

int64_t cpuTargets() {
  static const int64_t cpu = detectCpuTargets();
  return cpu;
}

// What the kernels may use: the CPU's targets, or the one forced. Process-wide like the CPU.
std::atomic<int64_t>& chosen() {
  static std::atomic<int64_t> targets{cpuTargets()};
  return targets;
}

}  // namespace

namespace simd_detail {
int64_t chosenTargets() { return chosen().load(std::memory_order_relaxed); }
}  // namespace simd_detail

std::vector<SimdTarget> simdTargets() {
  std::vector<SimdTarget> out;
  // HWY_TARGETS: what this build generates (the same flags compile every kernel file); a lower
  // bit is a better target.
  for (int64_t t = HWY_TARGETS & cpuTargets(); t != 0; t &= t - 1) {
    const int64_t bit = t & -t;
    out.push_back({bit, targetName(bit)});
  }
  return out;
}

SimdTarget currentSimdTarget() {
  const int64_t bit = RAVVEN_SIMD_DISPATCH(compiledTarget)();
  return {bit, targetName(bit)};
}

bool forceSimdTarget(const std::string& name) {
  const std::string want = upper(name);
  if (want.empty() || want == "BEST") {
    chosen().store(cpuTargets(), std::memory_order_relaxed);
    return true;
  }
  for (const SimdTarget& t : simdTargets()) {
    if (upper(t.name) == want || upper(hwy::TargetName(t.bits)) == want) {
      chosen().store(t.bits, std::memory_order_relaxed);
      return true;
    }
  }
  return false;
}

std::string simdTargetList() {
  std::string out;
  for (const SimdTarget& t : simdTargets()) out += (out.empty() ? "" : ",") + t.name;
  return out;
}

}  // namespace ravven_tag
#endif  // HWY_ONCE
