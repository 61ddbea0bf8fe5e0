// `rosrun ravven_tag detect ...`: see src/tools/common/detect_tool.h.
#include <iostream>

#include "common/detect_tool.h"

int main(int argc, char** argv) { return ravven_tag::tools::runDetectTool(argc, argv, std::cout, std::cerr); }
