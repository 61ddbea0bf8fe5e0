// Stage 3 `kirsch`: equals an integer cv::filter2D reference exactly (correlation with the
// Fig. 4.12 masks, absolute value; border pixels 0); symmetric: the larger of the mask's and the
// opposite mask's (the mask rotated by 180 degrees), and so equivariant under image rotations.
#include <gtest/gtest.h>

#include <algorithm>

#include <opencv2/imgproc.hpp>
#include <random>

#include "ravven_tag/fixed_point.h"
#include "ravven_tag/kirsch.h"
#include "support/simd_targets.h"

using namespace ravven_tag;

RAVVEN_TEST_EVERY_SIMD_TARGET();  // every test, once per compiled SIMD target

namespace {

void runAndCompare(const cv::Mat& gray, bool symmetric) {
  const int w = gray.cols, h = gray.rows;
  std::array<Image<uint16_t>, kNumDirections> out;
  std::array<ImageView<uint16_t>, kNumDirections> views;
  for (int d = 0; d < kNumDirections; ++d) {
    out[d].resize(w, h);
    views[d] = out[d].view();
  }
  KirschOptions o;
  o.symmetric = symmetric;
  KirschSums sums, sums_alone;
  ASSERT_TRUE(computeKirsch(ImageView<const uint8_t>(gray.data, w, h, gray.step), views, 1, o, &sums).ok());
  ASSERT_TRUE(kirschSums(ImageView<const uint8_t>(gray.data, w, h, gray.step), 2, o, &sums_alone).ok());
  for (int d = 0; d < kNumDirections; ++d) {
    cv::Mat kernel(3, 3, CV_32S);
    for (int i = 0; i < 9; ++i) kernel.at<int>(i / 3, i % 3) = kKirschMasks[d][i];
    cv::Mat kf, ref, opposite, ref_opposite;
    kernel.convertTo(kf, CV_64F);
    cv::rotate(kf, opposite, cv::ROTATE_180);
    // filter2D is a correlation (the kernel is not flipped); 64-bit float is exact here.
    cv::filter2D(gray, ref, CV_64F, kf, cv::Point(-1, -1), 0, cv::BORDER_CONSTANT);
    cv::filter2D(gray, ref_opposite, CV_64F, opposite, cv::Point(-1, -1), 0, cv::BORDER_CONSTANT);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const bool border = x == 0 || y == 0 || x == w - 1 || y == h - 1;
        const double m = std::abs(ref.at<double>(y, x)), m_opposite = std::abs(ref_opposite.at<double>(y, x));
        const int expected = border ? 0 : static_cast<int>(symmetric ? std::max(m, m_opposite) : m);
        ASSERT_EQ(out[d].at(x, y), expected) << directionName(static_cast<Direction>(d)) << " at (" << x
                                              << "," << y << ") of " << w << "x" << h;
        ASSERT_LE(out[d].at(x, y), kKirschMax);
      }
    // The statistics' sums (taken in the same pass on SSE2) are those of the interior responses.
    uint64_t s1 = 0, s2 = 0;
    for (int y = 1; y < h - 1; ++y)
      for (int x = 1; x < w - 1; ++x) {
        const uint64_t v = out[d].at(x, y);
        s1 += v;
        s2 += v * v;
      }
    EXPECT_EQ(sums.sum[d], s1) << directionName(static_cast<Direction>(d)) << " of " << w << "x" << h;
    EXPECT_EQ(sums.sumsq[d], s2) << directionName(static_cast<Direction>(d)) << " of " << w << "x" << h;
    EXPECT_EQ(sums_alone.sum[d], s1) << directionName(static_cast<Direction>(d)) << " of " << w << "x" << h;
    EXPECT_EQ(sums_alone.sumsq[d], s2) << directionName(static_cast<Direction>(d)) << " of " << w << "x" << h;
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
    runAndCompare(g, trial % 2 == 0);
  }
  cv::Mat big(480, 752, CV_8U);
  cv::randu(big, 0, 256);
  runAndCompare(big, false);
  runAndCompare(big, true);
  // Wider than one 512-pixel block of the row sums, full-scale steps among the noise.
  cv::Mat wide(40, 1301, CV_8U);
  cv::randu(wide, 0, 256);
  for (int y = 0; y < wide.rows; ++y)
    for (int x = 0; x < wide.cols; x += 7) wide.at<uint8_t>(y, x) = (x / 7 + y) % 2 ? 255 : 0;
  runAndCompare(wide, false);
  runAndCompare(wide, true);
}

