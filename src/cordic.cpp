// Stage 2 `gradient`: the fixed-point CORDIC atan2 of thesis Figs. 5.12-5.16 (see cordic.h for
// the one change, the normalizing shift, and why).
// The row kernel is compiled once per SIMD target (simd.h): this file includes itself through
// Highway's foreach_target.h, and everything but the kernel is compiled once (HWY_ONCE).
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "src/cordic.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include <cstddef>
#include <utility>

#include "ravven_tag/cordic.h"
#include "ravven_tag/fixed_point.h"
#if HWY_ARCH_X86_64
#include <immintrin.h>

#include "src/kernels_sse2.h"
#endif

#ifndef RAVVEN_CORDIC_CONSTANTS_
#define RAVVEN_CORDIC_CONSTANTS_
namespace ravven_tag {
namespace cordic_detail {
// Sum of the LUT steps of the setup and the 10 iterations (for the z update of the row kernel).
constexpr int32_t lutSum() {
  int32_t sum = 0;
  for (int it = 2; it < 3 + kCordicIterations; ++it) sum += kCordicLutQ13[it];
  return sum;
}
}  // namespace cordic_detail
}  // namespace ravven_tag
#endif

HWY_BEFORE_NAMESPACE();
namespace ravven_tag {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

// Why this shape: cordicAtan2 is the readable specification; this is the same arithmetic without
// branches, on int32 lanes. Identities used, each exact:
//  * the normalizing shift s = 15 - floor(log2 m), m = max(|x|, |y|) <= 16384, read from the
//    exponent of float(m) (exact below 2^24); m = 0 is given s = 15 (its output is forced to 0);
//  * x + negIf(y >> k, sign y) = x + |y >> k| (an arithmetic shift keeps the sign);
//  * z - negIf(L, sign y) = z - L + (y < 0 ? 2L : 0), with the sum of the L folded into z's start;
//  * the K multiply (up to 35 bits) is split into two 32-bit products,
//    floor((256A + B) / 2^17) = floor((A + floor(B / 256)) / 2^9), exact because x >= 0.
// negIf(v, mask) = (v ^ mask) - mask for a mask of 0 or -1.
template <class D, class V>
HWY_INLINE void cordicLanes(D d, V x_in, V y_in, V* mag_out, V* angle_out) {
  const hn::Rebind<float, D> df;
  const V zero = hn::Zero(d);
  const V m = hn::Max(hn::Abs(x_in), hn::Abs(y_in));
  const V exponent = hn::ShiftRight<23>(hn::BitCast(d, hn::ConvertTo(df, hn::Or(m, hn::Set(d, 1)))));
  // Only outside the row domain (m >= 2^16) would s go below 0: no negative shift counts.
  const V s = hn::Max(hn::Sub(hn::Set(d, kCordicNormBits - 1 + 127), exponent), zero);
  const V x = hn::Shl(x_in, s);
  const V y = hn::Shl(y_in, s);
  const V sy = hn::ShiftRight<31>(y);
  V xo = hn::Abs(y);
  V yo = hn::Sub(zero, hn::Sub(hn::Xor(x, sy), sy));
  const V l1 = hn::Set(d, kCordicLutQ13[1]);
  V z = hn::Sub(hn::Sub(zero, hn::Sub(hn::Xor(l1, sy), sy)), hn::Set(d, cordic_detail::lutSum()));
  z = hn::Add(z, hn::And(hn::ShiftRight<31>(yo), hn::Set(d, 2 * kCordicLutQ13[2])));
  for (int it = 3; it < 3 + kCordicIterations; ++it) {
    const int sh = it - 3;
    const V xn = hn::Add(xo, hn::Abs(hn::ShiftRightSame(yo, sh)));
    const V so = hn::ShiftRight<31>(yo);
    const V yn = hn::Sub(yo, hn::Sub(hn::Xor(hn::ShiftRightSame(xo, sh), so), so));
    z = hn::Add(z, hn::And(hn::ShiftRight<31>(yn), hn::Set(d, 2 * kCordicLutQ13[it])));
    xo = xn;
    yo = yn;
  }
  const V angle = hn::Min(hn::Max(hn::Sub(zero, z), hn::Set(d, -kQ13Pi)), hn::Set(d, kQ13Pi));
  const V gain = hn::Set(d, kCordicGainQ17);
  const V a = hn::Mul(hn::ShiftRight<8>(xo), gain);
  const V b = hn::Add(hn::Mul(hn::And(xo, hn::Set(d, 255)), gain), hn::Set(d, 1 << (kCordicGainFracBits - 1)));
  const V mag_scaled = hn::ShiftRight<kCordicGainFracBits - 8>(hn::Add(a, hn::ShiftRight<8>(b)));
  const V half = hn::ShiftRight<1>(hn::Shl(hn::Set(d, 1), s));
  const V mag = hn::Shr(hn::Add(mag_scaled, half), s);
  const auto is_zero = hn::Eq(m, zero);
  *mag_out = hn::IfThenZeroElse(is_zero, mag);
  *angle_out = hn::IfThenZeroElse(is_zero, angle);
}

#if (HWY_TARGET == HWY_AVX2 || HWY_TARGET == HWY_AVX3)
// kernels_sse2.h's cordic8Narrow on 16 int16 lanes of AVX2 (the same arithmetic and bounds, see
// there; Highway's int32 form above took about 180 instructions a group of 8): groups of 16 whose
// max(|x|, |y|) are all under 2^14. Every pack and unpack here works within each 128-bit half; a
// pack of an unpack restores the order, and the inputs are put in order once after their pack.
// Returns 0 when a lane is outside, else 16 pixels done. Not on AVX3: there Highway's int32 form
// on 16 lanes was faster (detect, 5 synthetic frames, one thread, alternating: 4.75 ms a frame
// against 5.34 with this), while on AVX2 this one is (5.76 against 6.51 ms).
// The constants of cordic16Narrow, made once a row (GCC rebuilt each broadcast from a general
// register inside the loop, three instructions each, 14 of them a group of 16; the empty asm
// keeps it from folding them back into immediates).
struct Narrow16Constants {
  __m256i step[3 + kCordicIterations];
  __m256i half;
  __m256i two14;  // int16 1 << 14
  __m256i two14_less1;  // int16 (1 << 14) - 1
  __m256i angle_start;  // int16 static_cast<int16_t>(kCordicLutQ13[1] + lut_sum)
  __m256i three;  // int16 3
  __m256i low8;  // int16 255
  __m256i minus_pi;  // int16 static_cast<int16_t>(-kQ13Pi)
  __m256i pi;  // int16 static_cast<int16_t>(kQ13Pi)
  __m256i exponent_mask;  // int32 0x7F800000
  __m256i p_bits;  // int32 static_cast<int32_t>((kCordicNormBits - 3u + 2u * 127u) << 23)
  __m256i inv_offset;  // int32 (kCordicNormBits - 1) << 23
  __m256i gain_pair;  // int32 14060 | (32767 << 16)
  __m256i gain_round;  // int32 1 << (kCordicGainFracBits - 1)
  explicit Narrow16Constants(int32_t lut_sum) {
    for (int it = 1; it < 3 + kCordicIterations; ++it) step[it] = opaque(_mm256_set1_epi16(static_cast<int16_t>(2 * kCordicLutQ13[it])));
    step[0] = step[1];
    half = opaque(_mm256_castps_si256(_mm256_set1_ps(0.5f)));
    two14 = opaque(_mm256_set1_epi16(1 << 14));
    two14_less1 = opaque(_mm256_set1_epi16((1 << 14) - 1));
    angle_start = opaque(_mm256_set1_epi16(static_cast<int16_t>(kCordicLutQ13[1] + lut_sum)));
    three = opaque(_mm256_set1_epi16(3));
    low8 = opaque(_mm256_set1_epi16(255));
    minus_pi = opaque(_mm256_set1_epi16(static_cast<int16_t>(-kQ13Pi)));
    pi = opaque(_mm256_set1_epi16(static_cast<int16_t>(kQ13Pi)));
    exponent_mask = opaque(_mm256_set1_epi32(0x7F800000));
    p_bits = opaque(_mm256_set1_epi32(static_cast<int32_t>((kCordicNormBits - 3u + 2u * 127u) << 23)));
    inv_offset = opaque(_mm256_set1_epi32((kCordicNormBits - 1) << 23));
    gain_pair = opaque(_mm256_set1_epi32(14060 | (32767 << 16)));
    gain_round = opaque(_mm256_set1_epi32(1 << (kCordicGainFracBits - 1)));
  }
  static __m256i opaque(__m256i v) {
    asm("" : "+x"(v));
    return v;
  }
};

// 16 pixels from their int16 inputs (saturated: a lane at 2^14 or beyond, saturated or not, sends
// the group back), in order.
HWY_INLINE int cordic16NarrowFrom16(__m256i x16, __m256i y16, int16_t* HWY_RESTRICT mag_out,
                                    int16_t* HWY_RESTRICT theta_out, const Narrow16Constants& c) {
  const __m256i zero = _mm256_setzero_si256();
  const __m256i m16 = _mm256_max_epu16(_mm256_abs_epi16(x16), _mm256_abs_epi16(y16));  // |-32768| reads 32768 as unsigned
  if (_mm256_movemask_epi8(_mm256_cmpgt_epi16(_mm256_min_epu16(m16, c.two14),
                                              c.two14_less1)) != 0)
    return 0;
  const __m256i e_lo = _mm256_and_si256(_mm256_castps_si256(_mm256_cvtepi32_ps(_mm256_unpacklo_epi16(m16, zero))),
                                        c.exponent_mask);
  const __m256i e_hi = _mm256_and_si256(_mm256_castps_si256(_mm256_cvtepi32_ps(_mm256_unpackhi_epi16(m16, zero))),
                                        c.exponent_mask);
  const __m256i p_bits = c.p_bits;
  const __m256i p = _mm256_packs_epi32(_mm256_cvttps_epi32(_mm256_castsi256_ps(_mm256_sub_epi32(p_bits, e_lo))),
                                       _mm256_cvttps_epi32(_mm256_castsi256_ps(_mm256_sub_epi32(p_bits, e_hi))));
  const __m256 inv_lo = _mm256_castsi256_ps(_mm256_sub_epi32(e_lo, c.inv_offset));
  const __m256 inv_hi = _mm256_castsi256_ps(_mm256_sub_epi32(e_hi, c.inv_offset));
  const __m256i a = _mm256_mullo_epi16(x16, p);
  const __m256i b = _mm256_mullo_epi16(y16, p);
    const __m256i sy = _mm256_srai_epi16(b, 15);
  const __m256i xo = _mm256_sub_epi16(_mm256_xor_si256(_mm256_add_epi16(b, b), sy), sy);
  __m256i yo = _mm256_sub_epi16(sy, _mm256_xor_si256(_mm256_add_epi16(a, a), sy));
  __m256i nz = _mm256_sub_epi16(c.angle_start,
                                _mm256_and_si256(sy, c.step[1]));
  __m256i so = _mm256_srai_epi16(yo, 15);
  nz = _mm256_sub_epi16(nz, _mm256_and_si256(so, c.step[2]));
  const __m256i x1 = _mm256_sub_epi16(_mm256_add_epi16(xo, _mm256_xor_si256(yo, so)), so);
  __m256i yn = _mm256_sub_epi16(_mm256_add_epi16(yo, so), _mm256_xor_si256(xo, so));
  so = _mm256_srai_epi16(yn, 15);
  nz = _mm256_sub_epi16(nz, _mm256_and_si256(so, c.step[3]));
  yo = yn;
  const __m256i x2 = _mm256_sub_epi16(_mm256_add_epi16(x1, _mm256_xor_si256(_mm256_srai_epi16(yo, 1), so)), so);
  yn = _mm256_sub_epi16(_mm256_add_epi16(yo, so), _mm256_xor_si256(_mm256_srli_epi16(x1, 1), so));
  so = _mm256_srai_epi16(yn, 15);
  nz = _mm256_sub_epi16(nz, _mm256_and_si256(so, c.step[4]));
  yo = yn;
  const __m256i d = _mm256_sub_epi16(_mm256_xor_si256(_mm256_srai_epi16(yo, 1), so), so);
  const __m256i h = _mm256_srli_epi16(x2, 2);
  const __m256i x2_low = _mm256_and_si256(x2, c.three);
  __m256i xl = _mm256_add_epi16(_mm256_add_epi16(x2_low, x2_low), d);
  yn = _mm256_sub_epi16(_mm256_add_epi16(_mm256_add_epi16(yo, yo), so), _mm256_xor_si256(_mm256_srli_epi16(x2, 1), so));
  so = _mm256_srai_epi16(yn, 15);
  nz = _mm256_sub_epi16(nz, _mm256_and_si256(so, c.step[5]));
  yo = yn;
#pragma GCC unroll 10
  for (int it = 6; it < 3 + kCordicIterations; ++it) {
    const int sh = it - 3;
    __m256i xs = _mm256_add_epi16(h, _mm256_srli_epi16(xl, 3));  // xo >> 3
    if (sh > 3) xs = _mm256_srli_epi16(xs, sh - 3);
    xl = _mm256_sub_epi16(_mm256_add_epi16(xl, _mm256_xor_si256(_mm256_srai_epi16(yo, sh), so)), so);
    yn = _mm256_sub_epi16(_mm256_add_epi16(yo, so), _mm256_xor_si256(xs, so));
    so = _mm256_srai_epi16(yn, 15);
    nz = _mm256_sub_epi16(nz, _mm256_and_si256(so, c.step[it]));
    yo = yn;
  }
  // K as in cordicScaleK8: K = 14060 + 2 * 32767, one pmaddwd of (v, 2 v) a product.
  const __m256i q = _mm256_srli_epi16(_mm256_add_epi16(h, _mm256_srli_epi16(xl, 3)), 5);
  const __m256i r = _mm256_and_si256(_mm256_add_epi16(_mm256_slli_epi16(h, 3), xl), c.low8);
  const __m256i k = c.gain_pair;
  const __m256i q2 = _mm256_add_epi16(q, q);
  const __m256i r2 = _mm256_add_epi16(r, r);
  const __m256i round = c.gain_round;
  const __m256i ms_lo = _mm256_srai_epi32(
      _mm256_add_epi32(_mm256_madd_epi16(_mm256_unpacklo_epi16(q, q2), k),
                       _mm256_srli_epi32(_mm256_add_epi32(_mm256_madd_epi16(_mm256_unpacklo_epi16(r, r2), k), round), 8)),
      kCordicGainFracBits - 8);
  const __m256i ms_hi = _mm256_srai_epi32(
      _mm256_add_epi32(_mm256_madd_epi16(_mm256_unpackhi_epi16(q, q2), k),
                       _mm256_srli_epi32(_mm256_add_epi32(_mm256_madd_epi16(_mm256_unpackhi_epi16(r, r2), k), round), 8)),
      kCordicGainFracBits - 8);
  const __m256 half = _mm256_castsi256_ps(c.half);
  const __m256i mag = _mm256_packs_epi32(
      _mm256_cvttps_epi32(_mm256_add_ps(_mm256_mul_ps(_mm256_cvtepi32_ps(ms_lo), inv_lo), half)),
      _mm256_cvttps_epi32(_mm256_add_ps(_mm256_mul_ps(_mm256_cvtepi32_ps(ms_hi), inv_hi), half)));
  const __m256i is_zero = _mm256_cmpeq_epi16(m16, zero);
  const __m256i angle = _mm256_min_epi16(_mm256_max_epi16(nz, c.minus_pi),
                                         c.pi);
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(mag_out), _mm256_andnot_si256(is_zero, mag));
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(theta_out), _mm256_andnot_si256(is_zero, angle));
  return 16;
}

