// Stage 3 `kirsch`: the four compass responses N, NW, W, SW (thesis 4.3.4.1, 5.4.1, Fig. 4.12).
#pragma once

#include <array>
#include <cstdint>

#include "ravven_tag/image.h"
#include "ravven_tag/status.h"

namespace ravven_tag {

enum class Direction : uint8_t { kN = 0, kNW = 1, kW = 2, kSW = 3 };
constexpr int kNumDirections = 4;
const char* directionName(Direction d);  // "N", "NW", "W", "SW"

// The 3x3 masks, row-major, as correlation kernels (out(x,y) = sum m[j][i] * g(x+i-1, y+j-1)):
// 5 on three cells, -3 on the other five, 0 in the centre.
extern const std::array<std::array<int, 9>, kNumDirections> kKirschMasks;

// out[d](x,y) = |mask_d (*) gray| in 0 .. kKirschMax, on the 8-bit gray image (before
// normalization, as the thesis). Border pixels are 0.
// `threads` > 1: row bands (parallel.h), same output.
Status computeKirsch(ImageView<const uint8_t> gray,
                     const std::array<ImageView<uint16_t>, kNumDirections>& out, int threads = 1);

}  // namespace ravven_tag
