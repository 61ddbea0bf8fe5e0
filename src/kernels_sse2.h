// Hand-written SSE2 row kernels for the x86-64 baseline: Highway's target there (HWY_SCALAR).
//
// Why by hand: Highway 1.0.3 (Debian 12) has no SSE2 target; its x86 targets start at SSSE3, and
// below that it falls back to HWY_SCALAR (one lane a vector; HWY_EMU128 is disabled for GCC
// before 12.3). So a CPU without SSSE3, and the x86-64 baseline build (-march=x86-64
// -DHWY_COMPILE_ONLY_STATIC), would run cordicRow and thresholdRow one pixel at a time: GCC does
// not vectorize them for SSE2 (per-lane variable shifts, unsigned 16-bit compares). These two are
// the front end's heaviest kernels; the others vectorize from their plain loops. Same arithmetic
// as the plain forms (cordic.cpp, binarize.cpp), same bits: SSE2 is guaranteed on x86-64, and the
// kernel tests run these as the "SSE2" target. Included by those files only, inside the
// HWY_SCALAR copy of the kernels on x86-64.
#pragma once

#include <emmintrin.h>

#include <cstdint>

#include "ravven_tag/fixed_point.h"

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
// 2^e as a float, for 0 <= e + 127 < 255 (the exponent field).
inline __m128 pow2(__m128i e) { return _mm_castsi128_ps(_mm_slli_epi32(_mm_add_epi32(e, _mm_set1_epi32(127)), 23)); }

// cordicRow's arithmetic (cordic.cpp) on 4 lanes. The per-lane shifts are float products by a
// power of two, exact here: x << s has |x| << s < 2^16 in the row domain (|x|, |y| <= 16384, s =
// 15 - floor(log2 max(|x|, |y|))), and (mag + half) >> s has mag + half < 2^24 and >= 0, so the
// product is exact and truncation is the floor.
inline void cordic4(__m128i x_in, __m128i y_in, __m128i* mag_out, __m128i* angle_out, int32_t lut_sum) {
  const __m128i zero = _mm_setzero_si128();
  const __m128i m = max32(abs32(x_in), abs32(y_in));
  const __m128i exponent = _mm_srli_epi32(_mm_castps_si128(_mm_cvtepi32_ps(_mm_or_si128(m, _mm_set1_epi32(1)))), 23);
  const __m128i s = max32(_mm_sub_epi32(_mm_set1_epi32(kCordicNormBits - 1 + 127), exponent), zero);
  const __m128 scale = pow2(s);
  const __m128i x = _mm_cvttps_epi32(_mm_mul_ps(_mm_cvtepi32_ps(x_in), scale));
  const __m128i y = _mm_cvttps_epi32(_mm_mul_ps(_mm_cvtepi32_ps(y_in), scale));
  const __m128i sy = _mm_srai_epi32(y, 31);
  __m128i xo = abs32(y);
  __m128i yo = _mm_sub_epi32(zero, _mm_sub_epi32(_mm_xor_si128(x, sy), sy));
  const __m128i l1 = _mm_set1_epi32(kCordicLutQ13[1]);
  __m128i z = _mm_sub_epi32(_mm_sub_epi32(zero, _mm_sub_epi32(_mm_xor_si128(l1, sy), sy)), _mm_set1_epi32(lut_sum));
  z = _mm_add_epi32(z, _mm_and_si128(_mm_srai_epi32(yo, 31), _mm_set1_epi32(2 * kCordicLutQ13[2])));
#pragma GCC unroll 10
  for (int it = 3; it < 3 + kCordicIterations; ++it) {
    const int sh = it - 3;
    const __m128i xn = _mm_add_epi32(xo, abs32(_mm_srai_epi32(yo, sh)));
    const __m128i so = _mm_srai_epi32(yo, 31);
    const __m128i yn = _mm_sub_epi32(yo, _mm_sub_epi32(_mm_xor_si128(_mm_srai_epi32(xo, sh), so), so));
    z = _mm_add_epi32(z, _mm_and_si128(_mm_srai_epi32(yn, 31), _mm_set1_epi32(2 * kCordicLutQ13[it])));
    xo = xn;
    yo = yn;
  }
  const __m128i angle = min32(max32(_mm_sub_epi32(zero, z), _mm_set1_epi32(-kQ13Pi)), _mm_set1_epi32(kQ13Pi));
  const __m128i gain = _mm_set1_epi32(kCordicGainQ17);
  const __m128i a = mulPositive32(_mm_srli_epi32(xo, 8), gain);
  const __m128i b = _mm_add_epi32(mulPositive32(_mm_and_si128(xo, _mm_set1_epi32(255)), gain),
                                  _mm_set1_epi32(1 << (kCordicGainFracBits - 1)));
  const __m128i mag_scaled = _mm_srai_epi32(_mm_add_epi32(a, _mm_srli_epi32(b, 8)), kCordicGainFracBits - 8);
  // (1 << s) >> 1 = trunc(2^s / 2); then (mag_scaled + half) >> s = trunc((mag_scaled + half) * 2^-s).
  const __m128i half = _mm_cvttps_epi32(_mm_mul_ps(scale, _mm_set1_ps(0.5f)));
  const __m128 inv = pow2(_mm_sub_epi32(zero, s));
  const __m128i mag = _mm_cvttps_epi32(_mm_mul_ps(_mm_cvtepi32_ps(_mm_add_epi32(mag_scaled, half)), inv));
  const __m128i nonzero = _mm_xor_si128(_mm_cmpeq_epi32(m, zero), _mm_set1_epi32(-1));
  *mag_out = _mm_and_si128(mag, nonzero);
  *angle_out = _mm_and_si128(angle, nonzero);
}

// Whole groups of 4; returns how many pixels it did (the caller does the rest).
inline int cordicRow(const int32_t* ix, const int32_t* iy, int n, int16_t* mag, int16_t* theta, int32_t lut_sum) {
  int i = 0;
  for (; i + 4 <= n; i += 4) {
    __m128i m, a;
    cordic4(_mm_loadu_si128(reinterpret_cast<const __m128i*>(ix + i)),
            _mm_loadu_si128(reinterpret_cast<const __m128i*>(iy + i)), &m, &a, lut_sum);
    _mm_storel_epi64(reinterpret_cast<__m128i*>(mag + i), _mm_packs_epi32(m, m));
    _mm_storel_epi64(reinterpret_cast<__m128i*>(theta + i), _mm_packs_epi32(a, a));
  }
  return i;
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
    __m128i tc = _mm_setzero_si128();
    if (kCodes)
      tc = _mm_min_epi16(_mm_max_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(th + x)),
                                       _mm_set1_epi16(static_cast<int16_t>(-kQ13Pi))),
                         _mm_set1_epi16(static_cast<int16_t>(kQ13Pi)));
    for (int d = 0; d < 4; ++d) {
      const __m128i kv = _mm_loadu_si128(reinterpret_cast<const __m128i*>(k[d] + x));
      const __m128i lov = kStride ? _mm_loadu_si128(reinterpret_cast<const __m128i*>(lo[d] + x)) : lo_v[d];
      const __m128i set = _mm_or_si128(gtU16(kv, hi_v[d]), _mm_and_si128(gtU16(kv, lov), gate_m));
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
