// Stage 2 `gradient`: the difference convention and the per-pixel CORDIC.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "ravven_tag/cordic.h"
#include "ravven_tag/fixed_point.h"
#include "ravven_tag/gradient.h"
#include "support/simd_targets.h"

using namespace ravven_tag;

RAVVEN_TEST_EVERY_SIMD_TARGET();  // every test, once per compiled SIMD target

TEST(Gradient, CentralDifferencesAndCordicPerPixel) {
  std::mt19937 rng(7);
  const int w = 37, h = 23;
  Image<int16_t> s(w, h), ix(w, h), iy(w, h), mag(w, h), th(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) s.at(x, y) = static_cast<int16_t>(rng() % (kQ13One + 1));
  ASSERT_TRUE(computeGradient(s.cview(), ix.view(), iy.view(), mag.view(), th.view()).ok());
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (x == 0 || y == 0 || x == w - 1 || y == h - 1) {
        EXPECT_EQ(ix.at(x, y) | iy.at(x, y) | mag.at(x, y) | th.at(x, y), 0);
        continue;
      }
      const int dx = s.at(x + 1, y) - s.at(x - 1, y), dy = s.at(x, y + 1) - s.at(x, y - 1);
      ASSERT_EQ(ix.at(x, y), dx);
      ASSERT_EQ(iy.at(x, y), dy);
      const CordicResult r = cordicAtan2(dy, dx);
      ASSERT_EQ(mag.at(x, y), r.magnitude_q13);
      ASSERT_EQ(th.at(x, y), r.theta_q13);
    }
}

TEST(Gradient, ThetaPointsFromDarkToBright) {
  // Bright on the right: Ix > 0, theta ~ 0. Bright below: theta ~ +pi/2 (y down).
  Image<int16_t> s(8, 8), mag(8, 8), th(8, 8);
  for (int y = 0; y < 8; ++y)
    for (int x = 0; x < 8; ++x) s.at(x, y) = x >= 4 ? kQ13One : 0;
  ASSERT_TRUE(computeGradient(s.cview(), {}, {}, mag.view(), th.view()).ok());
  EXPECT_NEAR(q13ToDouble(th.at(4, 4)), 0.0, 2e-3);
  EXPECT_NEAR(q13ToDouble(mag.at(4, 4)), 1.0, 2e-3);
  for (int y = 0; y < 8; ++y)
    for (int x = 0; x < 8; ++x) s.at(x, y) = y >= 4 ? kQ13One : 0;
  ASSERT_TRUE(computeGradient(s.cview(), {}, {}, mag.view(), th.view()).ok());
  EXPECT_NEAR(q13ToDouble(th.at(4, 4)), M_PI / 2, 2e-3);
}

TEST(Gradient, BadInput) {
  Image<int16_t> s(8, 8), mag(8, 8), th(7, 8);
  EXPECT_FALSE(computeGradient(s.cview(), {}, {}, mag.view(), th.view()).ok());
  EXPECT_FALSE(computeGradient(ImageView<const int16_t>(), {}, {}, mag.view(), th.view()).ok());
}
