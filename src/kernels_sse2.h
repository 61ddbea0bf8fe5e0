// Hand-written SSE2 row kernels for the x86-64 baseline: Highway's target there (HWY_SCALAR).
//
// Why by hand: Highway 1.0.3 (Debian 12) has no SSE2 target; its x86 targets start at SSSE3, and
// below that it falls back to HWY_SCALAR (one lane a vector; HWY_EMU128 is disabled for GCC
// before 12.3). So a CPU without SSSE3, and the x86-64 baseline build (-march=x86-64
// -DHWY_COMPILE_ONLY_STATIC), would run cordicRow and thresholdRow one pixel at a time: GCC does
// not vectorize them for SSE2 (per-lane variable shifts, unsigned 16-bit compares). These two are
// the front end's heaviest kernels; the others vectorize from their plain loops, and a few of
// those are written here too where GCC's SSE2 code was poor (the difference and vertical Gaussian
// rows, the Kirsch row sums). Same arithmetic as the plain forms (cordic.cpp, binarize.cpp,
// gradient.cpp, preprocess.cpp, kirsch.cpp), same bits: SSE2 is guaranteed on x86-64, and the
// kernel tests run these as the "SSE2" target. Included by those files only, inside the
// HWY_SCALAR copy of the kernels on x86-64 (and the SSSE3 / SSE4 copies, RAVVEN_SSE2_KERNELS).
#pragma once

#include <emmintrin.h>

#include <cstdint>

#include "ravven_tag/cordic.h"
#include "ravven_tag/fixed_point.h"

// Where the kernels of this file run: the x86-64 baseline (Highway's HWY_SCALAR there), and also
// Highway's SSSE3 and SSE4 targets, whose 128-bit code for these kernels is slower than this
// (SSSE3 has no 32-bit multiply, min / max or per-lane shift, SSE4 no per-lane shift: callgrind,
// built-in scene, front end 54.2 M instructions a frame on SSSE3 and 45.2 M on SSE4 against
// 43.6 M on SSE2 before they used these). Evaluated in each target's copy of a kernel file.
#define RAVVEN_SSE2_KERNELS \
  (HWY_ARCH_X86_64 && (HWY_TARGET == HWY_SCALAR || HWY_TARGET == HWY_SSSE3 || HWY_TARGET == HWY_SSE4))

