// Stage 2 `gradient`: the fixed-point CORDIC atan2 of thesis Figs. 5.12-5.16 (see cordic.h for
// the one change, the normalizing shift, and why).
#include "ravven_tag/cordic.h"

#include "ravven_tag/fixed_point.h"
#include "ravven_tag/simd.h"

#include <cstring>

namespace ravven_tag {

namespace {

// zsign (Fig. 5.14): the sign with zero counted as positive. In hardware the MSB selects between
// v and -v; here a conditional negate.
inline int32_t applyZsign(int32_t value, int32_t of) { return of < 0 ? -value : value; }

inline int floorLog2(uint32_t v) { return 31 - __builtin_clz(v); }

// Setup (Fig. 5.13), 10 iterations (Fig. 5.15) and data fixing (Fig. 5.16) on registers already
// scaled; returns x (before K) and the angle.
inline void rotate(int32_t x_in, int32_t y_in, int32_t* x_out, int32_t* angle_q13) {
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

inline int32_t scaleByK(int32_t x) {
  return static_cast<int32_t>((static_cast<int64_t>(x) * kCordicGainQ17 + (1 << (kCordicGainFracBits - 1))) >>
                              kCordicGainFracBits);
}

}  // namespace

CordicResult cordicAtan2(int32_t iy_q13, int32_t ix_q13) {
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

namespace {
inline int32_t negIf(int32_t v, int32_t mask) { return (v ^ mask) - mask; }  // mask 0 or -1
inline int32_t abs32(int32_t v) { return v < 0 ? -v : v; }

// Sum of the LUT steps of the setup and the 10 iterations (for the z update below).
constexpr int32_t lutSum() {
  int32_t sum = 0;
  for (int it = 2; it < 3 + kCordicIterations; ++it) sum += kCordicLutQ13[it];
  return sum;
}
}  // namespace

// Why this shape: cordicAtan2 is the readable specification; this is the same arithmetic without
// branches, in a form that vectorizes (AVX2 and NEON have per-lane variable shifts; the x86
// baseline clone stays scalar, as it always was). Identities used, each exact:
//  * the normalizing shift s = 15 - floor(log2 m), m = max(|x|, |y|) <= 16384, read from the
//    exponent of float(m) (exact below 2^24); m = 0 is given s = 15 (its output is forced to 0);
//  * x + negIf(y >> k, sign y) = x + |y >> k| (an arithmetic shift keeps the sign);
//  * z - negIf(L, sign y) = z - L + (y < 0 ? 2L : 0), with the sum of the L folded into z's start;
//  * the K multiply (up to 35 bits) is split into two 32-bit products,
//    floor((256A + B) / 2^17) = floor((A + floor(B / 256)) / 2^9), exact because x >= 0.
RAVVEN_SIMD_CLONES
void cordicRow(const int32_t* __restrict ix_q13, const int32_t* __restrict iy_q13, int n,
               int16_t* __restrict magnitude_q13, int16_t* __restrict theta_q13) {
  for (int i = 0; i < n; ++i) {
    const int32_t x_in = ix_q13[i];
    const int32_t y_in = iy_q13[i];
    const int32_t m = abs32(x_in) > abs32(y_in) ? abs32(x_in) : abs32(y_in);
    const float mf = static_cast<float>(m | 1);
    uint32_t bits;
    std::memcpy(&bits, &mf, sizeof(bits));
    int32_t s = (kCordicNormBits - 1 + 127) - static_cast<int32_t>(bits >> 23);
    s = s < 0 ? 0 : s;  // only outside the row domain (m >= 2^16): no negative shift counts
    const int32_t x = static_cast<int32_t>(static_cast<uint32_t>(x_in) << s);
    const int32_t y = static_cast<int32_t>(static_cast<uint32_t>(y_in) << s);
    const int32_t sy = y >> 31;
    int32_t xo = abs32(y);
    int32_t yo = -negIf(x, sy);
    int32_t z = -negIf(kCordicLutQ13[1], sy) - lutSum();
    z += (yo >> 31) & (2 * kCordicLutQ13[2]);
#pragma GCC unroll 10
    for (int it = 3; it < 3 + kCordicIterations; ++it) {
      const int sh = it - 3;
      const int32_t xn = xo + abs32(yo >> sh);
      const int32_t so = yo >> 31;
      const int32_t yn = yo - negIf(xo >> sh, so);
      z += (yn >> 31) & (2 * kCordicLutQ13[it]);
      xo = xn;
      yo = yn;
    }
    int32_t angle = -z;
    angle = angle > kQ13Pi ? kQ13Pi : angle;
    angle = angle < -kQ13Pi ? -kQ13Pi : angle;
    const int32_t a = (xo >> 8) * kCordicGainQ17;
    const int32_t b = (xo & 255) * kCordicGainQ17 + (1 << (kCordicGainFracBits - 1));
    const int32_t mag_scaled = (a + (b >> 8)) >> (kCordicGainFracBits - 8);
    const int32_t mag = (mag_scaled + ((1 << s) >> 1)) >> s;
    const bool zero = m == 0;
    magnitude_q13[i] = static_cast<int16_t>(zero ? 0 : mag);
    theta_q13[i] = static_cast<int16_t>(zero ? 0 : angle);
  }
}

CordicResult cordicAtan2Unnormalized(int32_t iy_q13, int32_t ix_q13) {
  if (ix_q13 == 0 && iy_q13 == 0) return {0, 0};
  int32_t x = 0, angle = 0;
  rotate(ix_q13, iy_q13, &x, &angle);
  return {scaleByK(x), angle};
}

}  // namespace ravven_tag
