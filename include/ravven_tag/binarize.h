// Stage 4 `binarize`: adaptive hysteresis binarization of each Kirsch direction (thesis 4.3.4.2,
// 5.4.2; docs/design.md "Binarize").
//
// The thesis writes BW = (BW1 AND BW2) OR BW3 with BW1 the high and BW3 the low threshold, which
// read literally is BW3 (the low-threshold set contains the high one). We implement the intent:
//   BW_d = (K_d > mu_d + k_lo sigma_d  AND  magnitude > t_mag)  OR  K_d > mu_d + k_hi sigma_d
// i.e. moderately strong directional pixels count only where the gradient is significant, very
// strong ones always.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "ravven_tag/fixed_point.h"
#include "ravven_tag/image.h"
#include "ravven_tag/kirsch.h"
#include "ravven_tag/status.h"

namespace ravven_tag {

enum class StatisticsMode : uint8_t {
  // Thresholds of frame N come from frame N-1's statistics: the hardware mode (no frame buffer),
  // one frame of lag; the first frame after a reset has no statistics and gives empty planes.
  kPreviousFrame = 0,
  // Thresholds from the frame's own statistics: one extra pass in software, no lag, no drop-out
  // on a sudden change of light. The default for single images.
  kCurrentFrame = 1,
};

struct BinarizeOptions {
  // Low threshold in standard deviations above the mean, Q8 (768 = 3.0). Range 0 .. 65535 (0-256).
  // Lower finds fainter edges and more noise.
  uint16_t k_lo_q8 = 3 * 256;
  // High threshold (always accepted), Q8 (1792 = 7.0). Range as k_lo; should be >= k_lo.
  uint16_t k_hi_q8 = 7 * 256;
  // Gradient magnitude gate for the low threshold, Q13 of the normalized image (8192 = one full
  // gray-scale step over two pixels). Range 0 .. 11585. Default 0.08 (655): the thesis measured
  // that Olson's 0.004 lets sensor noise through and that 0.08 was far faster (5.5.3).
  int16_t t_mag_q13 = 655;
  StatisticsMode statistics_mode = StatisticsMode::kCurrentFrame;
  // Write 1 or 2 instead of 1 for a set pixel, by the polarity of the edge: 1 where the gradient
  // (theta) points to the mask's "5" side (that side is brighter), 2 where it points away. The
  // segmenter connects equal values only, so the outer and the inner edge of a tag's black
  // border, of opposite polarity, stay apart even when blur merges their bands. One sign bit per
  // pixel in hardware. false = the thesis's 0/1 planes. Default true.
  bool split_polarity = true;
  // Keep a pixel in plane d only when its gradient direction (theta, either polarity) is within
  // this angle of the mask's normal, Q13 radians; 0 = off (the thesis). Why: the Kirsch masks
  // respond to edges far off their axis, so one plane holds two sides of a tag joined at a corner
  // and the segmenter draws the hypotenuse (thesis 5.4.3.2, Figs. 5.46, 5.51); the thesis assumed
  // the planes mutually exclusive (Fig. 4.14). Gating by theta makes them so, with overlap: at
  // 30 degrees (4289) an edge near the middle of two planes' axes appears in both. Streaming:
  // theta is computed for every pixel already. Default 4289 (measured: README "Binarize").
  int16_t orientation_gate_q13 = 4289;
  // Shadow compensation (our addition; 256 = off, the thesis's global thresholds). A tag in the
  // shadow of a box or a wing has every contrast scaled down by the light it gets, and the
  // frame's thresholds, set by the lit parts, miss its edges. Per tile of kShadowTile x
  // kShadowTile pixels the low threshold is scaled by w_tile / w_frame: w_tile is the tile's
  // brightest gray (a tag's white margin lies within two pixels of its border's edge), w_frame
  // kShadowKneeQ8 / 256 of the frame's brightest gray (tiles that close to the brightest count
  // as lit: the brightest pixel is a highlight or a noise peak above the usual white). The scale
  // never goes below shadow_floor_q8 / 256 and never above 1: the threshold only falls, and only
  // where the tile is darker than the frame's whites. The high threshold (accepted without the
  // magnitude gate) stays the frame's. Not the brightest of the 3 x 3 tiles around: a shadowed
  // face next to a lit one, the case this is for, would keep the lit face's threshold.
  // Streaming: one byte per tile, taken in the same pass as the statistics (from the previous
  // frame in the hardware mode). Range 1 .. 256, Q8; default 0.5 (128), measured: README
  // "Binarize".
  uint16_t shadow_floor_q8 = 128;
  // Contrast compensation of the magnitude gate (our addition; 256 = off, the thesis's fixed
  // t_mag). The Kirsch thresholds follow the frame (mean + k sigma) but t_mag is an absolute
  // gradient: in an under-exposed or low-contrast frame (a dark hangar, haze) every edge's
  // gradient is scaled down with the frame's gray range and the gate drops the fainter tags'
  // edges. t_mag is scaled by (gray_max - gray_min) / (kShadowKneeQ8 / 256 x 255) of the
  // statistics' frame (a frame whose range reaches 90% of the gray scale keeps t_mag), never
  // below contrast_floor_q8 / 256 and never above 1: sensor noise does not fall with the
  // exposure, so the gate never goes to 0. One multiply per frame, from the statistics pass (the
  // previous frame in the hardware mode). Range 1 .. 256, Q8; default 0.25 (64), measured:
  // README "Binarize".
  uint16_t contrast_floor_q8 = 64;
  // Threshold cap for cluttered frames (our addition; 0 = off). mean + k sigma assumes that most
  // of the frame is not edge: over a checkerboard floor, a grid or a fine texture, sigma measures
  // the clutter and the thresholds climb above the tags' own edges, which then break into
  // fragments. With a cap, the low threshold is at most threshold_cap_q8 / 256 of the response
  // of an ideal step edge of the statistics' frame contrast (15 (gray_max - gray_min) Kirsch
  // units), the high one at most twice that. One multiply and two minimums per frame. Range
  // 0 .. 128. Default 61 (0.24): on frames with few edges mean + k sigma stays below it and
  // nothing changes; over clutter it keeps the tags' edges whole (docs/design.md).
  uint16_t threshold_cap_q8 = 61;
};

// Tile edge of the shadow compensation, pixels.
constexpr int kShadowTileShift = 4;
constexpr int kShadowTile = 1 << kShadowTileShift;
// w_frame of the shadow compensation as a fraction of the frame's brightest gray, Q8 (230 = 0.9).
constexpr uint32_t kShadowKneeQ8 = 230;

// Direction of the "5" side of each Kirsch mask (y down), Q13 radians: N up (-pi/2), NW up-left
// (-3pi/4), W left (pi), SW down-left (3pi/4). A gradient pointing there gives a positive response.
constexpr int32_t kKirschSideThetaQ13[kNumDirections] = {-12868, -19302, 25736, 19302};

// Ok when every option is inside its documented range (binarize() checks it too).
Status checkBinarizeOptions(const BinarizeOptions& options);

// Mean and standard deviation of one direction's Kirsch response over the frame's interior
// (border pixels excluded), Q4.
struct DirectionStatistics {
  uint32_t mean_q4 = 0;
  uint32_t sigma_q4 = 0;
};
struct FrameStatistics {
  bool valid = false;  // false: no statistics yet (first frame in kPreviousFrame mode)
  std::array<DirectionStatistics, kNumDirections> direction{};
  // For the shadow compensation, when a gray image was given: the frame's size, its brightest
  // gray, and per kShadowTile tile (row-major, tiles_x = ceil(width / kShadowTile)) its
  // brightest gray. Empty without a gray image: then no compensation.
  int width = 0, height = 0;
  int tiles_x = 0, tiles_y = 0;
  uint8_t gray_max = 0;
  uint8_t gray_min = 0;  // the frame's darkest gray (contrast compensation), with the tiles
  std::vector<uint8_t> tile_white;
};

// Integer statistics: mean_q4 = round(16 sum / n), sigma_q4 = floor(sqrt(256 var)), var exact
// from 64-bit sums.
// `gray` (the image the Kirsch responses were computed on, same size) adds the shadow
// compensation's tile whites; an empty view leaves them out.
// `threads` > 1: one direction per band (parallel.h), same result.
FrameStatistics computeStatistics(const std::array<ImageView<const uint16_t>, kNumDirections>& kirsch,
                                  int threads = 1, ImageView<const uint8_t> gray = ImageView<const uint8_t>());

// The same from the planes' KirschSums (computeKirsch takes them on the way): w x h planes.
FrameStatistics statisticsFromSums(const KirschSums& sums, int width, int height,
                                   ImageView<const uint8_t> gray = ImageView<const uint8_t>());

// The shadow compensation's scale of one tile's low threshold, Q8 (256 = unchanged):
// floor(65536 tile_white / (gray_max kShadowKneeQ8)) clamped to [floor_q8, 256]; 256 when the
// statistics have no tiles or floor_q8 >= 256.
uint32_t shadowScaleQ8(const FrameStatistics& stats, int tile_x, int tile_y, uint16_t floor_q8);

// The contrast compensation's scale of the magnitude gate, Q8 (256 = unchanged):
// floor(65536 (gray_max - gray_min) / (255 kShadowKneeQ8)) clamped to [floor_q8, 256]; 256 when
// the statistics have no gray extremes (no tiles) or floor_q8 >= 256.
uint32_t contrastScaleQ8(const FrameStatistics& stats, uint16_t floor_q8);

// Threshold in Q4 for a multiplier in Q8.
inline uint32_t thresholdQ4(const DirectionStatistics& s, uint16_t k_q8) {
  return s.mean_q4 + ((static_cast<uint32_t>(k_q8) * s.sigma_q4 + 128u) >> 8);
}

// The orientation gate and polarity of a pixel for all four planes depend on its theta only: a
// table over theta with 2 bits per direction d (bits 2d+1..2d): 0 = outside the gate, 1 = towards
// the mask's 5-side, 2 = away from it (1 without the polarity split). Built from the integer rule,
// so it is the rule, not an approximation of it. binarize computes the same codes per pixel
// (vectorized, no table); this table is the rule written out, the tests' reference.
class OrientationCodes {
 public:
  OrientationCodes() = default;
  OrientationCodes(int32_t gate_q13, bool split_polarity);
  bool builtFor(const BinarizeOptions& o) const {
    return !lut_.empty() && gate_q13_ == o.orientation_gate_q13 && split_ == o.split_polarity;
  }
  // theta outside [-pi, pi] is clamped.
  uint8_t code(int32_t theta_q13) const {
    const int32_t t = theta_q13 < -kQ13Pi ? -kQ13Pi : (theta_q13 > kQ13Pi ? kQ13Pi : theta_q13);
    return lut_[static_cast<std::size_t>(t + kQ13Pi)];
  }

