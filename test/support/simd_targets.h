// Runs every test of a kernel test binary once per SIMD target compiled into this build and
// supported by this CPU (simd.h): `--gtest_repeat` is set to the number of targets, and before
// each iteration the next target is forced. A test binary opts in with one line at file scope:
//   RAVVEN_TEST_EVERY_SIMD_TARGET();
// An explicit --gtest_repeat on the command line is kept (the targets then cycle). Each
// iteration prints the target it runs, e.g. "[simd] iteration 2 of 5: target SSE4".
#pragma once

#include <gtest/gtest.h>

#include <cstdio>

#include "ravven_tag/simd.h"

namespace ravven_test {

// The iteration now running (0: the best target), for tests that need to run once only.
inline int& simdIteration() {
  static int iteration = 0;
  return iteration;
}

class SimdTargetCycler : public ::testing::EmptyTestEventListener {
 public:
  // Before gtest reads --gtest_repeat (a static initializer cannot set it: gtest's own flags may
  // be initialized after it, from the environment).
  void OnTestProgramStart(const ::testing::UnitTest& /*unit_test*/) override {
    if (::testing::GTEST_FLAG(repeat) == 1)
      ::testing::GTEST_FLAG(repeat) = static_cast<int>(ravven_tag::simdTargets().size());
  }
  void OnTestIterationStart(const ::testing::UnitTest& /*unit_test*/, int iteration) override {
    const std::vector<ravven_tag::SimdTarget> targets = ravven_tag::simdTargets();
    const ravven_tag::SimdTarget& t = targets[static_cast<std::size_t>(iteration) % targets.size()];
    ravven_tag::forceSimdTarget(t.name);
    simdIteration() = iteration;
    std::printf("[simd] iteration %d of %zu: target %s\n", iteration + 1, targets.size(), t.name.c_str());
    std::fflush(stdout);
  }
  void OnTestProgramEnd(const ::testing::UnitTest& /*unit_test*/) override { ravven_tag::forceSimdTarget(""); }
};

inline bool cycleSimdTargets() {
  ::testing::UnitTest::GetInstance()->listeners().Append(new SimdTargetCycler);
  return true;
}

}  // namespace ravven_test

// In a test that calls no row kernel (the scalar models): run it in the first iteration only.
#define RAVVEN_NOT_A_KERNEL_TEST()                                                           \
  do {                                                                                     \
    if (::ravven_test::simdIteration() != 0) GTEST_SKIP() << "no row kernel: first target only"; \
  } while (0)

#define RAVVEN_TEST_EVERY_SIMD_TARGET() \
  static const bool ravven_every_simd_target_ [[maybe_unused]] = ::ravven_test::cycleSimdTargets()
