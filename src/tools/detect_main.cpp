// `rosrun ravven_tag detect ...`: see src/tools/common/detect_tool.h.
#include <iostream>

#include "common/detect_tool.h"
#include "common/simd_option.h"

int main(int argc, char** argv) {
  // --simd TARGET: the front end's SIMD target (simd_option.h), reported on stderr so that the
  // detections on stdout stay as they were.
  if (!ravven_tag::tools::takeSimdOption(&argc, argv, std::cerr, std::cerr)) return 2;
  return ravven_tag::tools::runDetectTool(argc, argv, std::cout, std::cerr);
}