 private:
  std::vector<uint8_t> lut_;
  int32_t gate_q13_ = -1;
  bool split_ = false;
};

// Writes 0/1 planes (0/1/2 with split_polarity). theta_q13 (the gradient stage's angle) is needed
// for split_polarity and the orientation gate; it may be an empty view when both are off. `stats`
// are the statistics to threshold with (the caller picks the previous or the current frame's per
// the mode, see FrontEnd). Invalid stats give all-zero planes. A set pixel of plane d becomes its
// OrientationCodes code for d (computed per pixel by the same rule, in the threshold's loop).
// `threads` > 1: row bands (parallel.h), same output.
Status binarize(const std::array<ImageView<const uint16_t>, kNumDirections>& kirsch,
                ImageView<const int16_t> magnitude_q13, ImageView<const int16_t> theta_q13,
                const FrameStatistics& stats, const BinarizeOptions& options,
                const std::array<ImageView<uint8_t>, kNumDirections>& bw, int threads = 1);

// binarize on Kirsch rows computed as they are needed (kirschRows into a row buffer per band)
// instead of kept planes: the same planes bit for bit as computeKirsch then binarize, without
// writing the four Kirsch planes and reading them back (2.9 MB each way at 752x480). The
// statistics come from kirschSums (or computeKirsch's sums) of the same gray image.
Status kirschBinarize(ImageView<const uint8_t> gray, const KirschOptions& kirsch_options,
                      ImageView<const int16_t> magnitude_q13, ImageView<const int16_t> theta_q13,
                      const FrameStatistics& stats, const BinarizeOptions& options,
                      const std::array<ImageView<uint8_t>, kNumDirections>& bw, int threads = 1);

}  // namespace ravven_tag
