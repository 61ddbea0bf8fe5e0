// Stage 2 `gradient`: the fixed-point CORDIC atan2 of thesis Figs. 5.12-5.16 (see cordic.h for
// the one change, the normalizing shift, and why).
#include "ravven_tag/cordic.h"

#include "ravven_tag/fixed_point.h"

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
// Conditional left shift by k where mask is -1 (a blend, so it vectorizes without variable shifts).
inline int32_t shlIf(int32_t v, int k, int32_t mask) {
  return (v & ~mask) | (static_cast<int32_t>(static_cast<uint32_t>(v) << k) & mask);
}
}  // namespace

// Why this shape: cordicAtan2 is the readable specification; this is the same arithmetic without
// branches or variable shifts. The normalizing shift becomes a binary search of five conditional
// shifts (8, 4, 2, 1, 1); the K multiply (up to 35 bits) is split into two 32-bit products,
// floor((256A + B) / 2^17) = floor((A + floor(B / 256)) / 2^9), exact because x >= 0.
__attribute__((target_clones("avx2", "default")))
void cordicRow(const int32_t* __restrict ix_q13, const int32_t* __restrict iy_q13, int n,
               int16_t* __restrict magnitude_q13, int16_t* __restrict theta_q13) {
  for (int i = 0; i < n; ++i) {
    int32_t x = ix_q13[i];
    int32_t y = iy_q13[i];
    const int32_t ax = x < 0 ? -x : x;
    const int32_t ay = y < 0 ? -y : y;
    int32_t m = ax > ay ? ax : ay;
    int32_t s = 0;
    int32_t c = -static_cast<int32_t>(m < (1 << 7));
    m = shlIf(m, 8, c), x = shlIf(x, 8, c), y = shlIf(y, 8, c), s += 8 & c;
    c = -static_cast<int32_t>(m < (1 << 11));
    m = shlIf(m, 4, c), x = shlIf(x, 4, c), y = shlIf(y, 4, c), s += 4 & c;
    c = -static_cast<int32_t>(m < (1 << 13));
    m = shlIf(m, 2, c), x = shlIf(x, 2, c), y = shlIf(y, 2, c), s += 2 & c;
    c = -static_cast<int32_t>(m < (1 << 14));
    m = shlIf(m, 1, c), x = shlIf(x, 1, c), y = shlIf(y, 1, c), s += 1 & c;
    c = -static_cast<int32_t>(m < (1 << 15));
    x = shlIf(x, 1, c), y = shlIf(y, 1, c), s += 1 & c;
    const int32_t sy = y >> 31;
    int32_t xo = negIf(y, sy);
    int32_t yo = -negIf(x, sy);
    int32_t z = -negIf(kCordicLutQ13[1], sy);
    z -= negIf(kCordicLutQ13[2], yo >> 31);
#pragma GCC unroll 10
    for (int it = 3; it < 3 + kCordicIterations; ++it) {
      const int sh = it - 3;
      const int32_t so = yo >> 31;
      const int32_t xn = xo + negIf(yo >> sh, so);
      const int32_t yn = yo - negIf(xo >> sh, so);
      z -= negIf(kCordicLutQ13[it], yn >> 31);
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
    const bool zero = (ix_q13[i] == 0) & (iy_q13[i] == 0);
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
