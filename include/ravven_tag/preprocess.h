// Stage 1 `preprocess`: grayscale (thesis 4.3.1, 5.1, eq. 4.2) and normalize + separable Gaussian
// (thesis 4.3.2, 5.2, Fig. 4.8). Integer only; formats in fixed_point.h.
#pragma once

#include <cstdint>

#include "ravven_tag/image.h"
#include "ravven_tag/status.h"

namespace ravven_tag {

enum class PixelFormat : uint8_t { kMono8, kRgb8, kBgr8 };
// Parses "mono8", "rgb8", "bgr8" (sensor_msgs encodings); false for anything else.
bool parsePixelFormat(const char* encoding, PixelFormat* out);

enum class GrayMode : uint8_t {
  kShiftAdd = 0,  // (R>>2) + (G>>1) + (B>>3): the hardware mode, gain 0.875, truncating
  kBt601 = 1,     // (77 R + 150 G + 29 B + 128) >> 8: exact luma
};

struct PreprocessOptions {
  // Colour to gray conversion. Default kShiftAdd (what the FPGA does). mono8 passes untouched.
  GrayMode gray_mode = GrayMode::kShiftAdd;
};

// Checks the frame size against kMinImageSide and, with `upper_limit`, kMaxImageWidth /
// kMaxImageHeight (the front end's; false for the fused Detector, which decimates larger images,
// and libapriltag, which has no limit).
Status checkFrameSize(int width, int height, bool upper_limit = true);

// in: width x height pixels; for rgb8/bgr8 a row holds 3 * width bytes and in.stride >= 3 * width
// (in.width is the pixel count, not the byte count). gray must have the same width and height.
Status toGray(ImageView<const uint8_t> in, PixelFormat format, GrayMode mode,
              ImageView<uint8_t> gray);

// Box decimation of a gray image: out(x, y) is the rounded mean of the factor x factor block
// in(factor x .. factor x + factor - 1, factor y ..), out is in.width / factor x in.height / factor
// (the last partial block of a row or column is dropped, as AprilTag 3's quad_decimate does).
// Not a hardware stage: the fused Detector uses it for images larger than the front end's
// 2048 x 2048 (DetectorOptions::decimate). factor 1..8; out must have the decimated size.
Status decimateGray(ImageView<const uint8_t> in, int factor, ImageView<uint8_t> out);

// The smallest decimation factor (1..8) that brings width x height within kMaxImageWidth x
// kMaxImageHeight; 0 when even 8 does not (or the image is below kMinImageSide).
int fittingDecimation(int width, int height);

// smoothed_q13 = Gaussian(gray) / 255 in Q13 ([0, 8192]). Border: the edge row/column is
// replicated (clamped coordinates), so every output pixel is defined.
// `threads` > 1: row bands (parallel.h), same output.
Status gaussianSmooth(ImageView<const uint8_t> gray, ImageView<int16_t> smoothed_q13, int threads = 1);

}  // namespace ravven_tag