HWY_INLINE int cordic16Narrow(const int32_t* HWY_RESTRICT ix, const int32_t* HWY_RESTRICT iy,
                              int16_t* HWY_RESTRICT mag_out, int16_t* HWY_RESTRICT theta_out,
                              const Narrow16Constants& c) {
  const __m256i x16 = _mm256_permute4x64_epi64(
      _mm256_packs_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(ix)),
                         _mm256_loadu_si256(reinterpret_cast<const __m256i*>(ix + 8))), 0xD8);
  const __m256i y16 = _mm256_permute4x64_epi64(
      _mm256_packs_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(iy)),
                         _mm256_loadu_si256(reinterpret_cast<const __m256i*>(iy + 8))), 0xD8);
  return cordic16NarrowFrom16(x16, y16, mag_out, theta_out, c);
}
#endif

// int32 lanes in, int16 out (both fit: |magnitude| < 2^15 in the row domain, |angle| <= pi).
// The row's last partial vector goes through a zero-padded buffer, computed like the others.
void cordicRowImpl(const int32_t* HWY_RESTRICT ix_q13, const int32_t* HWY_RESTRICT iy_q13, int n,
                   int16_t* HWY_RESTRICT magnitude_q13, int16_t* HWY_RESTRICT theta_q13) {
  const hn::ScalableTag<int32_t> d;
  const hn::Rebind<int16_t, decltype(d)> d16;
  const int lanes = static_cast<int>(hn::Lanes(d));
  using V = hn::Vec<decltype(d)>;
  int i = 0;
#if RAVVEN_SSE2_KERNELS
  // Highway's x86 baseline is one lane wide, and its SSSE3 / SSE4 code is slower than the SSE2
  // kernel (kernels_sse2.h), which does the groups of 4 there.
  i = sse2::cordicRow(ix_q13, iy_q13, n, magnitude_q13, theta_q13, cordic_detail::lutSum());
#endif
#if HWY_TARGET == HWY_AVX2
  const Narrow16Constants narrow(cordic_detail::lutSum());
#endif
  for (; i + lanes <= n; i += lanes) {
#if HWY_TARGET == HWY_AVX2
    // 16 pixels on int16 lanes where they are all under 2^14, else one vector of int32 lanes.
    if (i + 16 <= n && cordic16Narrow(ix_q13 + i, iy_q13 + i, magnitude_q13 + i, theta_q13 + i, narrow) != 0) {
      i += 16 - lanes;
      continue;
    }
#endif
    V mag, angle;
    cordicLanes(d, hn::LoadU(d, ix_q13 + i), hn::LoadU(d, iy_q13 + i), &mag, &angle);
    hn::StoreU(hn::DemoteTo(d16, mag), d16, magnitude_q13 + i);
    hn::StoreU(hn::DemoteTo(d16, angle), d16, theta_q13 + i);
  }
  if (i < n) {
    HWY_ALIGN int32_t bx[64] = {}, by[64] = {};
    HWY_ALIGN int16_t bm[64], bt[64];
    const int rest = n - i;
    for (int k = 0; k < rest; ++k) {
      bx[k] = ix_q13[i + k];
      by[k] = iy_q13[i + k];
    }
    V mag, angle;
    cordicLanes(d, hn::Load(d, bx), hn::Load(d, by), &mag, &angle);
    hn::Store(hn::DemoteTo(d16, mag), d16, bm);
    hn::Store(hn::DemoteTo(d16, angle), d16, bt);
    for (int k = 0; k < rest; ++k) {
      magnitude_q13[i + k] = bm[k];
      theta_q13[i + k] = bt[k];
    }
  }
}