namespace ravven_tag {
namespace sse2 {

// SSE2 lacks pabsd, pmaxsd / pminsd, pmulld and per-lane shifts: the exact replacements.
inline __m128i abs32(__m128i v) {
  const __m128i s = _mm_srai_epi32(v, 31);
  return _mm_sub_epi32(_mm_xor_si128(v, s), s);
}
inline __m128i max32(__m128i a, __m128i b) {
  const __m128i b_gt = _mm_cmpgt_epi32(b, a);
  return _mm_xor_si128(a, _mm_and_si128(_mm_xor_si128(a, b), b_gt));
}
inline __m128i min32(__m128i a, __m128i b) {
  const __m128i a_gt = _mm_cmpgt_epi32(a, b);
  return _mm_xor_si128(a, _mm_and_si128(_mm_xor_si128(a, b), a_gt));
}
// a * b for 0 <= a, b and a * b < 2^32 (two pmuludq on the even and odd lanes).
inline __m128i mulPositive32(__m128i a, __m128i b) {
  const __m128i even = _mm_mul_epu32(a, b);
  const __m128i odd = _mm_mul_epu32(_mm_srli_epi64(a, 32), _mm_srli_epi64(b, 32));
  return _mm_unpacklo_epi32(_mm_shuffle_epi32(even, 0x08), _mm_shuffle_epi32(odd, 0x08));
}

// cordicRow's arithmetic (cordic.cpp) on 4 lanes, shaped for SSE2's two-operand instructions
// (about 270 instructions a group of 4 before, 190 now). Identities used, each exact:
//  * the normalizing shift from float(max(|x|, |y|)) = max(|float x|, |float y|) (conversion
//    exact below 2^24), and 2^s, 2^-s written into a float's exponent field from m's: with E
//    that field, s + 127 = 269 - E and 127 - s = E - 15 (a floor of 1.0 gives m = 0 its s = 15);
//  * the per-lane shifts x << s as float products by 2^s, exact: |x| << s < 2^16 in the row
//    domain (|x|, |y| <= 16384), truncation is the floor;
//  * |y >> k| = ((y >> k) ^ sy) - sy with sy the sign mask of y (the shift keeps the sign), so one
//    sign mask per iteration serves both updates and the next angle step;
//  * (mag + (1 << s >> 1)) >> s = trunc(mag * 2^-s + 0.5) for mag >= 0: mag * 2^-s has s fraction
//    bits and under 17 - s integer bits, so the sum is exact in a float; at s = 0 the half is 0
//    in both (mag is an integer);
//  * the angle clamp and the zero case after the 16-bit pack (packssdw saturates, and the clamp to
//    +-pi after it is the clamp before it), magnitude and angle in one register.
// The setup and the first kIters iterations on 4 int32 lanes: xo, yo, the sign mask so of yo,
// nz, the lanes whose input is not (0, 0) and 2^-s for the back shift.
template <int kIters>
inline void cordicHead4(__m128i x_in, __m128i y_in, int32_t lut_sum, __m128i* xo_out, __m128i* yo_out,
                        __m128i* so_out, __m128i* nz_out, __m128i* nonzero_out, __m128* inv_out) {
  const __m128 fx = _mm_cvtepi32_ps(x_in);
  const __m128 fy = _mm_cvtepi32_ps(y_in);
  const __m128 abs_mask = _mm_castsi128_ps(_mm_set1_epi32(0x7FFFFFFF));
  const __m128 fm = _mm_max_ps(_mm_and_ps(fx, abs_mask), _mm_and_ps(fy, abs_mask));
  *nonzero_out = _mm_castps_si128(_mm_cmpneq_ps(fm, _mm_setzero_ps()));
  const __m128i e = _mm_and_si128(_mm_castps_si128(_mm_max_ps(fm, _mm_set1_ps(1.0f))), _mm_set1_epi32(0x7F800000));
  const __m128 scale = _mm_castsi128_ps(_mm_sub_epi32(_mm_set1_epi32(static_cast<int32_t>((kCordicNormBits - 1u + 2u * 127u) << 23)), e));
  *inv_out = _mm_castsi128_ps(_mm_sub_epi32(e, _mm_set1_epi32((kCordicNormBits - 1) << 23)));
  const __m128i x = _mm_cvttps_epi32(_mm_mul_ps(fx, scale));
  const __m128i y = _mm_cvttps_epi32(_mm_mul_ps(fy, scale));
  // Setup (pre-rotation by -+90 degrees): xo = |y|, yo = -negIf(x, sy), and the negated angle
  // nz = -z with the sum of the LUT steps folded into its start.
  const __m128i sy = _mm_srai_epi32(y, 31);
  __m128i xo = _mm_sub_epi32(_mm_xor_si128(y, sy), sy);
  __m128i yo = _mm_sub_epi32(sy, _mm_xor_si128(x, sy));
  __m128i nz = _mm_sub_epi32(_mm_set1_epi32(kCordicLutQ13[1] + lut_sum),
                             _mm_and_si128(sy, _mm_set1_epi32(2 * kCordicLutQ13[1])));
  __m128i so = _mm_srai_epi32(yo, 31);
  nz = _mm_sub_epi32(nz, _mm_and_si128(so, _mm_set1_epi32(2 * kCordicLutQ13[2])));
#pragma GCC unroll 10
  for (int it = 3; it < 3 + kIters; ++it) {
    const int sh = it - 3;
    const __m128i xn = _mm_sub_epi32(_mm_add_epi32(xo, _mm_xor_si128(_mm_srai_epi32(yo, sh), so)), so);
    const __m128i yn = _mm_sub_epi32(_mm_add_epi32(yo, so), _mm_xor_si128(_mm_srai_epi32(xo, sh), so));
    so = _mm_srai_epi32(yn, 31);
    nz = _mm_sub_epi32(nz, _mm_and_si128(so, _mm_set1_epi32(2 * kCordicLutQ13[it])));
    xo = xn;
    yo = yn;
  }
  *xo_out = xo;
  *yo_out = yo;
  *so_out = so;
  *nz_out = nz;
}

// The magnitude from the last xo (int32 lanes): K, then the back shift by s.
inline __m128i cordicMagnitude4(__m128i xo, __m128 inv) {
  // K: xo >= 0 and xo * K < 2^36, split as floor((256 A + B) / 2^17) = floor((A + floor(B / 256)) / 2^9).
  const __m128i gain = _mm_set1_epi32(kCordicGainQ17);
  const __m128i a = mulPositive32(_mm_srli_epi32(xo, 8), gain);
  const __m128i b = _mm_add_epi32(mulPositive32(_mm_and_si128(xo, _mm_set1_epi32(255)), gain),
                                  _mm_set1_epi32(1 << (kCordicGainFracBits - 1)));
  const __m128i mag_scaled = _mm_srai_epi32(_mm_add_epi32(a, _mm_srli_epi32(b, 8)), kCordicGainFracBits - 8);
  return _mm_cvttps_epi32(_mm_add_ps(_mm_mul_ps(_mm_cvtepi32_ps(mag_scaled), inv), _mm_set1_ps(0.5f)));
}

inline void cordic4(__m128i x_in, __m128i y_in, __m128i* mag_angle_out, int32_t lut_sum) {
  __m128i xo, yo, so, nz, nonzero;
  __m128 inv;
  cordicHead4<kCordicIterations>(x_in, y_in, lut_sum, &xo, &yo, &so, &nz, &nonzero, &inv);
  const __m128i mag = cordicMagnitude4(xo, inv);
  const __m128i both = _mm_packs_epi32(mag, nz);  // magnitude in the low 4 lanes, -z in the high 4
  const __m128i lo = _mm_set_epi16(-kQ13Pi, -kQ13Pi, -kQ13Pi, -kQ13Pi, INT16_MIN, INT16_MIN, INT16_MIN, INT16_MIN);
  const __m128i hi = _mm_set_epi16(kQ13Pi, kQ13Pi, kQ13Pi, kQ13Pi, INT16_MAX, INT16_MAX, INT16_MAX, INT16_MAX);
  *mag_angle_out = _mm_and_si128(_mm_min_epi16(_mm_max_epi16(both, lo), hi), _mm_packs_epi32(nonzero, nonzero));
}

// Iterations from which y and the angle run on 16-bit lanes (cordic8), and the split of x there.
constexpr int kCordicWideIterations = 3;
constexpr int kCordicXSplitBits = 3;

// 8 pixels: the setup and the first kCordicWideIterations iterations on two groups of 4 int32
// lanes, the other 7 on 8 int16 lanes. Exact, by these bounds (every pair of the row domain,
// |x|, |y| <= 16384, checked by test_cordic's Cordic.RowKernelIterationRanges):
//  * after 3 iterations |yo| <= 32766 and it only shrinks after (|yo| <= 15822 after 4): yo fits
//    int16 from then on; the angle nz stays in [-27141, 27141] (its start, L1 + the LUT sum, less
//    at most twice that), and every wrapped int16 sum lands on the exact value;
//  * xo >= 0 grows to at most 152615, 18 bits: it is kept as xo = 8 H + xl, H = xo >> 3 of the
//    wide phase (<= 18430) and xl = its low 3 bits plus the |yo >> sh| added since (each under
//    32766 >> 3; the sum stays under 5500), so xo >> sh = (H + (xl >> 3)) >> (sh - 3) for sh >= 3
//    (nested floor divisions), the final xo = 8 H + xl for the magnitude in 32 bits;
//  * the angle clamp and the zero case as in cordic4.
inline void cordic8(const int32_t* ix, const int32_t* iy, int16_t* mag_out, int16_t* theta_out, int32_t lut_sum) {
  static_assert(kCordicIterations == 10 && kCordicNormBits == 16, "the int16 bounds are for these registers");
  __m128i xa, ya, sa, nza, nonzero_a, xb, yb, sb, nzb, nonzero_b;
  __m128 inv_a, inv_b;
  cordicHead4<kCordicWideIterations>(_mm_loadu_si128(reinterpret_cast<const __m128i*>(ix)),
                                     _mm_loadu_si128(reinterpret_cast<const __m128i*>(iy)), lut_sum, &xa, &ya, &sa,
                                     &nza, &nonzero_a, &inv_a);
  cordicHead4<kCordicWideIterations>(_mm_loadu_si128(reinterpret_cast<const __m128i*>(ix + 4)),
                                     _mm_loadu_si128(reinterpret_cast<const __m128i*>(iy + 4)), lut_sum, &xb, &yb, &sb,
                                     &nzb, &nonzero_b, &inv_b);
  const __m128i low_mask = _mm_set1_epi32((1 << kCordicXSplitBits) - 1);
  const __m128i h = _mm_packs_epi32(_mm_srli_epi32(xa, kCordicXSplitBits), _mm_srli_epi32(xb, kCordicXSplitBits));
  __m128i xl = _mm_packs_epi32(_mm_and_si128(xa, low_mask), _mm_and_si128(xb, low_mask));
  __m128i yo = _mm_packs_epi32(ya, yb);
  __m128i so = _mm_packs_epi32(sa, sb);
  __m128i nz = _mm_packs_epi32(nza, nzb);
#pragma GCC unroll 10
  for (int it = 3 + kCordicWideIterations; it < 3 + kCordicIterations; ++it) {
    const int sh = it - 3;
    __m128i xs = _mm_add_epi16(h, _mm_srli_epi16(xl, kCordicXSplitBits));  // xo >> 3
    if (sh > kCordicXSplitBits) xs = _mm_srli_epi16(xs, sh - kCordicXSplitBits);
    xl = _mm_sub_epi16(_mm_add_epi16(xl, _mm_xor_si128(_mm_srai_epi16(yo, sh), so)), so);
    const __m128i yn = _mm_sub_epi16(_mm_add_epi16(yo, so), _mm_xor_si128(xs, so));
    so = _mm_srai_epi16(yn, 15);
    nz = _mm_sub_epi16(nz, _mm_and_si128(so, _mm_set1_epi16(static_cast<int16_t>(2 * kCordicLutQ13[it]))));
    yo = yn;
  }
  const __m128i zero = _mm_setzero_si128();
  const __m128i xo_a = _mm_add_epi32(_mm_slli_epi32(_mm_unpacklo_epi16(h, zero), kCordicXSplitBits),
                                     _mm_unpacklo_epi16(xl, zero));
  const __m128i xo_b = _mm_add_epi32(_mm_slli_epi32(_mm_unpackhi_epi16(h, zero), kCordicXSplitBits),
                                     _mm_unpackhi_epi16(xl, zero));
  const __m128i nonzero = _mm_packs_epi32(nonzero_a, nonzero_b);
  const __m128i mag = _mm_packs_epi32(cordicMagnitude4(xo_a, inv_a), cordicMagnitude4(xo_b, inv_b));
  const __m128i angle = _mm_min_epi16(_mm_max_epi16(nz, _mm_set1_epi16(static_cast<int16_t>(-kQ13Pi))),
                                      _mm_set1_epi16(static_cast<int16_t>(kQ13Pi)));
  _mm_storeu_si128(reinterpret_cast<__m128i*>(mag_out), _mm_and_si128(mag, nonzero));
  _mm_storeu_si128(reinterpret_cast<__m128i*>(theta_out), _mm_and_si128(angle, nonzero));
}

// The K multiply on 8 int16 lanes of xo = 8 H + xl (H, xl >= 0, xo < 2^18): floor((xo K + 2^16) /
// 2^17) in two int32 halves. With q = xo >> 8 and r = xo & 255 as before, each product by K =
// 14060 + 2 * 32767 is one pmaddwd of the lane pair (v, 2 v) against (14060, 32767) (every factor
// fits int16: q <= 596, r <= 255).
inline void cordicScaleK8(__m128i h, __m128i xl, __m128i* lo, __m128i* hi) {
  static_assert(kCordicGainQ17 == 14060 + 2 * 32767, "pmaddwd split derived for this gain");
  const __m128i q = _mm_srli_epi16(_mm_add_epi16(h, _mm_srli_epi16(xl, 3)), 5);  // ((8H + xl) >> 3) >> 5
  const __m128i r = _mm_and_si128(_mm_add_epi16(_mm_slli_epi16(h, 3), xl), _mm_set1_epi16(255));  // low bits, wrapped
  const __m128i k = _mm_set1_epi32(14060 | (32767 << 16));
  const __m128i q2 = _mm_add_epi16(q, q);
  const __m128i r2 = _mm_add_epi16(r, r);
  const __m128i round = _mm_set1_epi32(1 << (kCordicGainFracBits - 1));
  const __m128i a_lo = _mm_madd_epi16(_mm_unpacklo_epi16(q, q2), k);
  const __m128i a_hi = _mm_madd_epi16(_mm_unpackhi_epi16(q, q2), k);
  const __m128i b_lo = _mm_add_epi32(_mm_madd_epi16(_mm_unpacklo_epi16(r, r2), k), round);
  const __m128i b_hi = _mm_add_epi32(_mm_madd_epi16(_mm_unpackhi_epi16(r, r2), k), round);
  *lo = _mm_srai_epi32(_mm_add_epi32(a_lo, _mm_srli_epi32(b_lo, 8)), kCordicGainFracBits - 8);
  *hi = _mm_srai_epi32(_mm_add_epi32(a_hi, _mm_srli_epi32(b_hi, 8)), kCordicGainFracBits - 8);
}

// 8 pixels with max(|x|, |y|) < 2^14 each, all on int16 lanes (cordicRow checks the bound and
// gives other groups to cordic8). Then the normalizing shift s is at least 2: the normalized
// inputs are 4 A, 4 B with |A|, |B| <= 16383, A = x 2^(s-2) (one pmullw by 2^(s-2), from the float
// exponent of m as in cordicHead4). The registers are carried as u = v / 2 through the first two
// iterations, exact because the values are even there (the pre-rotated ones are multiples of 4;
// after iteration 0, x and y are sums of them; after iteration 1, x1 / 2 and y1 / 2 are even):
//  * pre-rotation: xo_u = 2 |B|, yo_u = -+2 A (<= 32766);
//  * iteration 0: x1_u = xo_u + |yo_u| <= 65532 (unsigned from here on), y1_u = yo_u - sgn xo_u;
//  * iteration 1: x2_u = x1_u + |y1_u >> 1|, y2_u = y1_u - sgn (x1_u >> 1), |y2_u| <= 32766
//    (the bounds of cordic8 on v = 2 u: |y| <= 65532 after 1 and 2 iterations);
//  * iteration 2: |y2 >> 2| = |y2_u >> 1| = d, x3 = 2 x2_u + d is kept as 8 H + xl with
//    H = x2_u >> 2 and xl = 2 (x2_u & 3) + d (xl need not be below 8: xl <= 16389, plus the later
//    |y >> sh| under 5500); y3 = 2 y2_u - sgn (x2_u >> 1), exact as a wrapped int16 sum because
//    |y3| <= 32766; then iterations 3..9 as in cordic8;
//  * the K multiply as cordicScaleK8, the back shift by s as in cordic4.
inline void cordic8Narrow(__m128i x16, __m128i y16, __m128i m16, int16_t* mag_out, int16_t* theta_out,
                          int32_t lut_sum) {
  const __m128i zero = _mm_setzero_si128();
  // float(m) exponent field E = 127 + floor(log2 m); 2^(s-2) = 2^(13 - floor(log2 m)) has the field
  // 267 - E, and 2^-s the field E - 15 (for m = 0 both are garbage, and the lane is zeroed).
  const __m128i e_lo = _mm_and_si128(_mm_castps_si128(_mm_cvtepi32_ps(_mm_unpacklo_epi16(m16, zero))), _mm_set1_epi32(0x7F800000));
  const __m128i e_hi = _mm_and_si128(_mm_castps_si128(_mm_cvtepi32_ps(_mm_unpackhi_epi16(m16, zero))), _mm_set1_epi32(0x7F800000));
  const __m128i p_bits = _mm_set1_epi32(static_cast<int32_t>((kCordicNormBits - 3u + 2u * 127u) << 23));
  const __m128i p = _mm_packs_epi32(_mm_cvttps_epi32(_mm_castsi128_ps(_mm_sub_epi32(p_bits, e_lo))),
                                    _mm_cvttps_epi32(_mm_castsi128_ps(_mm_sub_epi32(p_bits, e_hi))));
  const __m128 inv_lo = _mm_castsi128_ps(_mm_sub_epi32(e_lo, _mm_set1_epi32((kCordicNormBits - 1) << 23)));
  const __m128 inv_hi = _mm_castsi128_ps(_mm_sub_epi32(e_hi, _mm_set1_epi32((kCordicNormBits - 1) << 23)));
  const __m128i a = _mm_mullo_epi16(x16, p);
  const __m128i b = _mm_mullo_epi16(y16, p);
  // Setup: pre-rotation and the first LUT step (nz = -z as in cordicHead4).
  const __m128i sy = _mm_srai_epi16(b, 15);
  const __m128i xo = _mm_sub_epi16(_mm_xor_si128(_mm_add_epi16(b, b), sy), sy);
  __m128i yo = _mm_sub_epi16(sy, _mm_xor_si128(_mm_add_epi16(a, a), sy));
  __m128i nz = _mm_sub_epi16(_mm_set1_epi16(static_cast<int16_t>(kCordicLutQ13[1] + lut_sum)),
                             _mm_and_si128(sy, _mm_set1_epi16(static_cast<int16_t>(2 * kCordicLutQ13[1]))));
  __m128i so = _mm_srai_epi16(yo, 15);
  nz = _mm_sub_epi16(nz, _mm_and_si128(so, _mm_set1_epi16(static_cast<int16_t>(2 * kCordicLutQ13[2]))));
  // Iteration 0 (it = 3).
  const __m128i x1 = _mm_sub_epi16(_mm_add_epi16(xo, _mm_xor_si128(yo, so)), so);
  __m128i yn = _mm_sub_epi16(_mm_add_epi16(yo, so), _mm_xor_si128(xo, so));
  so = _mm_srai_epi16(yn, 15);
  nz = _mm_sub_epi16(nz, _mm_and_si128(so, _mm_set1_epi16(static_cast<int16_t>(2 * kCordicLutQ13[3]))));
  yo = yn;
  // Iteration 1 (it = 4): x1_u unsigned.
  const __m128i x2 = _mm_sub_epi16(_mm_add_epi16(x1, _mm_xor_si128(_mm_srai_epi16(yo, 1), so)), so);
  yn = _mm_sub_epi16(_mm_add_epi16(yo, so), _mm_xor_si128(_mm_srli_epi16(x1, 1), so));
  so = _mm_srai_epi16(yn, 15);
  nz = _mm_sub_epi16(nz, _mm_and_si128(so, _mm_set1_epi16(static_cast<int16_t>(2 * kCordicLutQ13[4]))));
  yo = yn;
  // Iteration 2 (it = 5): from here on true units, x as 8 H + xl.
  const __m128i d = _mm_sub_epi16(_mm_xor_si128(_mm_srai_epi16(yo, 1), so), so);
  const __m128i h = _mm_srli_epi16(x2, 2);
  const __m128i x2_low = _mm_and_si128(x2, _mm_set1_epi16(3));
  __m128i xl = _mm_add_epi16(_mm_add_epi16(x2_low, x2_low), d);
  yn = _mm_sub_epi16(_mm_add_epi16(_mm_add_epi16(yo, yo), so), _mm_xor_si128(_mm_srli_epi16(x2, 1), so));
  so = _mm_srai_epi16(yn, 15);
  nz = _mm_sub_epi16(nz, _mm_and_si128(so, _mm_set1_epi16(static_cast<int16_t>(2 * kCordicLutQ13[5]))));
  yo = yn;
#pragma GCC unroll 10
  for (int it = 3 + kCordicWideIterations; it < 3 + kCordicIterations; ++it) {
    const int sh = it - 3;
    __m128i xs = _mm_add_epi16(h, _mm_srli_epi16(xl, kCordicXSplitBits));  // xo >> 3
    if (sh > kCordicXSplitBits) xs = _mm_srli_epi16(xs, sh - kCordicXSplitBits);
    xl = _mm_sub_epi16(_mm_add_epi16(xl, _mm_xor_si128(_mm_srai_epi16(yo, sh), so)), so);
    yn = _mm_sub_epi16(_mm_add_epi16(yo, so), _mm_xor_si128(xs, so));
    so = _mm_srai_epi16(yn, 15);
    nz = _mm_sub_epi16(nz, _mm_and_si128(so, _mm_set1_epi16(static_cast<int16_t>(2 * kCordicLutQ13[it]))));
    yo = yn;
  }
  __m128i ms_lo, ms_hi;
  cordicScaleK8(h, xl, &ms_lo, &ms_hi);
  const __m128i mag = _mm_packs_epi32(
      _mm_cvttps_epi32(_mm_add_ps(_mm_mul_ps(_mm_cvtepi32_ps(ms_lo), inv_lo), _mm_set1_ps(0.5f))),
      _mm_cvttps_epi32(_mm_add_ps(_mm_mul_ps(_mm_cvtepi32_ps(ms_hi), inv_hi), _mm_set1_ps(0.5f))));
  const __m128i is_zero = _mm_cmpeq_epi16(m16, zero);
  const __m128i angle = _mm_min_epi16(_mm_max_epi16(nz, _mm_set1_epi16(static_cast<int16_t>(-kQ13Pi))),
                                      _mm_set1_epi16(static_cast<int16_t>(kQ13Pi)));
  _mm_storeu_si128(reinterpret_cast<__m128i*>(mag_out), _mm_andnot_si128(is_zero, mag));
  _mm_storeu_si128(reinterpret_cast<__m128i*>(theta_out), _mm_andnot_si128(is_zero, angle));
}

// Groups of 8, then of 4; returns how many pixels it did (the caller does the rest).
inline int cordicRow(const int32_t* ix, const int32_t* iy, int n, int16_t* mag, int16_t* theta, int32_t lut_sum) {
  int i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m128i x16 = _mm_packs_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(ix + i)),
                                        _mm_loadu_si128(reinterpret_cast<const __m128i*>(ix + i + 4)));
    const __m128i y16 = _mm_packs_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(iy + i)),
                                        _mm_loadu_si128(reinterpret_cast<const __m128i*>(iy + i + 4)));
    const __m128i zero = _mm_setzero_si128();
    // max(|x|, |y|), saturated at 32767 (packssdw, then -32768 as 32767): every lane under 2^14
    // takes the int16 form.
    const __m128i m16 = _mm_max_epi16(_mm_max_epi16(x16, _mm_subs_epi16(zero, x16)),
                                      _mm_max_epi16(y16, _mm_subs_epi16(zero, y16)));
    if (_mm_movemask_epi8(_mm_cmpgt_epi16(m16, _mm_set1_epi16((1 << 14) - 1))) == 0)
      cordic8Narrow(x16, y16, m16, mag + i, theta + i, lut_sum);
    else
      cordic8(ix + i, iy + i, mag + i, theta + i, lut_sum);
  }
  for (; i + 4 <= n; i += 4) {
    __m128i ma;
    cordic4(_mm_loadu_si128(reinterpret_cast<const __m128i*>(ix + i)),
            _mm_loadu_si128(reinterpret_cast<const __m128i*>(iy + i)), &ma, lut_sum);
    _mm_storel_epi64(reinterpret_cast<__m128i*>(mag + i), ma);
    _mm_storeh_pi(reinterpret_cast<__m64*>(theta + i), _mm_castsi128_ps(ma));
  }
  return i;
}

