// Stage 3 `kirsch`: the four compass responses N, NW, W, SW (thesis 4.3.4.1, 5.4.1, Fig. 4.12).
#pragma once

#include <array>
#include <vector>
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

struct KirschOptions {
  // Symmetric responses (our fix; false = the thesis). The thesis takes |mask_d (*) gray| for the
  // four masks N, NW, W, SW, each of which weights one side of its axis: for a step edge |N| is
  // 15 x the step on the pixel just below the edge (the 5-cells above it all on the other side)
  // and 9 x on the pixel just above, whatever the polarity, so the band the N plane marks sits
  // half a pixel below every edge (NW, W, SW: towards SE, E, NE). In the scene's frame that side
  // turns with the camera, and which of a tag's edges merge with a neighbour's changes with it:
  // AprilTag 3's photos rotated by 180 degrees gave binary planes that differ in half of their
  // set pixels, and 41 to 45 of their 47 tags in the four orientations (AprilTag 3: 45 in each).
  // true: plane d holds max(|mask_d (*) gray|, |opposite mask (*) gray|) (N with S, NW with SE,
  // W with E, SW with NE), so the planes of a rotated image are the rotated planes.
  // Four more 3x3 sums of the same neighbourhood per pixel, no new window. Default false (the
  // thesis): on the upright photos the one-sided planes find one tag more (README "Kirsch
  // symmetry").
  bool symmetric = false;
};

// Per direction, the sum and the sum of squares of the responses over the interior (border
// pixels excluded): what the binarize stage's statistics are made of (binarize.h).
struct KirschSums {
  std::array<uint64_t, kNumDirections> sum{}, sumsq{};
};

// Adds the sum and the sum of squares of n responses (exact integer sums).
void kirschRowSums(const uint16_t* row, int n, uint64_t* sum, uint64_t* sumsq);

// out[d](x,y) = |mask_d (*) gray| (symmetric: the larger of it and the opposite mask's) in
// 0 .. kKirschMax, on the 8-bit gray image (before normalization, as the thesis). Border pixels
// are 0. `threads` > 1: row bands (parallel.h), same output. `sums` (optional): the planes'
// KirschSums, taken on the way while each row is in the cache (the planes are 2.9 MB at 752x480;
// a second pass read them back from memory).
Status computeKirsch(ImageView<const uint8_t> gray,
                     const std::array<ImageView<uint16_t>, kNumDirections>& out, int threads = 1,
                     const KirschOptions& options = KirschOptions(), KirschSums* sums = nullptr);

// One row y of the four planes computeKirsch writes (border rows and columns 0), into rows[d]
// (w values each): what computeKirsch does per row, for callers that stream rows instead of
// keeping planes (kirschSums, kirschBinarize).
void kirschRows(ImageView<const uint8_t> gray, int y, const KirschOptions& options, uint16_t* const* rows);

// A row of each of the four planes, for kirschRows: 4 x w values (6 KB at 752 wide, in L1).
// Not copyable (rows point into values).
struct KirschRowBuffer {
  explicit KirschRowBuffer(int w)
      : values(static_cast<std::size_t>(kNumDirections) * static_cast<std::size_t>(w > 0 ? w : 0)) {
    for (int d = 0; d < kNumDirections; ++d) rows[d] = values.data() + static_cast<std::size_t>(d) * (w > 0 ? w : 0);
  }
  KirschRowBuffer(const KirschRowBuffer&) = delete;
  KirschRowBuffer& operator=(const KirschRowBuffer&) = delete;
  std::vector<uint16_t> values;
  uint16_t* rows[kNumDirections];
};

// computeKirsch's sums without the planes: each row is computed into a row buffer and summed
// (the same sums, bit for bit). With kirschBinarize (binarize.h) the front end never writes the
// 2.9 MB of planes of a 752x480 frame nor reads them back, when nothing wants them.
Status kirschSums(ImageView<const uint8_t> gray, int threads, const KirschOptions& options, KirschSums* sums);

}  // namespace ravven_tag
