// Fuzz harness: the tag map loader (tag_map.h) on arbitrary text: apriltag_ros's
// standalone_tags / tag_bundles and the native format, mixed or broken in any way. A file is
// either refused with a Status naming the problem or gives a map that keeps the loader's
// promises: tags sorted by id and unique, sizes finite and > 0, poses finite with a rotation.
// With the first byte's low five bits 00001 (one input in 32), the text is also written to a
// file and read through loadTagMap, which must give the same answer as parseTagMap.
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>

#include "fuzz_input.h"
#include "ravven_tag/tag_map.h"

using namespace ravven_tag;

namespace {

void checkMap(const TagMap& map) {
  if (map.tags.empty()) __builtin_trap();  // a file without a tag is refused
  for (std::size_t i = 0; i < map.tags.size(); ++i) {
    const MapTag& t = map.tags[i];
    if (t.id < 0 || !(std::isfinite(t.size) && t.size > 0)) __builtin_trap();
    if (i > 0 && map.tags[i - 1].id >= t.id) __builtin_trap();
    if (map.find(t.id) != &t) __builtin_trap();
    if (t.has_pose) {
      double det = 0;
      const auto& R = t.T_map_tag.R;
      det = R[0] * (R[4] * R[8] - R[5] * R[7]) - R[1] * (R[3] * R[8] - R[5] * R[6]) + R[2] * (R[3] * R[7] - R[4] * R[6]);
      if (!(std::fabs(det - 1.0) < 1e-6)) __builtin_trap();
      for (double v : t.T_map_tag.t)
        if (!std::isfinite(v)) __builtin_trap();
    }
  }
  if (map.localizableCount() < 0 || map.localizableCount() > static_cast<int>(map.tags.size())) __builtin_trap();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const std::string text(reinterpret_cast<const char*>(data) + 1, size - 1);
  TagMap map;
  const bool parsed = parseTagMap(text, "fuzz.yaml", &map).ok();
  if (parsed) checkMap(map);
  if ((data[0] & 31) == 1) {
    static const std::string path =
        fuzz::scratchDir() + "/ravven_fuzz_tag_map_" + std::to_string(::getpid()) + ".yaml";
    if (std::FILE* f = std::fopen(path.c_str(), "wb")) {
      std::fwrite(text.data(), 1, text.size(), f);
      std::fclose(f);
      TagMap from_file;
      const bool loaded = loadTagMap(path, &from_file).ok();
      if (loaded != parsed) __builtin_trap();  // the file and the text: the same answer
      if (loaded) checkMap(from_file);
    }
  }
  return 0;
}