// cordicDifferenceRowImpl (cordic.cpp) on 8 lanes: the central differences of three int16 rows
// (dx = mid[i + 1] - mid[i - 1], dy = dn[i] - up[i]) taken saturated, the exact value wherever it is
// under 2^15 in magnitude, so a group whose lanes are all under 2^14 (max(|dx|, |dy|) from the
// saturated values as in cordicRow: a saturated lane is 32767) is the group cordicRow would give
// to cordic8Narrow with the same x16, y16; a group whose lanes are all within the model's table
// (max(|dx|, |dy|) <= kCordicSmallMax) is looked up there instead. Stops at the first group with a
// lane at 2^14 or more; returns how many leading pixels it did (the whole row when every group,
// the last one ending at n, is such).
inline int cordicDifferenceRow(const int16_t* up, const int16_t* mid, const int16_t* dn, int n, int16_t* mag,
                               int16_t* theta, int32_t lut_sum, const uint32_t* small) {
  const __m128i zero = _mm_setzero_si128();
  const __m128i limit = _mm_set1_epi16((1 << 14) - 1);
  const __m128i small_limit = _mm_set1_epi16(kCordicSmallMax);
  constexpr int kSide = 2 * kCordicSmallMax + 1;
  // One group of 8 at j; false when a lane is at 2^14 or beyond.
  auto group = [&](int j) {
    const __m128i x16 = _mm_subs_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(mid + j + 1)),
                                       _mm_loadu_si128(reinterpret_cast<const __m128i*>(mid + j - 1)));
    const __m128i y16 = _mm_subs_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(dn + j)),
                                       _mm_loadu_si128(reinterpret_cast<const __m128i*>(up + j)));
    const __m128i m16 = _mm_max_epi16(_mm_max_epi16(x16, _mm_subs_epi16(zero, x16)),
                                      _mm_max_epi16(y16, _mm_subs_epi16(zero, y16)));
    if (_mm_movemask_epi8(_mm_cmpgt_epi16(m16, small_limit)) == 0) {
      // Every lane within the model's table (cordicSmallTable): the index (y + M) (2M + 1) + x + M
      // fits uint16 (at most 65024); each entry holds the magnitude and the angle.
      alignas(16) uint16_t idx[8];
      _mm_store_si128(reinterpret_cast<__m128i*>(idx),
                      _mm_add_epi16(_mm_add_epi16(_mm_mullo_epi16(y16, _mm_set1_epi16(kSide)), x16),
                                    _mm_set1_epi16(static_cast<int16_t>(kCordicSmallMax * kSide + kCordicSmallMax))));
      for (int k = 0; k < 8; ++k) {
        const uint32_t v = small[idx[k]];
        mag[j + k] = static_cast<int16_t>(v & 0xFFFFu);
        theta[j + k] = static_cast<int16_t>(v >> 16);
      }
      return true;
    }
    if (_mm_movemask_epi8(_mm_cmpgt_epi16(m16, limit)) != 0) return false;
    cordic8Narrow(x16, y16, m16, mag + j, theta + j, lut_sum);
    return true;
  };
  int i = 0;
  for (; i + 8 <= n; i += 8)
    if (!group(i)) return i;
  // The row's last partial group as the group that ends at n: the pixels it shares with the one
  // before are written again with the same values.
  if (i < n && n >= 8 && group(n - 8)) i = n;
  return i;
}

