// Stage 4 `binarize`: frame statistics of the Kirsch responses and the hysteresis threshold
// (thesis 4.3.4.2, 5.4.2, eq. 4.4 as intended; see binarize.h).
#include "ravven_tag/parallel.h"
#include "ravven_tag/binarize.h"

#include <algorithm>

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

// One row of one direction. Branch-free (bitwise instead of logical operators) so that the
// compiler vectorizes it; SSE2 everywhere, AVX2 where the CPU has it. code == nullptr: the
// thesis's 0/1 planes.
__attribute__((target_clones("avx2", "default")))
void binarizeRow(const uint16_t* __restrict k, const int16_t* __restrict m, const uint8_t* __restrict code, int n,
                 uint32_t t_lo, uint32_t t_hi, int32_t t_mag, int shift, uint8_t* __restrict out) {
  // 32-bit signed throughout (thresholds clamped; a Kirsch value << 4 is at most 61200).
  const int32_t lo = static_cast<int32_t>(std::min<uint32_t>(t_lo, 0x7FFFFFFF));
  const int32_t hi = static_cast<int32_t>(std::min<uint32_t>(t_hi, 0x7FFFFFFF));
  if (code == nullptr) {
    for (int x = 0; x < n; ++x) {
      const int32_t kq4 = static_cast<int32_t>(k[x]) << kStatFracBits;
      const int32_t strong = kq4 > hi;
      const int32_t moderate = (kq4 > lo) & (static_cast<int32_t>(m[x]) > t_mag);
      out[x] = static_cast<uint8_t>(strong | moderate);
    }
    return;
  }
  for (int x = 0; x < n; ++x) {
    const int32_t kq4 = static_cast<int32_t>(k[x]) << kStatFracBits;
    const int32_t strong = kq4 > hi;
    const int32_t moderate = (kq4 > lo) & (static_cast<int32_t>(m[x]) > t_mag);
    const int32_t value = (code[x] >> shift) & 3;
    out[x] = static_cast<uint8_t>((strong | moderate) * value);
  }
}

}  // namespace

OrientationCodes::OrientationCodes(int32_t gate_q13, bool split_polarity)
    : lut_(2 * kQ13Pi + 1), gate_q13_(gate_q13), split_(split_polarity) {
  const int32_t gate_or_all = gate_q13 == 0 ? kQ13HalfPi : gate_q13;
  for (int32_t t = -kQ13Pi; t <= kQ13Pi; ++t) {
    uint8_t code = 0;
    for (int d = 0; d < kNumDirections; ++d) {
      // Angle from the mask's 5-side wrapped to [-pi, pi); polarity by its half plane; the
      // orientation error folded to [0, pi/2].
      int32_t diff = t - kKirschSideThetaQ13[d];
      if (diff < -kQ13Pi) diff += 2 * kQ13Pi;
      if (diff >= kQ13Pi) diff -= 2 * kQ13Pi;
      const int32_t a = diff < 0 ? -diff : diff;
      const bool towards = a <= kQ13HalfPi;
      const int32_t error = towards ? a : kQ13Pi - a;
      const int value = error > gate_or_all ? 0 : (towards || !split_polarity ? 1 : 2);
      code = static_cast<uint8_t>(code | (value << (2 * d)));
    }
    lut_[static_cast<std::size_t>(t + kQ13Pi)] = code;
  }
}

Status checkBinarizeOptions(const BinarizeOptions& options) {
  if (options.orientation_gate_q13 < 0 || options.orientation_gate_q13 > kQ13HalfPi) {
    return Status::Error(StatusCode::kInvalidArgument, "binarize: orientation gate outside 0 .. pi/2");
  }
  if (options.k_hi_q8 < options.k_lo_q8) {
    return Status::Error(StatusCode::kInvalidArgument, "binarize: k_hi below k_lo");
  }
  if (options.t_mag_q13 < 0) return Status::Error(StatusCode::kInvalidArgument, "binarize: t_mag below 0");
  return Status::Ok();
}

FrameStatistics computeStatistics(const std::array<ImageView<const uint16_t>, kNumDirections>& kirsch,
                                  int threads) {
  FrameStatistics stats;
  const int w = kirsch[0].width;
  const int h = kirsch[0].height;
  if (kirsch[0].empty() || w < 3 || h < 3) return stats;
  for (const auto& k : kirsch)
    if (k.empty() || k.width != w || k.height != h) return FrameStatistics();
  const uint64_t n = static_cast<uint64_t>(w - 2) * static_cast<uint64_t>(h - 2);
  // One direction per band (the sums are exact integers, so the split changes nothing).
  forBands(kNumDirections, threads, [&](int d_begin, int d_end) {
  for (int d = d_begin; d < d_end; ++d) {
    const auto& k = kirsch[d];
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
  });
  stats.valid = true;
  return stats;
}

Status binarize(const std::array<ImageView<const uint16_t>, kNumDirections>& kirsch,
                ImageView<const int16_t> magnitude_q13, ImageView<const int16_t> theta_q13,
                const FrameStatistics& stats, const BinarizeOptions& options,
                const std::array<ImageView<uint8_t>, kNumDirections>& bw, OrientationCodes* codes,
                int threads) {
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
  const Status st = checkBinarizeOptions(options);
  if (!st.ok()) return st;
  const int32_t t_mag = options.t_mag_q13;
  OrientationCodes local;
  if (use_theta) {
    if (codes == nullptr) codes = &local;
    if (!codes->builtFor(options)) *codes = OrientationCodes(gate, split);
  }
  std::array<uint32_t, kNumDirections> t_lo, t_hi;
  for (int d = 0; d < kNumDirections; ++d) {
    t_lo[d] = t_hi[d] = 0xFFFFFFFFu;  // invalid statistics: nothing passes
    if (stats.valid) {
      t_lo[d] = thresholdQ4(stats.direction[d], options.k_lo_q8);
      t_hi[d] = thresholdQ4(stats.direction[d], options.k_hi_q8);
    }
  }
  forBands(h, threads, [&](int y_begin, int y_end) {
  std::vector<uint8_t> code_row(use_theta ? static_cast<std::size_t>(w) : 0);
  for (int y = y_begin; y < y_end; ++y) {
    if (use_theta) {
      const int16_t* th = theta_q13.row(y);
      for (int x = 0; x < w; ++x) code_row[x] = codes->code(th[x]);
    }
    for (int d = 0; d < kNumDirections; ++d) {
      binarizeRow(kirsch[d].row(y), magnitude_q13.row(y), use_theta ? code_row.data() : nullptr, w, t_lo[d],
                  t_hi[d], t_mag, 2 * d, bw[d].row(y));
    }
  }
  });
  return Status::Ok();
}

}  // namespace ravven_tag
