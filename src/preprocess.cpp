// Stage 1 `preprocess`: grayscale (thesis 4.3.1, eq. 4.2, 5.1) and normalize + separable Gaussian
// (thesis 4.3.2, Fig. 4.8, 5.2). Integer only; formats in fixed_point.h.
// The row kernels are compiled once per SIMD target (simd.h): this file includes itself through
// Highway's foreach_target.h, and everything but the kernels is compiled once (HWY_ONCE).
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "src/preprocess.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include <algorithm>
#include <cstring>
#include <string>
#include <vector>

#include "ravven_tag/fixed_point.h"
#include "ravven_tag/parallel.h"
#include "ravven_tag/preprocess.h"
#if HWY_ARCH_X86_64
#include "src/kernels_sse2.h"
#endif

HWY_BEFORE_NAMESPACE();
namespace ravven_tag {
namespace HWY_NAMESPACE {

// Row kernels: plain loops over __restrict pointers, compiled for each SIMD target (the
// compiler vectorizes them with that target's instructions; the kernel tests run each target).
void shiftAddRowImpl(const uint8_t* __restrict src, int w, int ri, uint8_t* __restrict dst) {
  // eq. 4.2: three truncating shifts and two adders, no multiplier. Max 63 + 127 + 31 = 221.
  if (ri == 0) {
    for (int x = 0; x < w; ++x)
      dst[x] = static_cast<uint8_t>((src[3 * x] >> 2) + (src[3 * x + 1] >> 1) + (src[3 * x + 2] >> 3));
  } else {
    for (int x = 0; x < w; ++x)
      dst[x] = static_cast<uint8_t>((src[3 * x + 2] >> 2) + (src[3 * x + 1] >> 1) + (src[3 * x] >> 3));
  }
}

void bt601RowImpl(const uint8_t* __restrict src, int w, int ri, uint8_t* __restrict dst) {
  const int bi = 2 - ri;
  for (int x = 0; x < w; ++x) {
    const uint8_t* p = src + 3 * x;
    dst[x] = static_cast<uint8_t>((kBt601R * p[ri] + kBt601G * p[1] + kBt601B * p[bi] + 128) >> 8);
  }
}

// The Gaussian in 32-bit lanes. Both taps are multiples of 4 (924 = 4 * 231, 2248 = 4 * 562), so
// the horizontal pass keeps h / 4 = 231 (g[x-1] + g[x+1]) + 562 g[x] <= 255 * 1024 and the
// vertical sum is 16 S with S = 231 (up + dn) + 562 mid <= 255 * 2^20 < 2^28. Then
//   (16 S * 131586 + 2^35) >> 36 = (S * 65793 + 2^30) >> 31          (65793 = 2^16 + 2^8 + 1)
//   = (S >> 15) + (((S & 0x7FFF) << 8) + 2^22 + S + (S >> 8)) >> 23
// (write S = 2^15 a + b, take the whole multiples of 2^31 out, then floor by 2^8 first: the
// dropped low bits, S & 255, are below 2^8). Every term < 2^29: exact in int32, checked against
// the 64-bit form for every S in [0, 255 * 2^20].
constexpr int32_t kGaussOuter4 = kGaussTapOuterQ12 / 4;
constexpr int32_t kGaussCenter4 = kGaussTapCenterQ12 / 4;
static_assert(kGaussOuter4 * 4 == kGaussTapOuterQ12 && kGaussCenter4 * 4 == kGaussTapCenterQ12,
              "Gaussian taps must be multiples of 4 for the 32-bit form");
static_assert(kGaussNormShift == 36 && kGaussNormMul == 131586, "32-bit Gaussian form derived for these");

void gaussHRowImpl(const uint8_t* __restrict g, int w, int32_t* __restrict dst) {
  if (w == 1) {
    dst[0] = (2 * kGaussOuter4 + kGaussCenter4) * g[0];
    return;
  }
  dst[0] = kGaussOuter4 * (g[0] + g[1]) + kGaussCenter4 * g[0];
  for (int x = 1; x < w - 1; ++x) dst[x] = kGaussOuter4 * (g[x - 1] + g[x + 1]) + kGaussCenter4 * g[x];
  dst[w - 1] = kGaussOuter4 * (g[w - 2] + g[w - 1]) + kGaussCenter4 * g[w - 1];
}

void gaussVRowImpl(const int32_t* __restrict up, const int32_t* __restrict mid, const int32_t* __restrict dn, int w,
               int16_t* __restrict out) {
  int x0 = 0;
#if HWY_TARGET == HWY_SCALAR && HWY_ARCH_X86_64
  // Highway's x86 baseline is one lane wide, and GCC narrows the loop's 32-bit results to 16 bits
  // with nine unpacks a vector: the SSE2 kernel (kernels_sse2.h) does the groups of 8.
  x0 = sse2::gaussVRow(up, mid, dn, w, out);
#endif
  for (int x = x0; x < w; ++x) {
    const int32_t s = kGaussOuter4 * (up[x] + dn[x]) + kGaussCenter4 * mid[x];
    out[x] = static_cast<int16_t>((s >> 15) + ((((s & 0x7FFF) << 8) + (1 << 22) + s + (s >> 8)) >> 23));
  }
}

}  // namespace HWY_NAMESPACE
}  // namespace ravven_tag
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
#include "src/simd_dispatch.h"