// kirschRowImpl (kirsch.cpp) on 8 lanes with the four planes' row sums of kirschRowSumsImpl taken
// on the way (kirschRowSummedImpl), so the planes are not read again for the frame statistics.
// The responses as kirschCell / kirschMagnitude: A sums and T of the unpacked bytes, |8A - 3T|
// <= 3825 (exact on int16 lanes). The sums: the responses added on int16 lanes for 8 groups at
// most (8 * 3825 < 2^15), then into int32 lanes by pmaddwd against 1; the squares by pmaddwd into
// uint32 lanes; both folded into the 64-bit sums every 64 groups (a lane then holds at most
// 64 * 2 * 3825^2 < 2^32). The row's last partial group is the group that ends at n, its lanes
// before the first pixel not yet done left out of the sums. Pixels 1..n of the row; returns the
// first pixel it did not do (n + 1 but for rows under 8 pixels).
inline int kirschRowSummed(const uint8_t* a, const uint8_t* b, const uint8_t* c, int n, uint16_t* const* o,
                           uint64_t* sum, uint64_t* sumsq) {
  const __m128i zero = _mm_setzero_si128();
  const __m128i ones = _mm_set1_epi16(1);
  alignas(16) static constexpr int16_t kKeepFrom[16] = {0, 0, 0, 0, 0, 0, 0, 0, -1, -1, -1, -1, -1, -1, -1, -1};
  auto bytes = [zero](const uint8_t* p) {
    return _mm_unpacklo_epi8(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p)), zero);
  };
  auto fold = [](__m128i v) {
    alignas(16) uint32_t l[4];
    _mm_store_si128(reinterpret_cast<__m128i*>(l), v);
    return static_cast<uint64_t>(l[0]) + l[1] + l[2] + l[3];
  };
  __m128i s16[4] = {zero, zero, zero, zero}, s1[4] = {zero, zero, zero, zero}, s2[4] = {zero, zero, zero, zero};
  // The responses of pixels x..x + 7 into the planes, and those of the lanes `keep` into the sums.
  auto group = [&](int x, __m128i keep) {
    const __m128i al = bytes(a + x - 1), am = bytes(a + x), ar = bytes(a + x + 1);
    const __m128i bl = bytes(b + x - 1), br = bytes(b + x + 1);
    const __m128i cl = bytes(c + x - 1), cm = bytes(c + x), cr = bytes(c + x + 1);
    const __m128i p = _mm_add_epi16(al, am);
    const __m128i q = _mm_add_epi16(bl, cl);
    __m128i A[4];
    A[0] = _mm_add_epi16(p, ar);   // N
    A[1] = _mm_add_epi16(p, bl);   // NW
    A[2] = _mm_add_epi16(al, q);   // W
    A[3] = _mm_add_epi16(q, cm);   // SW
    const __m128i t = _mm_add_epi16(_mm_add_epi16(A[0], A[3]), _mm_add_epi16(br, cr));  // the eight neighbours
    const __m128i t3 = _mm_add_epi16(_mm_add_epi16(t, t), t);
    for (int d = 0; d < 4; ++d) {
      const __m128i v = _mm_sub_epi16(_mm_slli_epi16(A[d], 3), t3);
      const __m128i m = _mm_max_epi16(v, _mm_sub_epi16(zero, v));
      _mm_storeu_si128(reinterpret_cast<__m128i*>(o[d] + x), m);
      const __m128i mk = _mm_and_si128(m, keep);
      s16[d] = _mm_add_epi16(s16[d], mk);
      s2[d] = _mm_add_epi32(s2[d], _mm_madd_epi16(mk, mk));
    }
  };
  auto flush16 = [&]() {
    for (int d = 0; d < 4; ++d) {
      s1[d] = _mm_add_epi32(s1[d], _mm_madd_epi16(s16[d], ones));
      s16[d] = zero;
    }
  };
  auto flush64 = [&]() {
    flush16();
    for (int d = 0; d < 4; ++d) {
      sum[d] += fold(s1[d]);
      sumsq[d] += fold(s2[d]);
      s1[d] = s2[d] = zero;
    }
  };
  const __m128i all = _mm_set1_epi16(-1);
  int x = 1, groups = 0;
  for (; x + 8 <= n + 1; x += 8) {
    group(x, all);
    ++groups;
    if (groups % 8 == 0) flush16();  // at most 7 groups and the last one unflushed
    if (groups % 64 == 0) flush64();
  }
  if (x <= n && n >= 8) {
    group(n + 1 - 8, _mm_loadu_si128(reinterpret_cast<const __m128i*>(kKeepFrom + (n + 1 - x))));
    x = n + 1;
  }
  flush64();
  return x;
}

