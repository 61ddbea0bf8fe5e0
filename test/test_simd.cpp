// The SIMD targets of the row kernels (simd.h): each compiled target can be forced, and the
// kernels then run that target's copy; an unknown target is refused.
#include <gtest/gtest.h>

#include "ravven_tag/simd.h"

using namespace ravven_tag;

TEST(Simd, EveryCompiledTargetCanBeForced) {
  const std::vector<SimdTarget> targets = simdTargets();
  ASSERT_FALSE(targets.empty());
  std::printf("[simd] compiled and supported: %s; best: %s\n", simdTargetList().c_str(),
              currentSimdTarget().name.c_str());
  EXPECT_EQ(currentSimdTarget().bits, targets.front().bits);  // the best one by default
  for (const SimdTarget& t : targets) {
    ASSERT_TRUE(forceSimdTarget(t.name)) << t.name;
    EXPECT_EQ(currentSimdTarget().bits, t.bits) << t.name;
    EXPECT_EQ(currentSimdTarget().name, t.name);
  }
  EXPECT_TRUE(forceSimdTarget("best"));
  EXPECT_EQ(currentSimdTarget().bits, targets.front().bits);
  EXPECT_FALSE(forceSimdTarget("no-such-target"));
  EXPECT_EQ(currentSimdTarget().bits, targets.front().bits);
  EXPECT_EQ(simdTargets().size(), targets.size());  // forcing does not narrow the list
}
