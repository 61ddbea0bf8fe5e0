// The synthetic tests' match of a detection with a ground-truth tag: the same id, and its centre
// within 3 px of the projected tag centre (a looser rule than the bench's corner tolerance: these
// tests count tags found, not corner accuracy).
#pragma once

#include <cmath>

#include "ravven_tag/detection.h"
#include "ravven_tag/sim/scene.h"

namespace ravven_tag {
namespace test {

inline bool matchesTruth(const Detection& d, const sim::TagGroundTruth& t) {
  return d.id == t.id && std::hypot(d.c.x - t.centre.x, d.c.y - t.centre.y) < 3.0;
}

}  // namespace test
}  // namespace ravven_tag