// kirschRowSumsImpl's block sums (kirsch.cpp) on 8 lanes: the sum and the sum of squares of a row
// of responses, each pmaddwd (v against 1, v against v) into int32 lanes, folded into the 64-bit
// sums every 64 groups (a lane then holds at most 64 * 2 * 4095^2 < 2^32 as unsigned). Exact for
// values under 4096; *or_bits, the OR of every value, tells the caller when one is larger and the
// row is to be redone in 64 bits. Whole groups of 8; returns how many pixels it did.
inline int rowSums(const uint16_t* r, int n, uint64_t* sum, uint64_t* sumsq, uint32_t* or_bits) {
  const __m128i ones = _mm_set1_epi16(1);
  __m128i orv = _mm_setzero_si128();
  uint64_t s1 = 0, s2 = 0;
  int x = 0;
  while (x + 8 <= n) {
    const int end = n - x > 8 * 64 ? x + 8 * 64 : n;
    __m128i a1 = _mm_setzero_si128(), a2 = _mm_setzero_si128();
    for (; x + 8 <= end; x += 8) {
      const __m128i v = _mm_loadu_si128(reinterpret_cast<const __m128i*>(r + x));
      orv = _mm_or_si128(orv, v);
      a1 = _mm_add_epi32(a1, _mm_madd_epi16(v, ones));
      a2 = _mm_add_epi32(a2, _mm_madd_epi16(v, v));
    }
    alignas(16) uint32_t l1[4], l2[4];
    _mm_store_si128(reinterpret_cast<__m128i*>(l1), a1);
    _mm_store_si128(reinterpret_cast<__m128i*>(l2), a2);
    s1 += static_cast<uint64_t>(l1[0]) + l1[1] + l1[2] + l1[3];
    s2 += static_cast<uint64_t>(l2[0]) + l2[1] + l2[2] + l2[3];
  }
  orv = _mm_or_si128(orv, _mm_srli_si128(orv, 8));
  orv = _mm_or_si128(orv, _mm_srli_si128(orv, 4));
  orv = _mm_or_si128(orv, _mm_srli_si128(orv, 2));
  *or_bits = static_cast<uint32_t>(_mm_cvtsi128_si32(orv)) & 0xFFFFu;
  *sum = s1;
  *sumsq = s2;
  return x;
}

