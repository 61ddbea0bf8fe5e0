// Stage 4 `binarize`: frame statistics of the Kirsch responses and the hysteresis threshold
// (thesis 4.3.4.2, 5.4.2, eq. 4.4 as intended; see binarize.h).
#include "ravven_tag/binarize.h"

#include "ravven_tag/fixed_point.h"

namespace ravven_tag {

namespace {

uint64_t isqrt64(uint64_t v) {
  // Bitwise square root (restoring), as a shift-and-add hardware block would do it.
  uint64_t res = 0;
  uint64_t bit = uint64_t{1} << 62;
  while (bit > v) bit >>= 2;
  while (bit != 0) {
    if (v >= res + bit) {
      v -= res + bit;
      res = (res >> 1) + bit;
    } else {
      res >>= 1;
    }
    bit >>= 2;
  }
  return res;
}

}  // namespace

FrameStatistics computeStatistics(const std::array<ImageView<const uint16_t>, kNumDirections>& kirsch) {
  FrameStatistics stats;
  const int w = kirsch[0].width;
  const int h = kirsch[0].height;
  if (kirsch[0].empty() || w < 3 || h < 3) return stats;
  const uint64_t n = static_cast<uint64_t>(w - 2) * static_cast<uint64_t>(h - 2);
  for (int d = 0; d < kNumDirections; ++d) {
    const auto& k = kirsch[d];
    if (k.empty() || k.width != w || k.height != h) return FrameStatistics();
    uint64_t sum = 0, sumsq = 0;
    for (int y = 1; y < h - 1; ++y) {
      const uint16_t* r = k.row(y);
      uint32_t row_sum = 0;
      uint64_t row_sq = 0;
      for (int x = 1; x < w - 1; ++x) {
        const uint32_t v = r[x];
        row_sum += v;
        row_sq += v * v;
      }
      sum += row_sum;
      sumsq += row_sq;
    }
    DirectionStatistics& s = stats.direction[d];
    s.mean_q4 = static_cast<uint32_t>((sum * 16 + n / 2) / n);
    // 256 var = 256 (n sumsq - sum^2) / n^2, exact in 128-bit arithmetic.
    const unsigned __int128 num = static_cast<unsigned __int128>(n) * sumsq -
                                  static_cast<unsigned __int128>(sum) * sum;
    const unsigned __int128 var_q8 = (num * 256) / (static_cast<unsigned __int128>(n) * n);
    s.sigma_q4 = static_cast<uint32_t>(isqrt64(static_cast<uint64_t>(var_q8)));
  }
  stats.valid = true;
  return stats;
}

Status binarize(const std::array<ImageView<const uint16_t>, kNumDirections>& kirsch,
                ImageView<const int16_t> magnitude_q13, ImageView<const int16_t> theta_q13,
                const FrameStatistics& stats, const BinarizeOptions& options,
                const std::array<ImageView<uint8_t>, kNumDirections>& bw) {
  const int w = magnitude_q13.width;
  const int h = magnitude_q13.height;
  if (magnitude_q13.empty()) return Status::Error(StatusCode::kInvalidArgument, "binarize: empty magnitude");
  for (int d = 0; d < kNumDirections; ++d) {
    if (kirsch[d].empty() || kirsch[d].width != w || kirsch[d].height != h || bw[d].empty() ||
        bw[d].width != w || bw[d].height != h) {
      return Status::Error(StatusCode::kInvalidArgument, "binarize: plane size mismatch");
    }
  }
  const bool split = options.split_polarity;
  const int32_t gate = options.orientation_gate_q13;
  const bool use_theta = split || gate > 0;
  if (use_theta && (theta_q13.empty() || theta_q13.width != w || theta_q13.height != h)) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "binarize: split_polarity / orientation gate need theta of the frame's size");
  }
  if (gate < 0 || gate > kQ13HalfPi) {
    return Status::Error(StatusCode::kInvalidArgument, "binarize: orientation gate outside 0 .. pi/2");
  }
  if (options.k_hi_q8 < options.k_lo_q8) {
    return Status::Error(StatusCode::kInvalidArgument, "binarize: k_hi below k_lo");
  }
  const int32_t t_mag = options.t_mag_q13;
  for (int d = 0; d < kNumDirections; ++d) {
    uint32_t t_lo = 0xFFFFFFFFu, t_hi = 0xFFFFFFFFu;  // invalid statistics: nothing passes
    if (stats.valid) {
      t_lo = thresholdQ4(stats.direction[d], options.k_lo_q8);
      t_hi = thresholdQ4(stats.direction[d], options.k_hi_q8);
    }
    const int32_t side = kKirschSideThetaQ13[d];
    for (int y = 0; y < h; ++y) {
      const uint16_t* k = kirsch[d].row(y);
      const int16_t* m = magnitude_q13.row(y);
      uint8_t* out = bw[d].row(y);
      for (int x = 0; x < w; ++x) {
        const uint32_t kq4 = static_cast<uint32_t>(k[x]) << kStatFracBits;
        const bool strong = kq4 > t_hi;
        const bool moderate = kq4 > t_lo && m[x] > t_mag;
        out[x] = static_cast<uint8_t>(strong | moderate);
      }
      if (!use_theta) continue;
      const int16_t* th = theta_q13.row(y);
      for (int x = 0; x < w; ++x) {
        // Angle from the mask's 5-side, wrapped to [-pi, pi); polarity by its half plane, the
        // orientation error folded to [0, pi/2].
        int32_t diff = th[x] - side;
        diff += diff < -kQ13Pi ? 2 * kQ13Pi : 0;
        diff -= diff >= kQ13Pi ? 2 * kQ13Pi : 0;
        const int32_t a = diff < 0 ? -diff : diff;
        const bool towards = a <= kQ13HalfPi;
        const int32_t error = towards ? a : kQ13Pi - a;
        const bool keep = gate == 0 || error <= gate;
        const uint8_t v = split ? static_cast<uint8_t>(towards ? 1 : 2) : 1;
        out[x] = keep ? static_cast<uint8_t>(out[x] * v) : 0;
      }
    }
  }
  return Status::Ok();
}

}  // namespace ravven_tag
