// Every fixed-point format of the integer front end (stages 1-5), in one place.
//
// The front end is specified as integer arithmetic so that the CPU model, the FPGA and any RTL
// agree bit for bit (docs/design.md "Front end"). Names carry their format:
// `_q13` is signed Q16.13 (16-bit word, 13 fractional bits, range [-4, 4)), `_q8` an unsigned
// value with 8 fractional bits, `_q4` 4 fractional bits.
#pragma once

#include <cstdint>

namespace ravven_tag {

// ---- Q16.13: smoothed image, gradient, magnitude, angle (thesis 5.3) -------------------------
constexpr int kQ13FracBits = 13;
constexpr int32_t kQ13One = 1 << kQ13FracBits;  // 8192 == 1.0
constexpr int32_t kQ13Pi = 25736;               // round(pi * 8192)
constexpr int32_t kQ13HalfPi = 12868;           // round(pi / 2 * 8192)
inline double q13ToDouble(int32_t v) { return v / static_cast<double>(kQ13One); }

// ---- Stage 1: grayscale ------------------------------------------------------------------------
// Shift-add mode (thesis eq. 4.2): gray = (R >> 2) + (G >> 1) + (B >> 3), gain 0.875.
// BT.601 mode: gray = (77 R + 150 G + 29 B + 128) >> 8 (weights 0.299/0.587/0.114 in Q8, sum 256).
constexpr int kBt601R = 77;
constexpr int kBt601G = 150;
constexpr int kBt601B = 29;

// ---- Stage 1: normalize + Gaussian (thesis Fig. 4.8, sigma 0.8) -------------------------------
// Separable 3-tap kernel 0.2256 / 0.5488 / 0.2256 in Q12; the taps sum to exactly 4096 (1.0), so
// the fixed-point kernel has no gain (the thesis's Q-format taps summed above 1).
constexpr int kGaussTapFracBits = 12;
constexpr int32_t kGaussTapOuterQ12 = 924;    // round(0.2256 * 4096)
constexpr int32_t kGaussTapCenterQ12 = 2248;  // 4096 - 2 * 924 (0.5488 * 4096 = 2247.9)
// Both passes leave the sum in units of gray / 2^24; normalization to [0, 1] and the conversion to
// Q13 is one multiply and one rounding shift: smoothed_q13 = (sum * kGaussNormMul + 2^(s-1)) >> s
// with s = kGaussNormShift, kGaussNormMul = round(2^s * 8192 / (255 * 2^24)). Rounded once.
constexpr int kGaussNormShift = 36;
constexpr int64_t kGaussNormMul = 131586;  // round(2^36 * 8192 / (255 * 2^24)) = round(2^25 / 255)

// ---- Stage 2: gradient + CORDIC (thesis 2.3, Figs. 5.12-5.16) ----------------------------------
// Ix = S(x+1, y) - S(x-1, y), Iy = S(x, y+1) - S(x, y-1), S in Q13 [0, 1] so Ix, Iy in [-1, 1].
// The CORDIC takes (Ix, Iy) in Q13 and returns magnitude (Q13, [0, sqrt 2]) and angle (Q13,
// [-pi, pi]). Internals (see cordic.h for why):
//  * a normalizing left shift (leading-zero count + barrel shifter) brings max(|Ix|, |Iy|) into
//    [2^(kCordicNormBits-1), 2^kCordicNormBits) before the rotations, undone on the magnitude;
//  * x/y registers are kCordicRegisterBits wide (signed), enough for the sqrt(2) * 1.647 growth;
//  * the angle accumulator and the LUT of atan(2^-i) are Q13, as in the thesis.
constexpr int kCordicIterations = 10;     // shift-add iterations after the setup stage (Fig. 5.15)
constexpr int kCordicNormBits = 16;
constexpr int kCordicRegisterBits = 19;
constexpr int kCordicInputMaxAbs = 32767;  // |Ix|, |Iy| accepted (the pipeline produces <= 8192)
constexpr int kCordicRowMaxAbs = 16384;    // domain of the int16-output row kernel
// CORDIC gain of the 10 rotations performed, K(9) = prod 1/sqrt(1 + 2^-2i), i = 0..9 =
// 0.6072533211 (the thesis quotes the limit 0.6072529350, 6e-7 lower), in Q17.
constexpr int kCordicGainFracBits = 17;
constexpr int32_t kCordicGainQ17 = 79594;  // round(K(9) * 131072), an 18-bit constant
// LUT indexed as the thesis's cordicLut(1..12): [1] = pi/2 (pre-rotation), [k] = atan(2^-(k-2)).
constexpr int32_t kCordicLutQ13[13] = {0,    12868, 6434, 3798, 2007, 1019, 511,
                                       256,  128,   64,   32,   16,   8};

// ---- Stage 3: Kirsch (thesis 4.3.4.1, Fig. 4.12) ----------------------------------------------
// |response| of the 5/-3 masks on the 8-bit gray image: 0 .. 3825. The byte in the Table 7.1 word
// is response >> kKirschByteShift (0 .. 239).
constexpr int32_t kKirschMax = 3825;
constexpr int kKirschByteShift = 4;

// ---- Stage 4: binarize (thesis 4.3.4.2) -------------------------------------------------------
// Statistics per direction over the frame's interior: mean and standard deviation of the Kirsch
// response in Q4 (1/16 of a Kirsch unit). Threshold multipliers k_lo, k_hi in Q8. Threshold
// (Q4) = mean_q4 + ((k_q8 * sigma_q4 + 128) >> 8); a pixel passes when (K << 4) > threshold.
constexpr int kStatFracBits = 4;
constexpr int kSigmaMulFracBits = 8;

// ---- Stage 5: segmenter / segment stream ------------------------------------------------------
constexpr int kSegmentCapacity = 2048;  // segments per direction per frame (11-bit addresses)
constexpr int kLabelCapacity = 2048;    // simultaneously open labels per direction
constexpr int kCoordBits = 11;          // x, y of the segment stream
constexpr int kTheta11Bits = 11;        // angle in the segment stream: pi == 1024 (wraps to -1024)

// Q13 angle in [-pi, pi] -> 11-bit two's-complement code with 1024 steps per pi, rounded to
// nearest; +pi wraps to -1024 (the same direction as -pi).
inline int32_t thetaQ13ToTheta11(int32_t theta_q13) {
  const int32_t num = theta_q13 * 1024;
  const int32_t q = num >= 0 ? (num + kQ13Pi / 2) / kQ13Pi : -((-num + kQ13Pi / 2) / kQ13Pi);
  return ((q + 1024) & 0x7FF) - 1024;
}
// 11-bit code -> Q13 angle (the centre of the code's bin).
inline int32_t theta11ToThetaQ13(int32_t theta11) {
  const int32_t num = theta11 * kQ13Pi;
  return num >= 0 ? (num + 512) / 1024 : -((-num + 512) / 1024);
}

}  // namespace ravven_tag