// The largest int16 lane (SSE2 has pmaxsw; the halves folded onto the low lane).
inline int32_t maxLane16(__m128i m) {
  m = _mm_max_epi16(m, _mm_srli_si128(m, 8));
  m = _mm_max_epi16(m, _mm_srli_si128(m, 4));
  m = _mm_max_epi16(m, _mm_srli_si128(m, 2));
  return static_cast<int16_t>(_mm_cvtsi128_si32(m) & 0xFFFF);
}

// differenceRowImpl / differenceRowStoreImpl (gradient.cpp) on 8 lanes: the central differences in
// 16 bits, sign-extended to the 32-bit rows, and max(|dx|, |dy|) from the saturating differences
// (exact below 32767; 32767 when a difference is 32767 or more, and only then may the wrapped
// 16-bit one differ from the true one: the caller redoes such a row with its plain loop). Whole
// groups of 8; returns how many pixels it did, their maximum in *max_abs.
template <bool kStore>
inline int differenceRow(const int16_t* up, const int16_t* mid, const int16_t* dn, int n, int32_t* dx_row,
                         int32_t* dy_row, int16_t* gx, int16_t* gy, int32_t* max_abs) {
  const __m128i zero = _mm_setzero_si128();
  __m128i mx = zero;
  int x = 0;
  for (; x + 8 <= n; x += 8) {
    const __m128i r = _mm_loadu_si128(reinterpret_cast<const __m128i*>(mid + x + 1));
    const __m128i l = _mm_loadu_si128(reinterpret_cast<const __m128i*>(mid + x - 1));
    const __m128i u = _mm_loadu_si128(reinterpret_cast<const __m128i*>(up + x));
    const __m128i d = _mm_loadu_si128(reinterpret_cast<const __m128i*>(dn + x));
    const __m128i dx = _mm_sub_epi16(r, l);
    const __m128i dy = _mm_sub_epi16(d, u);
    if (kStore) {
      _mm_storeu_si128(reinterpret_cast<__m128i*>(gx + x), dx);
      _mm_storeu_si128(reinterpret_cast<__m128i*>(gy + x), dy);
    }
    _mm_storeu_si128(reinterpret_cast<__m128i*>(dx_row + x), _mm_srai_epi32(_mm_unpacklo_epi16(dx, dx), 16));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(dx_row + x + 4), _mm_srai_epi32(_mm_unpackhi_epi16(dx, dx), 16));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(dy_row + x), _mm_srai_epi32(_mm_unpacklo_epi16(dy, dy), 16));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(dy_row + x + 4), _mm_srai_epi32(_mm_unpackhi_epi16(dy, dy), 16));
    const __m128i sx = _mm_subs_epi16(r, l);
    const __m128i sy = _mm_subs_epi16(d, u);
    const __m128i ax = _mm_max_epi16(sx, _mm_subs_epi16(zero, sx));
    const __m128i ay = _mm_max_epi16(sy, _mm_subs_epi16(zero, sy));
    mx = _mm_max_epi16(mx, _mm_max_epi16(ax, ay));
  }
  *max_abs = maxLane16(mx);
  return x;
}

