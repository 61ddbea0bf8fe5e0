// `--simd TARGET` for the tools (bench, detect, frontend_bench): forces the SIMD target of the
// front end's row kernels (simd.h) and says which one runs, e.g.
//   simd target: AVX2 (compiled and supported: AVX3,AVX2,SSE4,SSSE3,SSE2)
// The option is taken out of argv before the tool reads its own options. Without it the
// environment's RAVVEN_SIMD is used; with it RAVVEN_SIMD is set, so that a tool which runs itself
// again (bench --callgrind under valgrind) runs the same target.
#pragma once

#include <cstdlib>
#include <cstring>
#include <ostream>
#include <string>

#include "ravven_tag/simd.h"

namespace ravven_tag {
namespace tools {

// False (with a message on err) for an unknown target or a missing value.
inline bool takeSimdOption(int* argc, char** argv, std::ostream& out, std::ostream& err) {
  int w = 1;
  bool ok = true, forced = false;
  for (int r = 1; r < *argc; ++r) {
    const std::string a = argv[r];
    if (a == "--simd" || a.rfind("--simd=", 0) == 0) {
      std::string name;
      if (a == "--simd") {
        if (r + 1 >= *argc) {
          err << "--simd needs a target: " << simdTargetList() << "\n";
          ok = false;
          continue;
        }
        name = argv[++r];
      } else {
        name = a.substr(7);
      }
      if (!forceSimdTarget(name)) {
        err << "--simd " << name << ": not a target of this build and CPU (" << simdTargetList() << ")\n";
        ok = false;
      } else {
        forced = true;
        setenv("RAVVEN_SIMD", name.c_str(), 1);
      }
      continue;
    }
    argv[w++] = argv[r];
  }
  *argc = w;
  argv[w] = nullptr;
  if (!forced) {
    const char* env = std::getenv("RAVVEN_SIMD");
    if (env != nullptr && *env != '\0' && !forceSimdTarget(env)) {
      err << "RAVVEN_SIMD=" << env << ": not a target of this build and CPU (" << simdTargetList() << ")\n";
      ok = false;
    }
  }
  if (ok) out << "simd target: " << currentSimdTarget().name << " (compiled and supported: " << simdTargetList() << ")\n";
  return ok;
}

}  // namespace tools
}  // namespace ravven_tag