namespace ravven_tag {

bool parsePixelFormat(const char* encoding, PixelFormat* out) {
  if (encoding == nullptr || out == nullptr) return false;
  if (std::strcmp(encoding, "mono8") == 0) *out = PixelFormat::kMono8;
  else if (std::strcmp(encoding, "rgb8") == 0) *out = PixelFormat::kRgb8;
  else if (std::strcmp(encoding, "bgr8") == 0) *out = PixelFormat::kBgr8;
  else return false;
  return true;
}

Status decimateGray(ImageView<const uint8_t> in, int factor, ImageView<uint8_t> out) {
  if (factor < 1 || factor > 8)
    return Status::Error(StatusCode::kInvalidArgument, "decimate: factor " + std::to_string(factor) + " not in 1..8");
  if (in.data == nullptr || out.data == nullptr || out.width != in.width / factor || out.height != in.height / factor ||
      in.stride < in.width || out.stride < out.width)
    return Status::Error(StatusCode::kInvalidArgument, "decimate: output must be " + std::to_string(in.width / factor) +
                                                           "x" + std::to_string(in.height / factor));
  const int area = factor * factor;
  std::vector<uint32_t> sums(static_cast<std::size_t>(out.width));
  for (int y = 0; y < out.height; ++y) {
    std::fill(sums.begin(), sums.end(), 0u);
    for (int r = 0; r < factor; ++r) {
      const uint8_t* src = in.row(y * factor + r);
      for (int x = 0; x < out.width; ++x) {
        uint32_t s = 0;
        for (int k = 0; k < factor; ++k) s += src[x * factor + k];
        sums[static_cast<std::size_t>(x)] += s;
      }
    }
    uint8_t* dst = out.row(y);
    for (int x = 0; x < out.width; ++x) dst[x] = static_cast<uint8_t>((sums[static_cast<std::size_t>(x)] + area / 2) / area);
  }
  return Status::Ok();
}

int fittingDecimation(int width, int height) {
  for (int f = 1; f <= 8; ++f) {
    const int w = width / f, h = height / f;
    if (w < kMinImageSide || h < kMinImageSide) return 0;
    if (w <= kMaxImageWidth && h <= kMaxImageHeight) return f;
  }
  return 0;
}

Status checkFrameSize(int width, int height, bool upper_limit) {
  if (width < kMinImageSide || height < kMinImageSide) {
    return Status::Error(StatusCode::kImageTooSmall,
                         std::to_string(width) + "x" + std::to_string(height) +
                             " is below the minimum of " + std::to_string(kMinImageSide) + "x" +
                             std::to_string(kMinImageSide));
  }
  if (upper_limit && (width > kMaxImageWidth || height > kMaxImageHeight)) {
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

RAVVEN_SIMD_EXPORT(shiftAddRowImpl);
RAVVEN_SIMD_EXPORT(bt601RowImpl);
RAVVEN_SIMD_EXPORT(gaussHRowImpl);
RAVVEN_SIMD_EXPORT(gaussVRowImpl);

void shiftAddRow(const uint8_t* src, int w, int ri, uint8_t* dst) { RAVVEN_SIMD_DISPATCH(shiftAddRowImpl)(src, w, ri, dst); }
void bt601Row(const uint8_t* src, int w, int ri, uint8_t* dst) { RAVVEN_SIMD_DISPATCH(bt601RowImpl)(src, w, ri, dst); }
void gaussHRow(const uint8_t* g, int w, int32_t* dst) { RAVVEN_SIMD_DISPATCH(gaussHRowImpl)(g, w, dst); }
void gaussVRow(const int32_t* up, const int32_t* mid, const int32_t* dn, int w, int16_t* out) {
  RAVVEN_SIMD_DISPATCH(gaussVRowImpl)(up, mid, dn, w, out);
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
  const int ri = format == PixelFormat::kRgb8 ? 0 : 2;
  for (int y = 0; y < in.height; ++y) {
    const uint8_t* src = in.row(y);
    uint8_t* dst = gray.row(y);
    if (format == PixelFormat::kMono8) {
      std::memcpy(dst, src, static_cast<std::size_t>(w));
    } else if (mode == GrayMode::kShiftAdd) {
      shiftAddRow(src, w, ri, dst);
    } else {
      bt601Row(src, w, ri, dst);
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
    std::vector<int32_t> ring(static_cast<std::size_t>(3) * w);
    auto rowOf = [&](int y) { return ring.data() + static_cast<std::size_t>(y % 3) * w; };
    // The band's first row needs the (horizontally filtered) row above it too.
    if (y_begin > 0) gaussHRow(gray.row(y_begin - 1), w, rowOf(y_begin - 1));
    gaussHRow(gray.row(y_begin), w, rowOf(y_begin));
    for (int y = y_begin; y < y_end; ++y) {
      if (y + 1 < h) gaussHRow(gray.row(y + 1), w, rowOf(y + 1));
      gaussVRow(rowOf(y > 0 ? y - 1 : 0), rowOf(y), rowOf(y + 1 < h ? y + 1 : y), w, smoothed_q13.row(y));
    }
  });
  return Status::Ok();
}

}  // namespace ravven_tag
#endif  // HWY_ONCE