// gaussVRowImpl (preprocess.cpp) on 8 lanes: the same 32-bit form, the tap products as shifts and
// adds (SSE2 has no 32-bit multiply: 231 v = 33 (8v - v), 562 v = 33 (16v + v) + v), the two
// terms added in 32 bits and packed once (every output <= 8192, so the saturating pack is exact).
// Whole groups of 8; returns how many pixels it did.
inline __m128i gaussV4(__m128i up, __m128i mid, __m128i dn) {
  static_assert(kGaussTapOuterQ12 == 4 * 231 && kGaussTapCenterQ12 == 4 * 562, "shift-add form derived for these taps");
  const __m128i o = _mm_add_epi32(up, dn);
  const __m128i o7 = _mm_sub_epi32(_mm_slli_epi32(o, 3), o);
  const __m128i c17 = _mm_add_epi32(_mm_slli_epi32(mid, 4), mid);
  const __m128i t = _mm_add_epi32(o7, c17);
  const __m128i sum = _mm_add_epi32(_mm_add_epi32(t, _mm_slli_epi32(t, 5)), mid);  // 231 (up + dn) + 562 mid
  const __m128i low = _mm_add_epi32(_mm_slli_epi32(_mm_and_si128(sum, _mm_set1_epi32(0x7FFF)), 8),
                                    _mm_add_epi32(_mm_set1_epi32(1 << 22), sum));
  const __m128i fraction = _mm_srai_epi32(_mm_add_epi32(low, _mm_srai_epi32(sum, 8)), 23);
  return _mm_add_epi32(_mm_srai_epi32(sum, 15), fraction);
}
inline int gaussVRow(const int32_t* up, const int32_t* mid, const int32_t* dn, int w, int16_t* out) {
  int x = 0;
  for (; x + 8 <= w; x += 8) {
    const __m128i a = gaussV4(_mm_loadu_si128(reinterpret_cast<const __m128i*>(up + x)),
                              _mm_loadu_si128(reinterpret_cast<const __m128i*>(mid + x)),
                              _mm_loadu_si128(reinterpret_cast<const __m128i*>(dn + x)));
    const __m128i b = gaussV4(_mm_loadu_si128(reinterpret_cast<const __m128i*>(up + x + 4)),
                              _mm_loadu_si128(reinterpret_cast<const __m128i*>(mid + x + 4)),
                              _mm_loadu_si128(reinterpret_cast<const __m128i*>(dn + x + 4)));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out + x), _mm_packs_epi32(a, b));
  }
  return x;
}

