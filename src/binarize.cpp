// Stage 4 `binarize`: frame statistics of the Kirsch responses and the hysteresis threshold
// (thesis 4.3.4.2, 5.4.2, eq. 4.4 as intended; see binarize.h).
// The row kernels are compiled once per SIMD target (simd.h): this file includes itself through
// Highway's foreach_target.h, and everything but the kernels is compiled once (HWY_ONCE).
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "src/binarize.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include <algorithm>
#include <cstring>

#include "ravven_tag/binarize.h"
#include "ravven_tag/fixed_point.h"
#include "ravven_tag/parallel.h"
#if HWY_ARCH_X86_64
#include "src/kernels_sse2.h"
#endif

#ifndef RAVVEN_BINARIZE_ROW_TYPES_
#define RAVVEN_BINARIZE_ROW_TYPES_
namespace ravven_tag {
namespace binarize_detail {

// Thresholds of one row, uint16 (see thresholdPixels), per direction: `hi[d]` one value for the
// whole row, `lo[d]` points to one value (stride 0) or to one per pixel (stride 1, the shadow
// compensation).
struct RowThresholds {
  const uint16_t* lo[kNumDirections];
  uint16_t hi[kNumDirections];
};

// The orientation gate and polarity of one plane at one pixel (OrientationCodes' rule, computed
// instead of looked up: a branch-free 16-bit form that vectorizes): 0 outside the gate, 1 towards
// the mask's 5-side, 2 away from it (1 without the split). Why it is the rule: with t and s in
// [-pi, pi], u = |t - s| <= 2 pi fits 16 bits unsigned, the wrapped difference's magnitude is
// a = min(u, 2 pi - u) (both branches of the wrap), and the folded error is min(a, pi - a).
struct CodeParams {
  int16_t side[kNumDirections];  // kKirschSideThetaQ13
  uint16_t gate;                 // the gate, or pi/2 (everything passes) when it is off
  uint16_t split;                // 1: polarity split
};
inline uint8_t planeCode(int16_t t, int16_t s, uint16_t gate, uint16_t split) {
  const uint16_t u = static_cast<uint16_t>(static_cast<uint16_t>(t > s ? t : s) - static_cast<uint16_t>(t > s ? s : t));
  const uint16_t wrapped = static_cast<uint16_t>(2 * kQ13Pi - u);
  const uint16_t a = u < wrapped ? u : wrapped;
  const uint16_t folded = static_cast<uint16_t>(kQ13Pi - a);
  const uint16_t error = a < folded ? a : folded;
  const uint16_t pass = error <= gate;
  const uint16_t away = static_cast<uint16_t>((a > kQ13HalfPi) & split);
  return static_cast<uint8_t>(pass << away);
}

// The scalar form of thresholdRow, the specification of the SIMD one below (and the kernel of the
// baseline target HWY_SCALAR, where GCC vectorizes it as far as SSE2 allows).
// The threshold of one row in all four directions, 0/1, times each plane's code when kCodes
// (split polarity or the orientation gate on; theta clamped to [-pi, pi] as OrientationCodes).
// Branch-free (bitwise instead of logical operators) so that the compiler vectorizes it; the
// magnitude gate and the rows of m and theta are shared by the four planes. Why 16-bit compares:
// (K << 4) > t  <=>  K > floor(t / 16) for integers K, t >= 0, so the Q4 thresholds become uint16
// ones (clamped at 65535, which no K exceeds: then nothing passes) and every lane is 16 bits
// wide. kStride 0: one low threshold per direction for the row; 1: one per pixel.
template <int kStride, bool kCodes>
inline void thresholdPixels(const uint16_t* __restrict k0, const uint16_t* __restrict k1,
                                                           const uint16_t* __restrict k2, const uint16_t* __restrict k3,
                                                           const int16_t* __restrict m, const int16_t* __restrict th,
                                                           int n, const RowThresholds& t, int16_t t_mag,
                                                           const CodeParams& p, uint8_t* __restrict o0,
                                                           uint8_t* __restrict o1, uint8_t* __restrict o2,
                                                           uint8_t* __restrict o3) {
  const uint16_t* __restrict lo0 = t.lo[0];
  const uint16_t* __restrict lo1 = t.lo[1];
  const uint16_t* __restrict lo2 = t.lo[2];
  const uint16_t* __restrict lo3 = t.lo[3];
  const uint16_t hi0 = t.hi[0], hi1 = t.hi[1], hi2 = t.hi[2], hi3 = t.hi[3];
  const int16_t s0 = p.side[0], s1 = p.side[1], s2 = p.side[2], s3 = p.side[3];
  const uint16_t gate_theta = p.gate, split = p.split;
  for (int x = 0; x < n; ++x) {
    const int i = x * kStride;
    const int gate = m[x] > t_mag;
    uint8_t b0 = static_cast<uint8_t>((k0[x] > hi0) | ((k0[x] > lo0[i]) & gate));
    uint8_t b1 = static_cast<uint8_t>((k1[x] > hi1) | ((k1[x] > lo1[i]) & gate));
    uint8_t b2 = static_cast<uint8_t>((k2[x] > hi2) | ((k2[x] > lo2[i]) & gate));
    uint8_t b3 = static_cast<uint8_t>((k3[x] > hi3) | ((k3[x] > lo3[i]) & gate));
    if (kCodes) {
      const int16_t raw = th[x];
      const int16_t tc = raw < -kQ13Pi ? static_cast<int16_t>(-kQ13Pi) : (raw > kQ13Pi ? static_cast<int16_t>(kQ13Pi) : raw);
      b0 = static_cast<uint8_t>(b0 * planeCode(tc, s0, gate_theta, split));
      b1 = static_cast<uint8_t>(b1 * planeCode(tc, s1, gate_theta, split));
      b2 = static_cast<uint8_t>(b2 * planeCode(tc, s2, gate_theta, split));
      b3 = static_cast<uint8_t>(b3 * planeCode(tc, s3, gate_theta, split));
    }
    o0[x] = b0;
    o1[x] = b1;
    o2[x] = b2;
    o3[x] = b3;
  }
}

}  // namespace binarize_detail
}  // namespace ravven_tag
#endif  // RAVVEN_BINARIZE_ROW_TYPES_

