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

// Checks the frame size against kMinImageSide / kMaxImageWidth / kMaxImageHeight.
Status checkFrameSize(int width, int height);

// in: width x height pixels; for rgb8/bgr8 a row holds 3 * width bytes and in.stride >= 3 * width
// (in.width is the pixel count, not the byte count). gray must have the same width and height.
Status toGray(ImageView<const uint8_t> in, PixelFormat format, GrayMode mode,
              ImageView<uint8_t> gray);

// smoothed_q13 = Gaussian(gray) / 255 in Q13 ([0, 8192]). Border: the edge row/column is
// replicated (clamped coordinates), so every output pixel is defined.
// `threads` > 1: row bands (parallel.h), same output.
Status gaussianSmooth(ImageView<const uint8_t> gray, ImageView<int16_t> smoothed_q13, int threads = 1);

}  // namespace ravven_tag
