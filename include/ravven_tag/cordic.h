// Stage 2 `gradient`, the CORDIC atan2 (thesis 2.3, Figs. 5.12-5.16, Table 5.7).
//
// Follows the thesis's four sections: special case (0,0) -> (0, 0); setup with the +-90 degree
// pre-rotation and the first angle step; 10 shift-add iterations; magnitude scaled by K, angle
// negated. One deliberate change, measured: the thesis feeds the Q13 gradient straight into the
// rotations. For small gradients the arithmetic right shifts then truncate everything to zero
// after a few iterations and the angle walks off (at (Ix, Iy) = (-2, 1) LSB the thesis datapath
// answers 1.74 rad for 2.68 rad, an error of 0.635 rad; the thesis only tested the unit circle and
// the diagonal). We first shift both inputs left by the same amount so that max(|Ix|, |Iy|) has
// its top bit at kCordicNormBits - 1 (a leading-zero count and a barrel shifter in hardware), run
// the rotations on kCordicRegisterBits-wide registers, and shift the magnitude back. The angle
// needs no correction (a common scale does not change it). The LUT and the angle stay Q13.
#pragma once

#include <cstdint>

namespace ravven_tag {

struct CordicResult {
  int32_t magnitude_q13;  // ~ sqrt(Ix^2 + Iy^2), Q13
  int32_t theta_q13;      // ~ atan2(Iy, Ix), Q13, in [-kQ13Pi, kQ13Pi]
};

// Inputs are Q13 with |ix|, |iy| <= kCordicInputMaxAbs. Pure function, bit-exact model.
CordicResult cordicAtan2(int32_t iy_q13, int32_t ix_q13);

// The same function over a row, bit-identical to cordicAtan2 for |ix|, |iy| <= kCordicRowMaxAbs
// (so that the magnitude fits int16; test_cordic checks every pair of the gradient domain on every
// SIMD target): explicit SIMD (Highway on SSSE3 .. AVX-512 and NEON, SSE2 by hand; simd.h). On
// SSE2, SSSE3, SSE4 and AVX2 the rows whose inputs are under 2^14 run on int16 lanes
// (src/kernels_sse2.h, cordic8Narrow, says why that is exact).
// Undefined results outside that domain.
void cordicRow(const int32_t* ix_q13, const int32_t* iy_q13, int n, int16_t* magnitude_q13,
               int16_t* theta_q13);

// cordicRow of the central differences of three int16 rows, dx = mid[i + 1] - mid[i - 1] and
// dy = dn[i] - up[i] (mid[-1] and mid[n] are read), with no 32-bit rows in between: where the
// int16 form runs (SSE2, SSSE3, SSE4, AVX2 and AVX3, which runs AVX2's), the leading groups whose differences are all under
// 2^14 (the row's last group is the one that ends at n); it stops at the first other group. Returns how many leading pixels it did (0 on the
// other targets); the caller does the rest of the row. Bit-identical to cordicAtan2 of the
// differences.
int cordicDifferenceRow(const int16_t* up, const int16_t* mid, const int16_t* dn, int n, int16_t* magnitude_q13,
                        int16_t* theta_q13);
// The model's results (cordicAtan2) for |ix|, |iy| <= kCordicSmallMax, computed by the compiler:
// entry (iy + M) (2M + 1) + ix + M holds the magnitude in its low 16 bits and the angle in its
// high 16 (M = kCordicSmallMax). cordicDifferenceRow looks up groups whose differences are all
// that small (on the bench's noisy synthetic frames 75-98% of the groups of 8) instead of
// rotating them: one load a pixel instead of about 35 instructions.
constexpr int kCordicSmallMax = 127;
const uint32_t* cordicSmallTable();
// The thesis's datapath without the normalizing shift (for the comparison in the tests and the
// README only; not used by the pipeline).
CordicResult cordicAtan2Unnormalized(int32_t iy_q13, int32_t ix_q13);

}  // namespace ravven_tag