HWY_BEFORE_NAMESPACE();
namespace ravven_tag {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;
using binarize_detail::CodeParams;
using binarize_detail::RowThresholds;

#if HWY_TARGET != HWY_SCALAR && !RAVVEN_SSE2_KERNELS
// thresholdPixels on uint16 lanes, one vector of pixels from the given pointers (lo: one per
// pixel with kStride 1, else lo_v). The same operations as planeCode and thresholdPixels, lane
// for lane: compares give masks, the codes 1 / 2 come from the masks.
template <int kStride, bool kCodes, class DU>
HWY_INLINE void thresholdVector(DU du, const uint16_t* const* k, const int16_t* m, const int16_t* th,
                                const uint16_t* const* lo, const hn::Vec<DU>* lo_v, const hn::Vec<DU>* hi_v,
                                int16_t t_mag, const CodeParams& p, uint8_t* const* o) {
  const hn::RebindToSigned<DU> di;
  const hn::Rebind<uint8_t, DU> d8;
  using VU = hn::Vec<DU>;
  const auto gate = hn::RebindMask(du, hn::Gt(hn::LoadU(di, m), hn::Set(di, t_mag)));
  VU tc_u = hn::Zero(du);
  hn::Vec<decltype(di)> tc = hn::Zero(di);
  if (kCodes) tc = hn::Min(hn::Max(hn::LoadU(di, th), hn::Set(di, -kQ13Pi)), hn::Set(di, kQ13Pi));
  (void)tc_u;
  using M = hn::Mask<DU>;
  M sets[kNumDirections];
  for (int d = 0; d < kNumDirections; ++d) {
    const VU kv = hn::LoadU(du, k[d]);
    const VU lov = kStride ? hn::LoadU(du, lo[d]) : lo_v[d];
    sets[d] = hn::Or(hn::Gt(kv, hi_v[d]), hn::And(hn::Gt(kv, lov), gate));
  }
  // No pixel passes in any plane: the codes would multiply zeros (exact skip).
  if (kCodes &&
      hn::AllFalse(du, hn::Or(hn::Or(sets[0], sets[1]), hn::Or(sets[2], sets[3])))) {
    for (int d = 0; d < kNumDirections; ++d) hn::StoreU(hn::Zero(d8), d8, o[d]);
    return;
  }
  for (int d = 0; d < kNumDirections; ++d) {
    const auto set = sets[d];
    VU value = hn::Set(du, 1);
    if (kCodes) {
      const auto s = hn::Set(di, p.side[d]);
      const VU u = hn::BitCast(du, hn::Sub(hn::Max(tc, s), hn::Min(tc, s)));
      const VU wrapped = hn::Sub(hn::Set(du, static_cast<uint16_t>(2 * kQ13Pi)), u);
      const VU a = hn::Min(u, wrapped);
      const VU folded = hn::Sub(hn::Set(du, static_cast<uint16_t>(kQ13Pi)), a);
      const VU error = hn::Min(a, folded);
      const VU away = hn::And(hn::VecFromMask(du, hn::Gt(a, hn::Set(du, static_cast<uint16_t>(kQ13HalfPi)))),
                              hn::Set(du, p.split));
      value = hn::IfThenZeroElse(hn::Gt(error, hn::Set(du, p.gate)), hn::Add(value, away));
    }
    const VU out = hn::IfThenElseZero(set, value);
    hn::StoreU(hn::DemoteTo(d8, hn::BitCast(di, out)), d8, o[d]);
  }
}

template <int kStride, bool kCodes>
HWY_INLINE void thresholdLanes(const uint16_t* k0, const uint16_t* k1, const uint16_t* k2, const uint16_t* k3,
                               const int16_t* m, const int16_t* th, int n, const RowThresholds& t, int16_t t_mag,
                               const CodeParams& p, uint8_t* o0, uint8_t* o1, uint8_t* o2, uint8_t* o3) {
  const hn::ScalableTag<uint16_t> du;
  using VU = hn::Vec<decltype(du)>;
  const int lanes = static_cast<int>(hn::Lanes(du));
  VU lo_v[kNumDirections], hi_v[kNumDirections];
  for (int d = 0; d < kNumDirections; ++d) {
    lo_v[d] = hn::Set(du, t.lo[d][0]);
    hi_v[d] = hn::Set(du, t.hi[d]);
  }
  int x = 0;
  for (; x + lanes <= n; x += lanes) {
    const uint16_t* k[kNumDirections] = {k0 + x, k1 + x, k2 + x, k3 + x};
    const uint16_t* lo[kNumDirections] = {t.lo[0] + x * kStride, t.lo[1] + x * kStride, t.lo[2] + x * kStride,
                                          t.lo[3] + x * kStride};
    uint8_t* o[kNumDirections] = {o0 + x, o1 + x, o2 + x, o3 + x};
    thresholdVector<kStride, kCodes>(du, k, m + x, kCodes ? th + x : nullptr, lo, lo_v, hi_v, t_mag, p, o);
  }
  if (x == n) return;
  // The last partial vector through zero-padded buffers (64 lanes: the widest target's).
  const int rest = n - x;
  HWY_ALIGN uint16_t bk[kNumDirections][64] = {}, blo[kNumDirections][64] = {};
  HWY_ALIGN int16_t bm[64] = {}, bth[64] = {};
  HWY_ALIGN uint8_t bo[kNumDirections][64];
  const uint16_t* src[kNumDirections] = {k0, k1, k2, k3};
  uint8_t* dst[kNumDirections] = {o0, o1, o2, o3};
  for (int i = 0; i < rest; ++i) {
    for (int d = 0; d < kNumDirections; ++d) {
      bk[d][i] = src[d][x + i];
      if (kStride) blo[d][i] = t.lo[d][x + i];
    }
    bm[i] = m[x + i];
    if (kCodes) bth[i] = th[x + i];
  }
  const uint16_t* k[kNumDirections] = {bk[0], bk[1], bk[2], bk[3]};
  const uint16_t* lo[kNumDirections] = {blo[0], blo[1], blo[2], blo[3]};
  uint8_t* o[kNumDirections] = {bo[0], bo[1], bo[2], bo[3]};
  thresholdVector<kStride, kCodes>(du, k, bm, bth, lo, lo_v, hi_v, t_mag, p, o);
  for (int d = 0; d < kNumDirections; ++d)
    for (int i = 0; i < rest; ++i) dst[d][x + i] = bo[d][i];
}
#elif RAVVEN_SSE2_KERNELS
// Highway's x86 baseline is one lane wide, and its SSSE3 / SSE4 code is slower: the SSE2 kernel
// (kernels_sse2.h) does the groups of 8, the plain form the rest.
template <int kStride, bool kCodes>
HWY_INLINE void thresholdLanes(const uint16_t* k0, const uint16_t* k1, const uint16_t* k2, const uint16_t* k3,
                               const int16_t* m, const int16_t* th, int n, const RowThresholds& t, int16_t t_mag,
                               const CodeParams& p, uint8_t* o0, uint8_t* o1, uint8_t* o2, uint8_t* o3) {
  const uint16_t* k[kNumDirections] = {k0, k1, k2, k3};
  uint8_t* o[kNumDirections] = {o0, o1, o2, o3};
  const int x = sse2::thresholdRow<kStride, kCodes>(k, m, th, n, t.lo, t.hi, t_mag, p.side, p.gate, p.split, o);
  RowThresholds rest = t;
  for (int d = 0; d < kNumDirections; ++d) rest.lo[d] += x * kStride;
  binarize_detail::thresholdPixels<kStride, kCodes>(k0 + x, k1 + x, k2 + x, k3 + x, m + x, kCodes ? th + x : th, n - x,
                                                    rest, t_mag, p, o0 + x, o1 + x, o2 + x, o3 + x);
}
#endif  // HWY_TARGET != HWY_SCALAR && !RAVVEN_SSE2_KERNELS

// with_codes: the codes of `p` applied (theta's row `th` read); otherwise th may be null.
void thresholdRowImpl(const uint16_t* k0, const uint16_t* k1, const uint16_t* k2, const uint16_t* k3,
                      const int16_t* m, const int16_t* th, int n, const RowThresholds& t, bool per_pixel,
                      int16_t t_mag, const CodeParams& p, bool with_codes, uint8_t* o0, uint8_t* o1, uint8_t* o2,
                      uint8_t* o3) {
#if HWY_TARGET == HWY_SCALAR && !HWY_ARCH_X86_64
  using binarize_detail::thresholdPixels;
#else
#define thresholdPixels thresholdLanes
#endif
  if (with_codes) {
    if (per_pixel)
      thresholdPixels<1, true>(k0, k1, k2, k3, m, th, n, t, t_mag, p, o0, o1, o2, o3);
    else
      thresholdPixels<0, true>(k0, k1, k2, k3, m, th, n, t, t_mag, p, o0, o1, o2, o3);
  } else if (per_pixel) {
    thresholdPixels<1, false>(k0, k1, k2, k3, m, th, n, t, t_mag, p, o0, o1, o2, o3);
  } else {
    thresholdPixels<0, false>(k0, k1, k2, k3, m, th, n, t, t_mag, p, o0, o1, o2, o3);
  }
#undef thresholdPixels
}

// Running maximum and minimum of one row into acc and low (over a band of rows).
void rowMaxMinImpl(const uint8_t* HWY_RESTRICT r, int n, uint8_t* HWY_RESTRICT acc, uint8_t* HWY_RESTRICT low) {
  const hn::ScalableTag<uint8_t> d;
  const int lanes = static_cast<int>(hn::Lanes(d));
  int x = 0;
  for (; x + lanes <= n; x += lanes) {
    const auto v = hn::LoadU(d, r + x);
    hn::StoreU(hn::Max(v, hn::LoadU(d, acc + x)), d, acc + x);
    hn::StoreU(hn::Min(v, hn::LoadU(d, low + x)), d, low + x);
  }
  for (; x < n; ++x) {
    acc[x] = r[x] > acc[x] ? r[x] : acc[x];
    low[x] = r[x] < low[x] ? r[x] : low[x];
  }
}

}  // namespace HWY_NAMESPACE
}  // namespace ravven_tag
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
#include "src/simd_dispatch.h"