#if (HWY_TARGET == HWY_AVX2 || HWY_TARGET == HWY_AVX3)
// 16 pixels with |x|, |y| <= kCordicSmallMax from the model's table (cordicSmallTable): the
// indices (y + M) (2M + 1) + x + M fit uint16 (at most 65024), two gathers of 8, the low and high
// halves of each entry packed into the two rows.
HWY_INLINE void cordicLookup16(__m256i x16, __m256i y16, const uint32_t* table, int16_t* HWY_RESTRICT mag_out,
                               int16_t* HWY_RESTRICT theta_out) {
  constexpr int kSide = 2 * kCordicSmallMax + 1;
  const __m256i idx = _mm256_add_epi16(_mm256_add_epi16(_mm256_mullo_epi16(y16, _mm256_set1_epi16(kSide)), x16),
                                       _mm256_set1_epi16(static_cast<int16_t>(kCordicSmallMax * kSide + kCordicSmallMax)));
  const __m256i lo = _mm256_i32gather_epi32(reinterpret_cast<const int*>(table),
                                            _mm256_cvtepu16_epi32(_mm256_castsi256_si128(idx)), 4);
  const __m256i hi = _mm256_i32gather_epi32(reinterpret_cast<const int*>(table),
                                            _mm256_cvtepu16_epi32(_mm256_extracti128_si256(idx, 1)), 4);
  // packs works within 128-bit halves: (lo0 hi0 lo1 hi1) by 64-bit lanes, put in order after.
  const __m256i mag = _mm256_packs_epi32(_mm256_srai_epi32(_mm256_slli_epi32(lo, 16), 16),
                                         _mm256_srai_epi32(_mm256_slli_epi32(hi, 16), 16));
  const __m256i theta = _mm256_packs_epi32(_mm256_srai_epi32(lo, 16), _mm256_srai_epi32(hi, 16));
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(mag_out), _mm256_permute4x64_epi64(mag, 0xD8));
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(theta_out), _mm256_permute4x64_epi64(theta, 0xD8));
}
#endif

