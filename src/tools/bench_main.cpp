// `bench`: the fused ravven Detector against AprilTag 3 on the synthetic set with ground truth
// and on the peer photos (see src/tools/common/bench.h).
#include <iostream>

#include "common/bench.h"

int main(int argc, char** argv) {
  return ravven_tag::tools::runBenchTool(argc, argv, std::cout, std::cerr);
}