// Symmetric planes of an image rotated by 180 degrees are the planes rotated (the same plane:
// each axis maps to itself); by 90 degrees, N <-> W and NW <-> SW swap. The thesis's one-sided
// planes are not (they differ on most edge pixels).
TEST(Kirsch, SymmetricPlanesRotateWithTheImage) {
  std::mt19937 rng(9);
  cv::Mat g(61, 87, CV_8U);
  for (int y = 0; y < g.rows; ++y)
    for (int x = 0; x < g.cols; ++x) g.at<uint8_t>(y, x) = static_cast<uint8_t>((x / 7 + y / 5) % 2 ? 200 : 30 + rng() % 20);
  auto planes = [](const cv::Mat& m, bool symmetric) {
    std::array<Image<uint16_t>, kNumDirections> out;
    std::array<ImageView<uint16_t>, kNumDirections> views;
    for (int d = 0; d < kNumDirections; ++d) out[d].resize(m.cols, m.rows), views[d] = out[d].view();
    KirschOptions o;
    o.symmetric = symmetric;
    EXPECT_TRUE(computeKirsch(ImageView<const uint8_t>(m.data, m.cols, m.rows, m.step), views, 1, o).ok());
    return out;
  };
  cv::Mat r180, r90;
  cv::rotate(g, r180, cv::ROTATE_180);
  cv::rotate(g, r90, cv::ROTATE_90_CLOCKWISE);
  for (const bool symmetric : {true, false}) {
    const auto a = planes(g, symmetric), b = planes(r180, symmetric), c = planes(r90, symmetric);
    const int w = g.cols, h = g.rows;
    long differ180 = 0, differ90 = 0;
    // Rotated 90 degrees clockwise: (x, y) -> (h - 1 - y, x); an N edge becomes a W... edge: the
    // plane of axis d becomes the plane of axis d + 90 degrees: N -> W (index 0 -> 2), NW -> NE,
    // which is SW's axis (1 -> 3), W -> N (2 -> 0), SW -> NW (3 -> 1).
    const int to90[kNumDirections] = {2, 3, 0, 1};
    for (int d = 0; d < kNumDirections; ++d)
      for (int y = 1; y < h - 1; ++y)
        for (int x = 1; x < w - 1; ++x) {
          differ180 += a[d].at(x, y) != b[d].at(w - 1 - x, h - 1 - y);
          differ90 += a[d].at(x, y) != c[to90[d]].at(h - 1 - y, x);
        }
    if (symmetric) {
      EXPECT_EQ(differ180, 0);
      EXPECT_EQ(differ90, 0);
    } else {
      EXPECT_GT(differ180, 0);
    }
  }
}

TEST(Kirsch, ReachesFullScaleOnAStep) {
  cv::Mat g = cv::Mat::zeros(8, 8, CV_8U);
  g.rowRange(0, 4).setTo(255);  // white above, black below: N responds with 15 * 255
  std::array<Image<uint16_t>, kNumDirections> out;
  std::array<ImageView<uint16_t>, kNumDirections> views;
  for (int d = 0; d < kNumDirections; ++d) out[d].resize(8, 8), views[d] = out[d].view();
  KirschOptions thesis;
  thesis.symmetric = false;
  ASSERT_TRUE(computeKirsch(ImageView<const uint8_t>(g.data, 8, 8, g.step), views, 1, thesis).ok());
  EXPECT_EQ(out[0].at(4, 4), 8 * 765 - 3 * 765);  // 8A - 3T with A = T = 3 * 255
  EXPECT_EQ(out[0].at(4, 3), 9 * 255);            // one row up: 8 * 765 - 3 * (765 + 2 * 255) = 9 x 255
  EXPECT_EQ(out[2].at(4, 2), 0 + 0);              // W mask on a horizontal edge, above it: flat
}

TEST(Kirsch, BadInput) {
  std::array<ImageView<uint16_t>, kNumDirections> views{};
  uint8_t g[64] = {};
  EXPECT_FALSE(computeKirsch(ImageView<const uint8_t>(g, 8, 8, 8), views).ok());
  EXPECT_FALSE(computeKirsch(ImageView<const uint8_t>(), views).ok());
}

// The row sums of the statistics (kirschRowSums, explicit SIMD on SSE2) against 64-bit sums, on
// rows of every length up to past two of its 512-value blocks, the responses' range (< 4096) and
// rows with larger values (the 64-bit path).
TEST(Kirsch, RowSumsEqualPlainSums) {
  std::mt19937 rng(7);
  std::vector<uint16_t> row(1200);
  for (int n = 0; n <= 1100; n += (n < 40 ? 1 : 37)) {
    for (int big = 0; big < 3; ++big) {
      const uint32_t top = big == 0 ? 3825 : big == 1 ? 4095 : 65535;
      for (int x = 0; x < n; ++x) row[x] = static_cast<uint16_t>(rng() % (top + 1));
      if (big == 1 && n > 0) row[n - 1] = 4095;
      uint64_t sum = 5, sumsq = 7;  // added to
      kirschRowSums(row.data(), n, &sum, &sumsq);
      uint64_t s1 = 5, s2 = 7;
      for (int x = 0; x < n; ++x) {
        s1 += row[x];
        s2 += static_cast<uint64_t>(row[x]) * row[x];
      }
      EXPECT_EQ(sum, s1) << "n " << n << " top " << top;
      EXPECT_EQ(sumsq, s2) << "n " << n << " top " << top;
    }
  }
}