// cordicRow of the central differences of three smoothed rows, dx = mid[i + 1] - mid[i - 1] and
// dy = dn[i] - up[i], with no 32-bit row between them (gradient.cpp's difference row and the
// loads and packs of cordicRow's int16 form, about 1.8 M instructions a 752x480 frame on SSE2):
// the differences are taken saturated on int16 lanes, exact wherever they are under 2^15, and a
// group goes the int16 way only when every lane is under 2^14 (a saturated lane is not). Stops
// at the first group that is not; the last partial group is the one that ends at n. Returns how
// many leading pixels it did (0 on the targets without the table), the caller does the rest as
// before. AVX3 looks up as AVX2 does and rotates the other groups with Highway's int32 form on 16
// lanes (AVX2's int16 form was slower there: on a peer photo the gradient stage took 0.60 ms with
// the int32 form alone, 0.86 with the table and the int16 form, 0.65 with this).
int cordicDifferenceRowImpl(const int16_t* HWY_RESTRICT up, const int16_t* HWY_RESTRICT mid,
                            const int16_t* HWY_RESTRICT dn, int n, int16_t* HWY_RESTRICT magnitude_q13,
                            int16_t* HWY_RESTRICT theta_q13) {
  int i = 0;
#if RAVVEN_SSE2_KERNELS
  i = sse2::cordicDifferenceRow(up, mid, dn, n, magnitude_q13, theta_q13, cordic_detail::lutSum(), cordicSmallTable());
#elif (HWY_TARGET == HWY_AVX2 || HWY_TARGET == HWY_AVX3)
  const Narrow16Constants narrow(cordic_detail::lutSum());
  const uint32_t* small = cordicSmallTable();
  // One group of 16 at j: looked up when every lane is within the table, else the int16 form.
  auto group = [&](int j) {
    const __m256i x16 = _mm256_subs_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(mid + j + 1)),
                                          _mm256_loadu_si256(reinterpret_cast<const __m256i*>(mid + j - 1)));
    const __m256i y16 = _mm256_subs_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(dn + j)),
                                          _mm256_loadu_si256(reinterpret_cast<const __m256i*>(up + j)));
    const __m256i m16 = _mm256_max_epu16(_mm256_abs_epi16(x16), _mm256_abs_epi16(y16));
    if (_mm256_movemask_epi8(_mm256_cmpgt_epi16(_mm256_min_epu16(m16, narrow.two14),
                                                _mm256_set1_epi16(kCordicSmallMax))) == 0) {
      cordicLookup16(x16, y16, small, magnitude_q13 + j, theta_q13 + j);
      return 16;
    }
