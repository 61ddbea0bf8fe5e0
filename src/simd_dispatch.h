// Runtime dispatch of the row kernels over the targets Highway compiled (simd.h), without
// Highway's runtime library: libhwy.so's load-time initializer executes rdtscp, which valgrind
// does not decode (SIGILL before main), and the project judges speed by callgrind. Highway's
// headers still compile each kernel once per target (foreach_target.h) and list them
// (HWY_CHOOSE_TARGET_LIST, as HWY_EXPORT does); which one runs is chosen here from the CPU's
// features (src/simd.cpp) or a forced target. Use in a kernel file, after its HWY_ONCE:
//   RAVVEN_SIMD_EXPORT(fooImpl);
//   void foo(...) { RAVVEN_SIMD_DISPATCH(fooImpl)(...); }
#pragma once

#include <hwy/highway.h>

#include <cstddef>
#include <cstdint>

namespace ravven_tag {
namespace simd_detail {

// The targets the kernels may use now, as HWY_TARGETS bits: the CPU's, or the one forced
// (simd.cpp). One relaxed atomic load.
int64_t chosenTargets();

// The index into a RAVVEN_SIMD_EXPORT table of the best chosen target this build compiled
// (Highway's ChosenTarget index, less its first entry, which HWY_EXPORT keeps for lazy set-up).
inline std::size_t tableIndex() {
  const int64_t mask = (HWY_CHOSEN_TARGET_SHIFT(chosenTargets()) | HWY_CHOSEN_TARGET_MASK_SCALAR) &
                       HWY_CHOSEN_TARGET_MASK_TARGETS;
  return hwy::Num0BitsBelowLS1Bit_Nonzero64(static_cast<uint64_t>(mask)) - 1;
}

}  // namespace simd_detail
}  // namespace ravven_tag

#if (HWY_TARGETS & (HWY_TARGETS - 1)) == 0
// One target (HWY_COMPILE_ONLY_STATIC, or an architecture with one): a direct call.
#define RAVVEN_SIMD_EXPORT(FUNC) static_assert(true, "")
#define RAVVEN_SIMD_DISPATCH(FUNC) HWY_STATIC_DISPATCH(FUNC)
#else
#define RAVVEN_SIMD_EXPORT(FUNC)                                                                  \
  static decltype(&HWY_STATIC_DISPATCH(FUNC)) const HWY_CONCAT(FUNC, RavvenSimdTable)[HWY_MAX_DYNAMIC_TARGETS + 1] = { \
      HWY_CHOOSE_TARGET_LIST(FUNC), HWY_CHOOSE_FALLBACK(FUNC)}
#define RAVVEN_SIMD_DISPATCH(FUNC) (HWY_CONCAT(FUNC, RavvenSimdTable)[::ravven_tag::simd_detail::tableIndex()])
#endif
