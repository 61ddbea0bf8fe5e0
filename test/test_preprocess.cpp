// Stage 1 `preprocess`: grayscale modes and the fixed-point Gaussian against a double-precision
// reference (within one Q13 LSB).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "ravven_tag/fixed_point.h"
#include "ravven_tag/preprocess.h"
#include "support/simd_targets.h"

using namespace ravven_tag;

RAVVEN_TEST_EVERY_SIMD_TARGET();  // every test, once per compiled SIMD target

TEST(Preprocess, ShiftAddGrayIsEquation42ExhaustiveOverChannels) {
  // All 2^24 colours in one 4096x4096 sweep would be large; sweep R, G, B with a 1-pixel image row.
  Image<uint8_t> gray(256, 1);
  std::vector<uint8_t> rgb(256 * 3), bgr(256 * 3);
  for (int r = 0; r < 256; ++r) {
    for (int g = 0; g < 256; ++g) {
      for (int b = 0; b < 256; ++b) {
        rgb[3 * b] = static_cast<uint8_t>(r);
        rgb[3 * b + 1] = static_cast<uint8_t>(g);
        rgb[3 * b + 2] = static_cast<uint8_t>(b);
      }
      ASSERT_TRUE(toGray(ImageView<const uint8_t>(rgb.data(), 256, 1, 768), PixelFormat::kRgb8,
                         GrayMode::kShiftAdd, gray.view()).ok());
      for (int b = 0; b < 256; ++b) ASSERT_EQ(gray.at(b, 0), (r >> 2) + (g >> 1) + (b >> 3));
    }
  }
}

TEST(Preprocess, Bt601AndChannelOrder) {
  const uint8_t rgb[3] = {200, 100, 50};
  const uint8_t bgr[3] = {50, 100, 200};
  Image<uint8_t> g1(1, 1), g2(1, 1);
  ASSERT_TRUE(toGray(ImageView<const uint8_t>(rgb, 1, 1, 3), PixelFormat::kRgb8, GrayMode::kBt601, g1.view()).ok());
  ASSERT_TRUE(toGray(ImageView<const uint8_t>(bgr, 1, 1, 3), PixelFormat::kBgr8, GrayMode::kBt601, g2.view()).ok());
  EXPECT_EQ(g1.at(0, 0), g2.at(0, 0));
  EXPECT_NEAR(g1.at(0, 0), 0.299 * 200 + 0.587 * 100 + 0.114 * 50, 1.0);
  const uint8_t white[3] = {255, 255, 255};
  ASSERT_TRUE(toGray(ImageView<const uint8_t>(white, 1, 1, 3), PixelFormat::kRgb8, GrayMode::kBt601, g1.view()).ok());
  EXPECT_EQ(g1.at(0, 0), 255);
  ASSERT_TRUE(toGray(ImageView<const uint8_t>(white, 1, 1, 3), PixelFormat::kRgb8, GrayMode::kShiftAdd, g1.view()).ok());
  EXPECT_EQ(g1.at(0, 0), 63 + 127 + 31);  // the thesis's 0.875 gain, 34 levels low
}

TEST(Preprocess, Mono8PassesThroughWithStride) {
  std::vector<uint8_t> buf(10 * 4, 7);
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 8; ++x) buf[y * 10 + x] = static_cast<uint8_t>(y * 8 + x);
  Image<uint8_t> g(8, 4);
  ASSERT_TRUE(toGray(ImageView<const uint8_t>(buf.data(), 8, 4, 10), PixelFormat::kMono8, GrayMode::kShiftAdd, g.view()).ok());
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 8; ++x) EXPECT_EQ(g.at(x, y), y * 8 + x);
}

TEST(Preprocess, BadInput) {
  Image<uint8_t> g(8, 8);
  std::vector<uint8_t> buf(8 * 8 * 3);
  EXPECT_FALSE(toGray(ImageView<const uint8_t>(), PixelFormat::kMono8, GrayMode::kShiftAdd, g.view()).ok());
  // stride too short for rgb
  EXPECT_FALSE(toGray(ImageView<const uint8_t>(buf.data(), 8, 8, 8), PixelFormat::kRgb8, GrayMode::kShiftAdd, g.view()).ok());
  Image<uint8_t> small(4, 4);
  EXPECT_FALSE(toGray(ImageView<const uint8_t>(buf.data(), 8, 8, 24), PixelFormat::kRgb8, GrayMode::kShiftAdd, small.view()).ok());
  EXPECT_EQ(checkFrameSize(3, 3).code, StatusCode::kImageTooSmall);
  EXPECT_EQ(checkFrameSize(0, 0).code, StatusCode::kImageTooSmall);
  EXPECT_EQ(checkFrameSize(4000, 3000).code, StatusCode::kImageTooLarge);
  EXPECT_TRUE(checkFrameSize(752, 480).ok());
  EXPECT_TRUE(checkFrameSize(4000, 3000, false).ok());  // no upper limit (the fused Detector)
  EXPECT_EQ(checkFrameSize(3, 3, false).code, StatusCode::kImageTooSmall);
  PixelFormat f;
  EXPECT_TRUE(parsePixelFormat("bgr8", &f));
  EXPECT_EQ(f, PixelFormat::kBgr8);
  EXPECT_FALSE(parsePixelFormat("mono16", &f));
  EXPECT_FALSE(parsePixelFormat("yuv422", &f));
}