#if HWY_TARGET == HWY_AVX3
    // AVX3: Highway's int32 form on 16 lanes, faster there than the int16 one (the differences
    // are exact below 2^15, so their widening is; beyond the row domain the caller takes over).
    if (_mm256_movemask_epi8(_mm256_cmpgt_epi16(_mm256_min_epu16(m16, _mm256_set1_epi16(kCordicRowMaxAbs + 1)),
                                                _mm256_set1_epi16(kCordicRowMaxAbs))) != 0)
      return 0;
    const hn::ScalableTag<int32_t> d;
    const hn::Rebind<int16_t, decltype(d)> d16;
    static_assert(hn::MaxLanes(d) == 16, "one group of 16 a vector");
    hn::Vec<decltype(d)> mag, angle;
    cordicLanes(d, hn::Vec<decltype(d)>{_mm512_cvtepi16_epi32(x16)}, hn::Vec<decltype(d)>{_mm512_cvtepi16_epi32(y16)},
                &mag, &angle);
    hn::StoreU(hn::DemoteTo(d16, mag), d16, magnitude_q13 + j);
    hn::StoreU(hn::DemoteTo(d16, angle), d16, theta_q13 + j);
    return 16;
#else
    return cordic16NarrowFrom16(x16, y16, magnitude_q13 + j, theta_q13 + j, narrow);