// Unsigned 16-bit a > b (SSE2 compares signed): flip the sign bits.
inline __m128i gtU16(__m128i a, __m128i b) {
  const __m128i bias = _mm_set1_epi16(static_cast<int16_t>(0x8000));
  return _mm_cmpgt_epi16(_mm_xor_si128(a, bias), _mm_xor_si128(b, bias));
}
// Unsigned 16-bit min (SSE2 lacks pminuw): a - max(a - b, 0).
inline __m128i minU16(__m128i a, __m128i b) { return _mm_sub_epi16(a, _mm_subs_epu16(a, b)); }

// thresholdPixels (binarize.cpp) on 8 lanes; whole groups of 8, returns how many pixels it did.
// lo[d]: one per pixel when kStride is 1, else lo[d][0] for the row; side, gate, split as
// CodeParams.
template <int kStride, bool kCodes>
inline int thresholdRow(const uint16_t* const* k, const int16_t* m, const int16_t* th, int n,
                        const uint16_t* const* lo, const uint16_t* hi, int16_t t_mag, const int16_t* side,
                        uint16_t gate, uint16_t split, uint8_t* const* out) {
  __m128i lo_v[4], hi_v[4], side_v[4];
  for (int d = 0; d < 4; ++d) {
    lo_v[d] = _mm_set1_epi16(static_cast<int16_t>(lo[d][0]));
    hi_v[d] = _mm_set1_epi16(static_cast<int16_t>(hi[d]));
    side_v[d] = _mm_set1_epi16(side[d]);
  }
  const __m128i t_mag_v = _mm_set1_epi16(t_mag);
  const __m128i one = _mm_set1_epi16(1);
  const __m128i split_v = _mm_set1_epi16(static_cast<int16_t>(split));
  const __m128i gate_v = _mm_set1_epi16(static_cast<int16_t>(gate));
  int x = 0;
  for (; x + 8 <= n; x += 8) {
    const __m128i gate_m = _mm_cmpgt_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(m + x)), t_mag_v);
    __m128i sets[4];
    __m128i any = _mm_setzero_si128();
    for (int d = 0; d < 4; ++d) {
      const __m128i kv = _mm_loadu_si128(reinterpret_cast<const __m128i*>(k[d] + x));
      const __m128i lov = kStride ? _mm_loadu_si128(reinterpret_cast<const __m128i*>(lo[d] + x)) : lo_v[d];
      sets[d] = _mm_or_si128(gtU16(kv, hi_v[d]), _mm_and_si128(gtU16(kv, lov), gate_m));
      any = _mm_or_si128(any, sets[d]);
    }
    if (kCodes && _mm_movemask_epi8(any) == 0) {
      // No pixel of the group passes in any plane: the codes would multiply zeros (exact skip).
      for (int d = 0; d < 4; ++d) _mm_storel_epi64(reinterpret_cast<__m128i*>(out[d] + x), _mm_setzero_si128());
      continue;
    }
    __m128i tc = _mm_setzero_si128();
    if (kCodes)
      tc = _mm_min_epi16(_mm_max_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(th + x)),
                                       _mm_set1_epi16(static_cast<int16_t>(-kQ13Pi))),
                         _mm_set1_epi16(static_cast<int16_t>(kQ13Pi)));
    for (int d = 0; d < 4; ++d) {
      const __m128i set = sets[d];
      __m128i value = one;
      if (kCodes) {
        const __m128i u = _mm_sub_epi16(_mm_max_epi16(tc, side_v[d]), _mm_min_epi16(tc, side_v[d]));
        const __m128i wrapped = _mm_sub_epi16(_mm_set1_epi16(static_cast<int16_t>(2 * kQ13Pi)), u);
        const __m128i a = minU16(u, wrapped);  // <= pi: signed from here on
        const __m128i folded = _mm_sub_epi16(_mm_set1_epi16(static_cast<int16_t>(kQ13Pi)), a);
        const __m128i error = _mm_min_epi16(a, folded);
        const __m128i away = _mm_and_si128(_mm_cmpgt_epi16(a, _mm_set1_epi16(static_cast<int16_t>(kQ13HalfPi))), split_v);
        value = _mm_andnot_si128(_mm_cmpgt_epi16(error, gate_v), _mm_add_epi16(value, away));
      }
      const __m128i o = _mm_and_si128(set, value);
      _mm_storel_epi64(reinterpret_cast<__m128i*>(out[d] + x), _mm_packus_epi16(o, o));
    }
  }
  return x;
}

}  // namespace sse2
}  // namespace ravven_tag
