// `stages`: front-end stage pictures and per-stage timings (see src/tools/common/stages_tool.h).
#include <iostream>

#include "common/stages_tool.h"

int main(int argc, char** argv) {
  return ravven_tag::tools::runStagesTool(argc, argv, std::cout, std::cerr);
}