#endif
  };
  for (; i + 16 <= n; i += 16)
    if (group(i) == 0) return i;
  if (i < n && n >= 16 && group(n - 16) != 0) i = n;  // the last partial group as the one ending at n
#else
  (void)up;
  (void)mid;
  (void)dn;
  (void)n;
  (void)magnitude_q13;
  (void)theta_q13;
#endif
  return i;
}

}  // namespace HWY_NAMESPACE
}  // namespace ravven_tag
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
#include "src/simd_dispatch.h"

namespace ravven_tag {

namespace {

// zsign (Fig. 5.14): the sign with zero counted as positive. In hardware the MSB selects between
// v and -v; here a conditional negate.
constexpr int32_t applyZsign(int32_t value, int32_t of) { return of < 0 ? -value : value; }

constexpr int floorLog2(uint32_t v) { return 31 - __builtin_clz(v); }

// Setup (Fig. 5.13), 10 iterations (Fig. 5.15) and data fixing (Fig. 5.16) on registers already
// scaled; returns x (before K) and the angle.
constexpr void rotate(int32_t x_in, int32_t y_in, int32_t* x_out, int32_t* angle_q13) {
  // Pre-rotation by -90 deg (y >= 0) or +90 deg (y < 0) brings the vector into the right half
  // plane, where the shift-add rotations converge; the first LUT step is taken with it.
  int32_t xo = applyZsign(y_in, y_in);   // iy * zsign(iy)
  int32_t yo = -applyZsign(x_in, y_in);  // ix * -zsign(iy)
  int32_t z = -applyZsign(kCordicLutQ13[1], y_in);
  z += -applyZsign(kCordicLutQ13[2], yo);
  for (int it = 3; it < 3 + kCordicIterations; ++it) {
    const int sh = it - 3;
    const int32_t x = xo + applyZsign(yo >> sh, yo);
    const int32_t y = yo - applyZsign(xo >> sh, yo);
    z += -applyZsign(kCordicLutQ13[it], y);
    xo = x;
    yo = y;
  }
  *x_out = xo;
  // Angle negated (Fig. 5.16). The last LUT step can overshoot +-pi by a few LSB: saturate.
  int32_t angle = -z;
  if (angle > kQ13Pi) angle = kQ13Pi;
  if (angle < -kQ13Pi) angle = -kQ13Pi;
  *angle_q13 = angle;
}

constexpr int32_t scaleByK(int32_t x) {
  return static_cast<int32_t>((static_cast<int64_t>(x) * kCordicGainQ17 + (1 << (kCordicGainFracBits - 1))) >>
                              kCordicGainFracBits);
}

// cordicAtan2's body, constexpr for the table of small inputs below.
constexpr CordicResult cordicModel(int32_t iy_q13, int32_t ix_q13) {
  if (ix_q13 == 0 && iy_q13 == 0) return {0, 0};  // special case (Fig. 5.12)
  // Outside the documented domain (|v| <= kCordicInputMaxAbs) inputs are clamped to +-2^29 so
  // that no input is undefined behaviour.
  constexpr int32_t kClamp = 1 << 29;
  if (ix_q13 > kClamp) ix_q13 = kClamp;
  if (ix_q13 < -kClamp) ix_q13 = -kClamp;
  if (iy_q13 > kClamp) iy_q13 = kClamp;
  if (iy_q13 < -kClamp) iy_q13 = -kClamp;
  const uint32_t ax = static_cast<uint32_t>(ix_q13 < 0 ? -ix_q13 : ix_q13);
  const uint32_t ay = static_cast<uint32_t>(iy_q13 < 0 ? -iy_q13 : iy_q13);
  const uint32_t m = ax > ay ? ax : ay;
  // Normalizing shift: top bit of max(|x|, |y|) to bit kCordicNormBits - 1. For inputs
  // <= kCordicInputMaxAbs (15 bits) the shift is >= 1; larger inputs (outside the documented
  // domain) are shifted right instead, so no input is undefined.
  const int shift = (kCordicNormBits - 1) - floorLog2(m);
  if (shift <= 0) {
    const int r = -shift;
    int32_t x = 0, angle = 0;
    rotate(ix_q13 >> r, iy_q13 >> r, &x, &angle);
    return {static_cast<int32_t>(static_cast<uint32_t>(scaleByK(x)) << r), angle};
  }
  const int32_t x_in = static_cast<int32_t>(static_cast<uint32_t>(ix_q13) << shift);
  const int32_t y_in = static_cast<int32_t>(static_cast<uint32_t>(iy_q13) << shift);
  int32_t x = 0, angle = 0;
  rotate(x_in, y_in, &x, &angle);
  const int32_t mag_scaled = scaleByK(x);
  const int32_t magnitude = (mag_scaled + (1 << (shift - 1))) >> shift;
  return {magnitude, angle};
}

// The model's values for |ix|, |iy| <= kCordicSmallMax, made by the compiler in parts of 16 rows
// (each part a constexpr evaluation of its own, under the compilers' default limits: clang allows
// 2^20 steps an evaluation, a part takes about 0.7 M), then combined into one table.
constexpr int kSmallSide = 2 * kCordicSmallMax + 1;
constexpr int kSmallPartRows = 16;
constexpr int kSmallParts = (kSmallSide + kSmallPartRows - 1) / kSmallPartRows;
struct SmallPart {
  uint32_t v[kSmallPartRows * kSmallSide];
};
constexpr SmallPart smallPart(int first_row) {
  SmallPart p{};
  for (int r = 0; r < kSmallPartRows && first_row + r < kSmallSide; ++r)
    for (int c = 0; c < kSmallSide; ++c) {
      const CordicResult m = cordicModel(first_row + r - kCordicSmallMax, c - kCordicSmallMax);
      p.v[r * kSmallSide + c] =
          static_cast<uint32_t>(static_cast<uint16_t>(m.magnitude_q13)) | (static_cast<uint32_t>(static_cast<uint16_t>(m.theta_q13)) << 16);
    }
  return p;
}
template <int P>
constexpr SmallPart kSmallPart = smallPart(P * kSmallPartRows);
struct SmallTable {
  uint32_t v[kSmallSide * kSmallSide];
};
template <std::size_t... P>
constexpr SmallTable smallTableOf(std::index_sequence<P...>) {
  SmallTable t{};
  const SmallPart* parts[] = {&kSmallPart<static_cast<int>(P)>...};
  constexpr int kPartSize = kSmallPartRows * kSmallSide;
  for (int i = 0; i < kSmallSide * kSmallSide; ++i) t.v[i] = parts[i / kPartSize]->v[i % kPartSize];
  return t;
}
alignas(64) constexpr SmallTable kSmallTable = smallTableOf(std::make_index_sequence<kSmallParts>{});

}  // namespace

CordicResult cordicAtan2(int32_t iy_q13, int32_t ix_q13) { return cordicModel(iy_q13, ix_q13); }

const uint32_t* cordicSmallTable() { return kSmallTable.v; }

RAVVEN_SIMD_EXPORT(cordicRowImpl);
RAVVEN_SIMD_EXPORT(cordicDifferenceRowImpl);

int cordicDifferenceRow(const int16_t* up, const int16_t* mid, const int16_t* dn, int n, int16_t* magnitude_q13,
                        int16_t* theta_q13) {
  return RAVVEN_SIMD_DISPATCH(cordicDifferenceRowImpl)(up, mid, dn, n, magnitude_q13, theta_q13);
}

void cordicRow(const int32_t* ix_q13, const int32_t* iy_q13, int n, int16_t* magnitude_q13, int16_t* theta_q13) {
  RAVVEN_SIMD_DISPATCH(cordicRowImpl)(ix_q13, iy_q13, n, magnitude_q13, theta_q13);
}

CordicResult cordicAtan2Unnormalized(int32_t iy_q13, int32_t ix_q13) {
  if (ix_q13 == 0 && iy_q13 == 0) return {0, 0};
  int32_t x = 0, angle = 0;
  rotate(ix_q13, iy_q13, &x, &angle);
  return {scaleByK(x), angle};
}

}  // namespace ravven_tag
#endif  // HWY_ONCE
