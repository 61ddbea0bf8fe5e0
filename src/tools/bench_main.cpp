// `bench`: the fused ravven Detector against AprilTag 3 on the synthetic set with ground truth
// and on the peer photos (see src/tools/common/bench.h).
#include <iostream>

#include "common/bench.h"
#include "common/simd_option.h"

int main(int argc, char** argv) {
  // --simd TARGET: the front end's SIMD target (simd_option.h); the target in use is printed first.
  if (!ravven_tag::tools::takeSimdOption(&argc, argv, std::cout, std::cerr)) return 2;
  return ravven_tag::tools::runBenchTool(argc, argv, std::cout, std::cerr);
}
