// The targets of the row kernels (simd.h): what this build compiled, what the CPU runs, and the
// hook that forces one (hwy::SetSupportedTargetsForTest, which resets Highway's dispatch so that
// the next call of each kernel picks again).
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
#include <cctype>

#include "ravven_tag/simd.h"

namespace ravven_tag {

HWY_EXPORT(compiledTarget);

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
// The CPU's own targets. hwy::SupportedTargets() answers with the forced set while one is forced,
// so this is read before the first force (simdTargets() is called by forceSimdTarget first).
int64_t cpuTargets() {
  static const int64_t cpu = hwy::SupportedTargets();
  return cpu;
}
}  // namespace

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
  const int64_t bit = HWY_DYNAMIC_DISPATCH(compiledTarget)();
  return {bit, targetName(bit)};
}

bool forceSimdTarget(const std::string& name) {
  const std::string want = upper(name);
  const std::vector<SimdTarget> targets = simdTargets();
  if (want.empty() || want == "BEST") {
    hwy::SetSupportedTargetsForTest(0);
    return true;
  }
  for (const SimdTarget& t : targets) {
    if (upper(t.name) == want || upper(hwy::TargetName(t.bits)) == want) {
      hwy::SetSupportedTargetsForTest(t.bits);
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