namespace {

// Double-precision reference: the thesis taps 0.2256 / 0.5488 / 0.2256, replicated border,
// normalized to [0, 1], in units of Q13.
std::vector<double> referenceGaussian(const Image<uint8_t>& g) {
  const double taps[3] = {0.2256, 0.5488, 0.2256};
  const int w = g.width(), h = g.height();
  std::vector<double> out(static_cast<std::size_t>(w) * h);
  auto px = [&](int x, int y) {
    x = std::min(std::max(x, 0), w - 1);
    y = std::min(std::max(y, 0), h - 1);
    return static_cast<double>(g.at(x, y));
  };
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      double s = 0;
      for (int j = -1; j <= 1; ++j)
        for (int i = -1; i <= 1; ++i) s += taps[i + 1] * taps[j + 1] * px(x + i, y + j);
      out[static_cast<std::size_t>(y) * w + x] = s / 255.0 * kQ13One;
    }
  return out;
}

}  // namespace

TEST(Preprocess, GaussianWithinOneLsbOfDoubleReference) {
  std::mt19937 rng(1234);
  double worst = 0;
  long pixels = 0;
  const int sizes[][2] = {{8, 8}, {17, 9}, {64, 48}, {752, 480}, {1, 1}, {1, 5}, {5, 1}, {2, 2}};
  for (int trial = 0; trial < 40; ++trial) {
    const int w = trial < 8 ? sizes[trial][0] : 3 + static_cast<int>(rng() % 120);
    const int h = trial < 8 ? sizes[trial][1] : 3 + static_cast<int>(rng() % 90);
    Image<uint8_t> g(w, h);
    const int mode = trial % 4;  // noise, extremes, smooth ramp, isolated impulses
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        uint8_t v = 0;
        if (mode == 0) v = static_cast<uint8_t>(rng());
        else if (mode == 1) v = (rng() & 1) ? 255 : 0;
        else if (mode == 2) v = static_cast<uint8_t>((x * 7 + y * 3) & 255);
        else v = (rng() % 50 == 0) ? 255 : 0;
        g.at(x, y) = v;
      }
    Image<int16_t> s(w, h);
    ASSERT_TRUE(gaussianSmooth(g.cview(), s.view()).ok());
    const auto ref = referenceGaussian(g);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const double e = std::fabs(s.at(x, y) - ref[static_cast<std::size_t>(y) * w + x]);
        worst = std::max(worst, e);
        ASSERT_LE(e, 1.0) << "at (" << x << "," << y << ") of " << w << "x" << h << " mode " << mode;
        ++pixels;
      }
  }
  std::printf("[gaussian] %ld pixels, max |fixed - double| = %.3f LSB (Q13)\n", pixels, worst);
  // A flat white image is exactly 1.0 (the taps sum to 4096).
  Image<uint8_t> white(16, 16, 255);
  Image<int16_t> s(16, 16);
  ASSERT_TRUE(gaussianSmooth(white.cview(), s.view()).ok());
  EXPECT_EQ(s.at(5, 5), kQ13One);
  EXPECT_EQ(s.at(0, 0), kQ13One);
}

// Box decimation (used by the fused Detector for images beyond 2048 x 2048): every output pixel
// is the rounded mean of its block, against a plain loop over random images of odd sizes and
// strides; the partial last block of a row or column is dropped.
TEST(Preprocess, DecimateGrayIsTheRoundedBlockMean) {
  std::mt19937 rng(7);
  for (int factor = 1; factor <= 8; ++factor) {
    const int w = 17 + static_cast<int>(rng() % 90), h = 11 + static_cast<int>(rng() % 70), stride = w + 5;
    std::vector<uint8_t> in(static_cast<std::size_t>(stride) * h);
    for (auto& v : in) v = static_cast<uint8_t>(rng());
    Image<uint8_t> out(w / factor, h / factor);
    ASSERT_TRUE(decimateGray(ImageView<const uint8_t>(in.data(), w, h, stride), factor, out.view()).ok()) << factor;
    for (int y = 0; y < h / factor; ++y)
      for (int x = 0; x < w / factor; ++x) {
        double sum = 0;
        for (int j = 0; j < factor; ++j)
          for (int i = 0; i < factor; ++i) sum += in[static_cast<std::size_t>(y * factor + j) * stride + x * factor + i];
        const int expected = static_cast<int>(std::floor(sum / (factor * factor) + 0.5));
        ASSERT_EQ(out.at(x, y), expected) << "factor " << factor << " at " << x << "," << y;
      }
  }
  Image<uint8_t> wrong(5, 5);
  std::vector<uint8_t> in(40 * 30, 9);
  EXPECT_FALSE(decimateGray(ImageView<const uint8_t>(in.data(), 40, 30, 40), 2, wrong.view()).ok());  // not 20x15
  EXPECT_FALSE(decimateGray(ImageView<const uint8_t>(in.data(), 40, 30, 40), 0, wrong.view()).ok());
  EXPECT_FALSE(decimateGray(ImageView<const uint8_t>(in.data(), 40, 30, 40), 9, wrong.view()).ok());
  // The smallest factor that fits 2048 x 2048: none needed up to it, 2 for a 12 MP photo.
  EXPECT_EQ(fittingDecimation(752, 480), 1);
  EXPECT_EQ(fittingDecimation(2048, 2048), 1);
  EXPECT_EQ(fittingDecimation(2049, 100), 2);
  EXPECT_EQ(fittingDecimation(4032, 3024), 2);
  EXPECT_EQ(fittingDecimation(6000, 4000), 3);
  EXPECT_EQ(fittingDecimation(20000, 100), 0);  // even 8 leaves it 2500 wide
  EXPECT_EQ(fittingDecimation(4, 4), 0);
}