namespace ravven_tag {

RAVVEN_SIMD_EXPORT(thresholdRowImpl);
RAVVEN_SIMD_EXPORT(rowMaxMinImpl);

namespace {

using binarize_detail::CodeParams;
using binarize_detail::RowThresholds;

// Unsigned 128-bit arithmetic for the variance, as two 64-bit halves: 32-bit targets (ARMv7)
// have no __int128. Exact, like the __int128 form it replaced (test_binarize compares it with a
// double-precision variance; the front-end dumps are the same bit for bit).
struct U128 {
  uint64_t hi, lo;
};
U128 mul64(uint64_t a, uint64_t b) {
  const uint64_t a0 = a & 0xFFFFFFFFu, a1 = a >> 32, b0 = b & 0xFFFFFFFFu, b1 = b >> 32;
  const uint64_t p00 = a0 * b0, p01 = a0 * b1, p10 = a1 * b0, p11 = a1 * b1;
  const uint64_t mid = (p00 >> 32) + (p01 & 0xFFFFFFFFu) + (p10 & 0xFFFFFFFFu);
  return {p11 + (p01 >> 32) + (p10 >> 32) + (mid >> 32), (mid << 32) | (p00 & 0xFFFFFFFFu)};
}
U128 sub128(U128 a, U128 b) { return {a.hi - b.hi - (a.lo < b.lo ? 1 : 0), a.lo - b.lo}; }
// floor(v / d) for d < 2^63 when the quotient fits 64 bits: restoring long division.
uint64_t div128(U128 v, uint64_t d) {
  uint64_t r = 0, q = 0;
  for (int i = 127; i >= 0; --i) {
    r = (r << 1) | (((i >= 64 ? v.hi >> (i - 64) : v.lo >> i)) & 1u);
    if (r >= d) {
      r -= d;
      if (i < 64) q |= uint64_t{1} << i;
    }
  }
  return q;
}
// 256 (n sumsq - sum^2) / n^2, floored (n sumsq >= sum^2 for real sums).
uint64_t varianceQ8(uint64_t n, uint64_t sum, uint64_t sumsq) {
  const U128 num = sub128(mul64(n, sumsq), mul64(sum, sum));
  const U128 num256 = {(num.hi << 8) | (num.lo >> 56), num.lo << 8};
  return div128(num256, n * n);
}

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

void thresholdRow(const uint16_t* k0, const uint16_t* k1, const uint16_t* k2, const uint16_t* k3, const int16_t* m,
                  const int16_t* th, int n, const RowThresholds& t, bool per_pixel, int16_t t_mag, const CodeParams& p,
                  bool with_codes, uint8_t* o0, uint8_t* o1, uint8_t* o2, uint8_t* o3) {
  RAVVEN_SIMD_DISPATCH(thresholdRowImpl)(k0, k1, k2, k3, m, th, n, t, per_pixel, t_mag, p, with_codes, o0, o1, o2, o3);
}

void rowMaxMin(const uint8_t* r, int n, uint8_t* acc, uint8_t* low) { RAVVEN_SIMD_DISPATCH(rowMaxMinImpl)(r, n, acc, low); }

// The shadow compensation's tiles: the brightest gray per tile (a vertical running max over the
// tile's rows, then across each tile's columns).
void tileWhites(ImageView<const uint8_t> gray, FrameStatistics* stats) {
  const int w = gray.width, h = gray.height;
  const int tx = (w + kShadowTile - 1) >> kShadowTileShift;
  const int ty = (h + kShadowTile - 1) >> kShadowTileShift;
  stats->tile_white.assign(static_cast<std::size_t>(tx) * ty, 0);
  std::vector<uint8_t> acc(static_cast<std::size_t>(w)), low(static_cast<std::size_t>(w), uint8_t{255});
  uint8_t gray_max = 0;
  for (int j = 0; j < ty; ++j) {
    std::fill(acc.begin(), acc.end(), uint8_t{0});
    for (int y = j << kShadowTileShift; y < std::min(h, (j + 1) << kShadowTileShift); ++y)
      rowMaxMin(gray.row(y), w, acc.data(), low.data());
    for (int i = 0; i < tx; ++i) {
      const int x1 = std::min(w, (i + 1) << kShadowTileShift);
      const uint8_t m = *std::max_element(acc.begin() + (i << kShadowTileShift), acc.begin() + x1);
      stats->tile_white[static_cast<std::size_t>(j) * tx + i] = m;
      gray_max = std::max(gray_max, m);
    }
  }
  stats->width = w;
  stats->height = h;
  stats->tiles_x = tx;
  stats->tiles_y = ty;
  stats->gray_max = gray_max;
  stats->gray_min = *std::min_element(low.begin(), low.end());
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
  if (options.shadow_floor_q8 < 1 || options.shadow_floor_q8 > 256)
    return Status::Error(StatusCode::kInvalidArgument, "binarize: shadow floor outside 1 .. 256 (Q8)");
  if (options.contrast_floor_q8 < 1 || options.contrast_floor_q8 > 256)
    return Status::Error(StatusCode::kInvalidArgument, "binarize: contrast floor outside 1 .. 256 (Q8)");
  if (options.threshold_cap_q8 > 128)
    return Status::Error(StatusCode::kInvalidArgument, "binarize: threshold_cap_q8 must be 0..128");
  return Status::Ok();
}

uint32_t contrastScaleQ8(const FrameStatistics& stats, uint16_t floor_q8) {
  if (floor_q8 >= 256 || stats.gray_max == 0 || stats.gray_max < stats.gray_min) return 256;
  const uint32_t range = uint32_t{stats.gray_max} - stats.gray_min;
  const uint32_t s = (range * 256u * 256u) / (255u * kShadowKneeQ8);
  return std::max<uint32_t>(floor_q8, std::min<uint32_t>(256u, s));
}

uint32_t shadowScaleQ8(const FrameStatistics& stats, int tile_x, int tile_y, uint16_t floor_q8) {
  if (floor_q8 >= 256 || stats.gray_max == 0 || tile_x < 0 || tile_y < 0 || tile_x >= stats.tiles_x ||
      tile_y >= stats.tiles_y)
    return 256;
  const uint32_t white = stats.tile_white[static_cast<std::size_t>(tile_y) * stats.tiles_x + tile_x];
  const uint32_t s = (white * 256u * 256u) / (uint32_t{stats.gray_max} * kShadowKneeQ8);
  return std::max<uint32_t>(floor_q8, std::min<uint32_t>(256u, s));
}

FrameStatistics statisticsFromSums(const KirschSums& sums, int w, int h, ImageView<const uint8_t> gray) {
  FrameStatistics stats;
  if (w < 3 || h < 3) return stats;
  const uint64_t n = static_cast<uint64_t>(w - 2) * static_cast<uint64_t>(h - 2);
  for (int d = 0; d < kNumDirections; ++d) {
    const uint64_t sum = sums.sum[d], sumsq = sums.sumsq[d];
    DirectionStatistics& s = stats.direction[d];
    s.mean_q4 = static_cast<uint32_t>((sum * 16 + n / 2) / n);
    // 256 var = 256 (n sumsq - sum^2) / n^2, exact in 128-bit arithmetic.
    s.sigma_q4 = static_cast<uint32_t>(isqrt64(varianceQ8(n, sum, sumsq)));
  }
  stats.valid = true;
  if (!gray.empty() && gray.width == w && gray.height == h) tileWhites(gray, &stats);
  return stats;
}

FrameStatistics computeStatistics(const std::array<ImageView<const uint16_t>, kNumDirections>& kirsch,
                                  int threads, ImageView<const uint8_t> gray) {
  const int w = kirsch[0].width;
  const int h = kirsch[0].height;
  if (kirsch[0].empty() || w < 3 || h < 3) return FrameStatistics();
  for (const auto& k : kirsch)
    if (k.empty() || k.width != w || k.height != h) return FrameStatistics();
  KirschSums sums;
  // One direction per band (the sums are exact integers, so the split changes nothing).
  forBands(kNumDirections, threads, [&](int d_begin, int d_end) {
    for (int d = d_begin; d < d_end; ++d)
      for (int y = 1; y < h - 1; ++y) kirschRowSums(kirsch[d].row(y) + 1, w - 2, &sums.sum[d], &sums.sumsq[d]);
  });
  return statisticsFromSums(sums, w, h, gray);
}

namespace {

// binarize and kirschBinarize: the checks, the thresholds and the band loop, with the Kirsch rows
// from `rows_of(y, buffer)` (planes, or computed into the band's row buffer); `source_ok(w, h)`
// checks where the rows come from against the frame's size (an error, or Ok).
template <typename SourceOk, typename RowsOf>
Status binarizeRows(ImageView<const int16_t> magnitude_q13, ImageView<const int16_t> theta_q13,
                    const FrameStatistics& stats, const BinarizeOptions& options,
                    const std::array<ImageView<uint8_t>, kNumDirections>& bw, int threads, bool row_buffers,
                    const SourceOk& source_ok, const RowsOf& rows_of) {
  const int w = magnitude_q13.width;
  const int h = magnitude_q13.height;
  if (magnitude_q13.empty()) return Status::Error(StatusCode::kInvalidArgument, "binarize: empty magnitude");
  const Status source = source_ok(w, h);
  if (!source.ok()) return source;
  for (int d = 0; d < kNumDirections; ++d) {
    if (bw[d].empty() || bw[d].width != w || bw[d].height != h)
      return Status::Error(StatusCode::kInvalidArgument, "binarize: plane size mismatch");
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
  // The magnitude gate scaled with the statistics' frame contrast (contrast_floor_q8).
  const int16_t t_mag = static_cast<int16_t>(
      (static_cast<int32_t>(options.t_mag_q13) * static_cast<int32_t>(contrastScaleQ8(stats, options.contrast_floor_q8))) >> 8);
  CodeParams codes{};
  for (int d = 0; d < kNumDirections; ++d) codes.side[d] = static_cast<int16_t>(kKirschSideThetaQ13[d]);
  codes.gate = static_cast<uint16_t>(gate == 0 ? kQ13HalfPi : gate);
  codes.split = split ? 1 : 0;
  std::array<uint64_t, kNumDirections> t_lo, t_hi;
  for (int d = 0; d < kNumDirections; ++d) {
    t_lo[d] = t_hi[d] = 0xFFFFFFFFu;  // invalid statistics: nothing passes (clamped to 65535 below)
    if (stats.valid) {
      t_lo[d] = thresholdQ4(stats.direction[d], options.k_lo_q8);
      t_hi[d] = thresholdQ4(stats.direction[d], options.k_hi_q8);
    }
  }
  // The cap of cluttered frames (threshold_cap_q8), from the statistics' gray range.
  if (stats.valid && options.threshold_cap_q8 > 0 && stats.gray_max > stats.gray_min) {
    const uint64_t step_q4 = 15u * static_cast<uint64_t>(stats.gray_max - stats.gray_min) << kStatFracBits;
    const uint64_t cap = (step_q4 * options.threshold_cap_q8) >> 8;
    for (int d = 0; d < kNumDirections; ++d) {
      t_lo[d] = std::min(t_lo[d], cap);
      t_hi[d] = std::min(t_hi[d], 2 * cap);
    }
  }
  // The frame's thresholds as uint16 (see thresholdPixels). With the shadow compensation, per
  // tile row one low threshold per pixel and direction, each tile's scaled by its shadowScaleQ8
  // (rows of a tile row where every scale is 1 take the frame's).
  const auto to16 = [](uint64_t t_q4, uint64_t scale_q8) {
    return static_cast<uint16_t>(std::min<uint64_t>(((t_q4 * scale_q8) >> 8) >> kStatFracBits, 0xFFFF));
  };
  std::array<uint16_t, kNumDirections> frame_lo;
  RowThresholds frame_t;
  for (int d = 0; d < kNumDirections; ++d) {
    frame_lo[d] = to16(t_lo[d], 256);
    frame_t.lo[d] = &frame_lo[d];
    frame_t.hi[d] = to16(t_hi[d], 256);
  }
  const bool shadow = stats.valid && options.shadow_floor_q8 < 256 && stats.width == w && stats.height == h;
  const int tiles_x = (w + kShadowTile - 1) >> kShadowTileShift;
  forBands(h, threads, [&](int y_begin, int y_end) {
    std::vector<uint32_t> scales(static_cast<std::size_t>(tiles_x));
    std::vector<uint16_t> per_pixel;
    KirschRowBuffer buffer(row_buffers ? w : 0);
    RowThresholds tile_t = frame_t;
    bool scaled = false;
    int tiles_row = -1;
    for (int y = y_begin; y < y_end; ++y) {
      if (shadow && (y >> kShadowTileShift) != tiles_row) {
        tiles_row = y >> kShadowTileShift;
        scaled = false;
        for (int i = 0; i < tiles_x; ++i) {
          scales[i] = shadowScaleQ8(stats, i, tiles_row, options.shadow_floor_q8);
          scaled |= scales[i] != 256;
        }
        if (scaled) {
          per_pixel.resize(static_cast<std::size_t>(w) * kNumDirections);
          for (int d = 0; d < kNumDirections; ++d) {
            uint16_t* lo = per_pixel.data() + static_cast<std::size_t>(d) * w;
            for (int i = 0; i < tiles_x; ++i)
              std::fill(lo + (i << kShadowTileShift), lo + std::min(w, (i + 1) << kShadowTileShift), to16(t_lo[d], scales[i]));
            tile_t.lo[d] = lo;
          }
        }
      }
      uint8_t* rows[kNumDirections];
      for (int d = 0; d < kNumDirections; ++d) rows[d] = bw[d].row(y);
      const std::array<const uint16_t*, kNumDirections> k = rows_of(y, &buffer);
      thresholdRow(k[0], k[1], k[2], k[3], magnitude_q13.row(y), use_theta ? theta_q13.row(y) : nullptr, w,
                   scaled ? tile_t : frame_t, scaled, t_mag, codes, use_theta, rows[0], rows[1], rows[2], rows[3]);
    }
  });
  return Status::Ok();
}

}  // namespace

Status binarize(const std::array<ImageView<const uint16_t>, kNumDirections>& kirsch,
                ImageView<const int16_t> magnitude_q13, ImageView<const int16_t> theta_q13,
                const FrameStatistics& stats, const BinarizeOptions& options,
                const std::array<ImageView<uint8_t>, kNumDirections>& bw, int threads) {
  return binarizeRows(
      magnitude_q13, theta_q13, stats, options, bw, threads, false,
      [&](int w, int h) {
        for (int d = 0; d < kNumDirections; ++d)
          if (kirsch[d].empty() || kirsch[d].width != w || kirsch[d].height != h)
            return Status::Error(StatusCode::kInvalidArgument, "binarize: plane size mismatch");
        return Status::Ok();
      },
      [&](int y, KirschRowBuffer*) {
        return std::array<const uint16_t*, kNumDirections>{kirsch[0].row(y), kirsch[1].row(y), kirsch[2].row(y),
                                                           kirsch[3].row(y)};
      });
}

Status kirschBinarize(ImageView<const uint8_t> gray, const KirschOptions& kirsch_options,
                      ImageView<const int16_t> magnitude_q13, ImageView<const int16_t> theta_q13,
                      const FrameStatistics& stats, const BinarizeOptions& options,
                      const std::array<ImageView<uint8_t>, kNumDirections>& bw, int threads) {
  return binarizeRows(
      magnitude_q13, theta_q13, stats, options, bw, threads, true,
      [&](int w, int h) {
        if (gray.empty() || gray.width != w || gray.height != h || gray.stride < gray.width)
          return Status::Error(StatusCode::kInvalidArgument, "kirschBinarize: gray and magnitude differ in size");
        return Status::Ok();
      },
      [&](int y, KirschRowBuffer* buffer) {
        kirschRows(gray, y, kirsch_options, buffer->rows);
        return std::array<const uint16_t*, kNumDirections>{buffer->rows[0], buffer->rows[1], buffer->rows[2],
                                                           buffer->rows[3]};
      });
}

}  // namespace ravven_tag
#endif  // HWY_ONCE
