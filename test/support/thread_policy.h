// Threads of this process under a given scheduling policy (Linux, /proc/self/task/T/stat field
// 41): for the CpuHold tests, core (test_cpu_hold) and ROS (flight_pipeline) alike.
#pragma once

#include <dirent.h>

#include <fstream>
#include <sstream>
#include <string>

namespace ravven_tag {
namespace testing_support {

// -1 when /proc cannot be read.
inline int threadsWithPolicy(int policy) {
  DIR* dir = opendir("/proc/self/task");
  if (dir == nullptr) return -1;
  int n = 0;
  while (dirent* e = readdir(dir)) {
    if (e->d_name[0] == '.') continue;
    std::ifstream f(std::string("/proc/self/task/") + e->d_name + "/stat");
    std::string line;
    if (!std::getline(f, line)) continue;
    // The command name is in parentheses and may hold spaces: count the fields after the last ')'.
    const std::size_t close = line.rfind(')');
    if (close == std::string::npos || close + 2 > line.size()) continue;
    std::istringstream rest(line.substr(close + 2));
    std::string field;
    for (int index = 3; rest >> field; ++index) {  // the field after ") " is field 3 (state)
      if (index == 41) {
        if (std::stoi(field) == policy) ++n;
        break;
      }
    }
  }
  closedir(dir);
  return n;
}

}  // namespace testing_support
}  // namespace ravven_tag
