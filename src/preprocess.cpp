// Stage 1 `preprocess`: grayscale (thesis 4.3.1, eq. 4.2, 5.1) and normalize + separable Gaussian
// (thesis 4.3.2, Fig. 4.8, 5.2). Integer only; formats in fixed_point.h.
#include "ravven_tag/parallel.h"
#include "ravven_tag/preprocess.h"

#include <cstring>
#include <string>
#include <vector>

#include "ravven_tag/fixed_point.h"

namespace ravven_tag {

bool parsePixelFormat(const char* encoding, PixelFormat* out) {
  if (encoding == nullptr || out == nullptr) return false;
  if (std::strcmp(encoding, "mono8") == 0) *out = PixelFormat::kMono8;
  else if (std::strcmp(encoding, "rgb8") == 0) *out = PixelFormat::kRgb8;
  else if (std::strcmp(encoding, "bgr8") == 0) *out = PixelFormat::kBgr8;
  else return false;
  return true;
}

Status checkFrameSize(int width, int height) {
  if (width < kMinImageSide || height < kMinImageSide) {
    return Status::Error(StatusCode::kImageTooSmall,
                         std::to_string(width) + "x" + std::to_string(height) +
                             " is below the minimum of " + std::to_string(kMinImageSide) + "x" +
                             std::to_string(kMinImageSide));
  }
  if (width > kMaxImageWidth || height > kMaxImageHeight) {
    return Status::Error(StatusCode::kImageTooLarge,
                         std::to_string(width) + "x" + std::to_string(height) +
                             " is above the maximum of " + std::to_string(kMaxImageWidth) + "x" +
                             std::to_string(kMaxImageHeight) +
                             " (11-bit coordinates of the segment stream)");
  }
  return Status::Ok();
}

namespace {

template <typename A, typename B>
Status checkSameSize(const ImageView<A>& a, const ImageView<B>& b, const char* what) {
  if (a.empty() || b.empty()) return Status::Error(StatusCode::kInvalidArgument, std::string(what) + ": empty view");
  if (a.width != b.width || a.height != b.height) {
    return Status::Error(StatusCode::kInvalidArgument, std::string(what) + ": size mismatch");
  }
  if (a.stride < a.width || b.stride < b.width) {
    return Status::Error(StatusCode::kInvalidArgument, std::string(what) + ": stride below width");
  }
  return Status::Ok();
}

}  // namespace

Status toGray(ImageView<const uint8_t> in, PixelFormat format, GrayMode mode, ImageView<uint8_t> gray) {
  if (in.empty() || gray.empty()) return Status::Error(StatusCode::kInvalidArgument, "toGray: empty view");
  if (in.width != gray.width || in.height != gray.height) {
    return Status::Error(StatusCode::kInvalidArgument, "toGray: input and output sizes differ");
  }
  const int channels = format == PixelFormat::kMono8 ? 1 : 3;
  if (in.stride < static_cast<std::ptrdiff_t>(in.width) * channels || gray.stride < gray.width) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "toGray: row stride " + std::to_string(in.stride) + " shorter than " +
                             std::to_string(in.width * channels) + " bytes");
  }
  const int w = in.width;
  for (int y = 0; y < in.height; ++y) {
    const uint8_t* src = in.row(y);
    uint8_t* dst = gray.row(y);
    if (format == PixelFormat::kMono8) {
      std::memcpy(dst, src, static_cast<std::size_t>(w));
      continue;
    }
    const int ri = format == PixelFormat::kRgb8 ? 0 : 2;
    const int bi = 2 - ri;
    if (mode == GrayMode::kShiftAdd) {
      // eq. 4.2: three truncating shifts and two adders, no multiplier. Max 63 + 127 + 31 = 221.
      for (int x = 0; x < w; ++x) {
        const uint8_t* p = src + 3 * x;
        dst[x] = static_cast<uint8_t>((p[ri] >> 2) + (p[1] >> 1) + (p[bi] >> 3));
      }
    } else {
      for (int x = 0; x < w; ++x) {
        const uint8_t* p = src + 3 * x;
        dst[x] = static_cast<uint8_t>((kBt601R * p[ri] + kBt601G * p[1] + kBt601B * p[bi] + 128) >> 8);
      }
    }
  }
  return Status::Ok();
}

Status gaussianSmooth(ImageView<const uint8_t> gray, ImageView<int16_t> smoothed_q13, int threads) {
  Status st = checkSameSize(gray, smoothed_q13, "gaussianSmooth");
  if (!st.ok()) return st;
  const int w = gray.width;
  const int h = gray.height;
  // Why a ring of three horizontally filtered rows: the hardware keeps two line buffers; here
  // the same structure keeps the working set in L1 and lets the vertical pass run on whole rows.
  forBands(h, threads, [&](int y_begin, int y_end) {
  std::vector<uint32_t> ring(static_cast<std::size_t>(3) * w);
  auto hpass = [&](int y, uint32_t* dst) {
    const uint8_t* g = gray.row(y);
    if (w == 1) {
      dst[0] = static_cast<uint32_t>(g[0]) * (1u << kGaussTapFracBits);
      return;
    }
    dst[0] = kGaussTapOuterQ12 * g[0] + kGaussTapCenterQ12 * g[0] + kGaussTapOuterQ12 * g[1];
    for (int x = 1; x < w - 1; ++x) {
      dst[x] = kGaussTapOuterQ12 * (g[x - 1] + g[x + 1]) + kGaussTapCenterQ12 * g[x];
    }
    dst[w - 1] = kGaussTapOuterQ12 * g[w - 2] + kGaussTapCenterQ12 * g[w - 1] + kGaussTapOuterQ12 * g[w - 1];
  };
  auto rowOf = [&](int y) { return ring.data() + static_cast<std::size_t>(y % 3) * w; };
  // The band's first row needs the (horizontally filtered) row above it too.
  if (y_begin > 0) hpass(y_begin - 1, rowOf(y_begin - 1));
  hpass(y_begin, rowOf(y_begin));
  for (int y = y_begin; y < y_end; ++y) {
    if (y + 1 < h) hpass(y + 1, rowOf(y + 1));
    const uint32_t* up = rowOf(y > 0 ? y - 1 : 0);
    const uint32_t* mid = rowOf(y);
    const uint32_t* dn = rowOf(y + 1 < h ? y + 1 : y);
    int16_t* out = smoothed_q13.row(y);
    constexpr int64_t kRound = int64_t{1} << (kGaussNormShift - 1);
    for (int x = 0; x < w; ++x) {
      // sum <= 255 * 4096 * 4096 < 2^32; one multiply and one rounding shift to Q13.
      const uint64_t sum = static_cast<uint64_t>(kGaussTapOuterQ12) * (up[x] + dn[x]) +
                           static_cast<uint64_t>(kGaussTapCenterQ12) * mid[x];
      out[x] = static_cast<int16_t>((static_cast<int64_t>(sum) * kGaussNormMul + kRound) >> kGaussNormShift);
    }
  }
  });
  return Status::Ok();
}

}  // namespace ravven_tag
