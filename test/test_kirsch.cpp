// Stage 3 `kirsch`: equals an integer cv::filter2D reference exactly (correlation with the
// Fig. 4.12 masks, absolute value; border pixels 0).
#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>
#include <random>

#include "ravven_tag/fixed_point.h"
#include "ravven_tag/kirsch.h"

using namespace ravven_tag;

namespace {

void runAndCompare(const cv::Mat& gray) {
  const int w = gray.cols, h = gray.rows;
  std::array<Image<uint16_t>, kNumDirections> out;
  std::array<ImageView<uint16_t>, kNumDirections> views;
  for (int d = 0; d < kNumDirections; ++d) {
    out[d].resize(w, h);
    views[d] = out[d].view();
  }
  ASSERT_TRUE(computeKirsch(ImageView<const uint8_t>(gray.data, w, h, gray.step), views).ok());
  for (int d = 0; d < kNumDirections; ++d) {
    cv::Mat kernel(3, 3, CV_32S);
    for (int i = 0; i < 9; ++i) kernel.at<int>(i / 3, i % 3) = kKirschMasks[d][i];
    cv::Mat kf, ref;
    kernel.convertTo(kf, CV_64F);
    // filter2D is a correlation (the kernel is not flipped); 64-bit float is exact here.
    cv::filter2D(gray, ref, CV_64F, kf, cv::Point(-1, -1), 0, cv::BORDER_CONSTANT);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const bool border = x == 0 || y == 0 || x == w - 1 || y == h - 1;
        const int expected = border ? 0 : static_cast<int>(std::abs(ref.at<double>(y, x)));
        ASSERT_EQ(out[d].at(x, y), expected) << directionName(static_cast<Direction>(d)) << " at (" << x
                                              << "," << y << ") of " << w << "x" << h;
        ASSERT_LE(out[d].at(x, y), kKirschMax);
      }
  }
}

}  // namespace

TEST(Kirsch, MasksAreFigure412) {
  for (const auto& m : kKirschMasks) {
    int fives = 0, threes = 0;
    for (int v : m) fives += v == 5, threes += v == -3;
    EXPECT_EQ(fives, 3);
    EXPECT_EQ(threes, 5);
    EXPECT_EQ(m[4], 0);
  }
}

TEST(Kirsch, EqualsFilter2DOnRandomImages) {
  std::mt19937 rng(42);
  for (int trial = 0; trial < 60; ++trial) {
    const int w = 3 + static_cast<int>(rng() % 150), h = 3 + static_cast<int>(rng() % 100);
    cv::Mat g(h, w, CV_8U);
    const int mode = trial % 3;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        g.at<uint8_t>(y, x) = mode == 0 ? static_cast<uint8_t>(rng()) : mode == 1 ? ((rng() & 1) ? 255 : 0)
                                                                              : static_cast<uint8_t>((x * 13 + y * 29) & 255);
    runAndCompare(g);
  }
  cv::Mat big(480, 752, CV_8U);
  cv::randu(big, 0, 256);
  runAndCompare(big);
}

TEST(Kirsch, ReachesFullScaleOnAStep) {
  cv::Mat g = cv::Mat::zeros(8, 8, CV_8U);
  g.rowRange(0, 4).setTo(255);  // white above, black below: N responds with 15 * 255
  std::array<Image<uint16_t>, kNumDirections> out;
  std::array<ImageView<uint16_t>, kNumDirections> views;
  for (int d = 0; d < kNumDirections; ++d) out[d].resize(8, 8), views[d] = out[d].view();
  ASSERT_TRUE(computeKirsch(ImageView<const uint8_t>(g.data, 8, 8, g.step), views).ok());
  EXPECT_EQ(out[0].at(4, 4), 8 * 765 - 3 * 765);  // 8A - 3T with A = T = 3 * 255
  EXPECT_EQ(out[2].at(4, 2), 0 + 0);              // W mask on a horizontal edge, above it: flat
}

TEST(Kirsch, BadInput) {
  std::array<ImageView<uint16_t>, kNumDirections> views{};
  uint8_t g[64] = {};
  EXPECT_FALSE(computeKirsch(ImageView<const uint8_t>(g, 8, 8, 8), views).ok());
  EXPECT_FALSE(computeKirsch(ImageView<const uint8_t>(), views).ok());
}
