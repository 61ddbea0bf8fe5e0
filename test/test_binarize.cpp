// Stage 4 `binarize`: integer statistics against double precision, the hysteresis rule
// pixel by pixel, and the previous-frame mode's one-frame lag.
#include <gtest/gtest.h>

#include <algorithm>

#include <cmath>
#include <random>

#include "ravven_tag/binarize.h"
#include "ravven_tag/fixed_point.h"
#include "support/simd_targets.h"

using namespace ravven_tag;

RAVVEN_TEST_EVERY_SIMD_TARGET();  // every test, once per compiled SIMD target

namespace {

struct Planes {
  std::array<Image<uint16_t>, kNumDirections> k;
  Image<int16_t> mag;
  std::array<Image<uint8_t>, kNumDirections> bw;
  Planes(int w, int h) {
    for (int d = 0; d < kNumDirections; ++d) k[d].resize(w, h, 0), bw[d].resize(w, h, 0);
    mag.resize(w, h, 0);
  }
  std::array<ImageView<const uint16_t>, kNumDirections> kv() const {
    std::array<ImageView<const uint16_t>, kNumDirections> v;
    for (int d = 0; d < kNumDirections; ++d) v[d] = k[d].cview();
    return v;
  }
  std::array<ImageView<uint8_t>, kNumDirections> bwv() {
    std::array<ImageView<uint8_t>, kNumDirections> v;
    for (int d = 0; d < kNumDirections; ++d) v[d] = bw[d].view();
    return v;
  }
};

void fillRandom(Planes* p, std::mt19937* rng) {
  const int w = p->mag.width(), h = p->mag.height();
  std::exponential_distribution<double> e(1.0 / 150);
  for (int d = 0; d < kNumDirections; ++d)
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const bool border = x == 0 || y == 0 || x == w - 1 || y == h - 1;
        p->k[d].at(x, y) = border ? 0 : static_cast<uint16_t>(std::min(3825.0, e(*rng)));
      }
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) p->mag.at(x, y) = static_cast<int16_t>((*rng)() % 2000);
}

}  // namespace

TEST(Binarize, StatisticsMatchDoublePrecision) {
  std::mt19937 rng(3);
  for (int trial = 0; trial < 20; ++trial) {
    const int w = 8 + static_cast<int>(rng() % 300), h = 8 + static_cast<int>(rng() % 200);
    Planes p(w, h);
    fillRandom(&p, &rng);
    const FrameStatistics s = computeStatistics(p.kv());
    ASSERT_TRUE(s.valid);
    for (int d = 0; d < kNumDirections; ++d) {
      double sum = 0, sq = 0;
      const double n = static_cast<double>(w - 2) * (h - 2);
      for (int y = 1; y < h - 1; ++y)
        for (int x = 1; x < w - 1; ++x) sum += p.k[d].at(x, y), sq += double(p.k[d].at(x, y)) * p.k[d].at(x, y);
      const double mean = sum / n, sigma = std::sqrt(sq / n - mean * mean);
      EXPECT_NEAR(s.direction[d].mean_q4 / 16.0, mean, 1.0 / 32 + 1e-9);
      EXPECT_NEAR(s.direction[d].sigma_q4 / 16.0, sigma, 1.0 / 16 + 1e-6);
    }
  }
}

// computeKirsch's sums, taken on the way over any number of threads, give computeStatistics'
// figures on its planes exactly (gray images of many sizes, the two Kirsch variants, with and
// without the gray image's tiles).
TEST(Binarize, StatisticsFromKirschSumsEqualASecondPass) {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 24; ++trial) {
    const int w = 1 + static_cast<int>(rng() % 200), h = 1 + static_cast<int>(rng() % 120);
    Image<uint8_t> gray(w, h);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) gray.at(x, y) = static_cast<uint8_t>(rng() % 7 == 0 ? rng() % 256 : (x / 9 + y / 5) % 2 * 200);
    KirschOptions ko;
    ko.symmetric = trial % 2 == 1;
    Planes p(w, h);
    std::array<ImageView<uint16_t>, kNumDirections> kv;
    for (int d = 0; d < kNumDirections; ++d) kv[d] = p.k[d].view();
    for (int threads : {1, 2, 3, 7}) {
      KirschSums sums;
      ASSERT_TRUE(computeKirsch(gray.cview(), kv, threads, ko, &sums).ok());
      for (bool tiles : {false, true}) {
        const ImageView<const uint8_t> g = tiles ? gray.cview() : ImageView<const uint8_t>();
        const FrameStatistics a = statisticsFromSums(sums, w, h, g), b = computeStatistics(p.kv(), 1, g);
        ASSERT_EQ(a.valid, b.valid) << w << "x" << h;
        for (int d = 0; d < kNumDirections; ++d) {
          EXPECT_EQ(a.direction[d].mean_q4, b.direction[d].mean_q4) << w << "x" << h << " threads " << threads;
          EXPECT_EQ(a.direction[d].sigma_q4, b.direction[d].sigma_q4) << w << "x" << h << " threads " << threads;
        }
        EXPECT_EQ(a.tile_white, b.tile_white);
        EXPECT_EQ(a.gray_max, b.gray_max);
        EXPECT_EQ(a.gray_min, b.gray_min);
      }
    }
  }
}

TEST(Binarize, HysteresisRulePerPixel) {
  std::mt19937 rng(5);
  Planes p(97, 61);
  fillRandom(&p, &rng);
  BinarizeOptions o;
  o.split_polarity = false;
  o.orientation_gate_q13 = 0;
  const FrameStatistics s = computeStatistics(p.kv());
  ASSERT_TRUE(binarize(p.kv(), p.mag.cview(), {}, s, o, p.bwv()).ok());
  long strong_only = 0, gated = 0;
  for (int d = 0; d < kNumDirections; ++d) {
    const double mu = s.direction[d].mean_q4 / 16.0, sg = s.direction[d].sigma_q4 / 16.0;
    for (int y = 0; y < 61; ++y)
      for (int x = 0; x < 97; ++x) {
        const double k = p.k[d].at(x, y);
        const bool expect = k * 16 > thresholdQ4(s.direction[d], o.k_hi_q8) ||
                            (k * 16 > thresholdQ4(s.direction[d], o.k_lo_q8) && p.mag.at(x, y) > o.t_mag_q13);
        ASSERT_EQ(p.bw[d].at(x, y), expect ? 1 : 0);
        // The thresholds are mu + k sigma to within a Q4 step.
        if (k > mu + 7 * sg + 0.2) {
          ++strong_only;
          EXPECT_EQ(p.bw[d].at(x, y), 1);
        }
        if (k > mu + 3 * sg + 0.2 && k < mu + 7 * sg - 0.2 && p.mag.at(x, y) <= o.t_mag_q13) {
          ++gated;
          EXPECT_EQ(p.bw[d].at(x, y), 0);
        }
      }
  }
  EXPECT_GT(strong_only, 0);
  EXPECT_GT(gated, 0);  // the magnitude gate did reject moderate pixels
}

namespace {
BinarizeOptions faithfulOptions() {
  BinarizeOptions o;
  o.split_polarity = false;
  o.orientation_gate_q13 = 0;
  o.contrast_floor_q8 = 256;
  o.threshold_cap_q8 = 0;  // the thesis has no cap
  return o;
}
const BinarizeOptions faithful = faithfulOptions();
}  // namespace

// threshold_cap_q8: each direction's thresholds at most cap (low) and 2 cap (high), cap the
// given fraction of an ideal step edge's response over the frame's gray range; the rule per pixel
// as HysteresisRulePerPixel otherwise, and off (0) the thresholds of mean + k sigma.
TEST(Binarize, ThresholdCapRulePerPixel) {
  std::mt19937 rng(9);
  Planes p(83, 47);
  fillRandom(&p, &rng);
  FrameStatistics s = computeStatistics(p.kv());
  s.gray_min = 20;
  s.gray_max = 60;  // a step of 40 gray levels: 600 Kirsch units
  for (uint16_t cap_q8 : {uint16_t{0}, uint16_t{16}, uint16_t{56}, uint16_t{128}}) {
    BinarizeOptions o;
    o.split_polarity = false;
    o.orientation_gate_q13 = 0;
    o.threshold_cap_q8 = cap_q8;
    o.contrast_floor_q8 = 256;  // the magnitude gate as given (the gray range would scale it)
    ASSERT_TRUE(binarize(p.kv(), p.mag.cview(), {}, s, o, p.bwv()).ok());
    const uint64_t cap_q4 = cap_q8 == 0 ? ~uint64_t{0} : ((15u * 40u * 16u) * cap_q8) >> 8;
    long capped = 0;
    for (int d = 0; d < kNumDirections; ++d) {
      const uint64_t lo = std::min<uint64_t>(thresholdQ4(s.direction[d], o.k_lo_q8), cap_q4);
      const uint64_t hi = std::min<uint64_t>(thresholdQ4(s.direction[d], o.k_hi_q8), cap_q4 == ~uint64_t{0} ? cap_q4 : 2 * cap_q4);
      capped += lo < thresholdQ4(s.direction[d], o.k_lo_q8) ? 1 : 0;
      for (int y = 0; y < 47; ++y)
        for (int x = 0; x < 83; ++x) {
          const uint64_t k = static_cast<uint64_t>(p.k[d].at(x, y)) * 16;
          const bool expect = k > hi || (k > lo && p.mag.at(x, y) > o.t_mag_q13);
          ASSERT_EQ(p.bw[d].at(x, y), expect ? 1 : 0) << "cap " << cap_q8 << " d " << d;
        }
    }
    if (cap_q8 == 16) EXPECT_EQ(capped, kNumDirections);  // the cap did bind
  }
  BinarizeOptions bad;
  bad.threshold_cap_q8 = 129;
  EXPECT_FALSE(checkBinarizeOptions(bad).ok());
}

TEST(Binarize, PolaritySplitAndOrientationGate) {
  std::mt19937 rng(11);
  const int w = 41, h = 29;
  Planes p(w, h);
  fillRandom(&p, &rng);
  Image<int16_t> th(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) th.at(x, y) = static_cast<int16_t>(static_cast<int>(rng() % 51473) - 25736);
  const FrameStatistics s = computeStatistics(p.kv());
  Planes q(w, h);
  BinarizeOptions split;  // defaults: polarity split, 30 degree gate
  ASSERT_TRUE(binarize(p.kv(), p.mag.cview(), th.cview(), s, split, p.bwv()).ok());
  ASSERT_TRUE(binarize(p.kv(), p.mag.cview(), {}, s, faithful, q.bwv()).ok());
  int ones = 0, twos = 0, gated = 0;
  for (int d = 0; d < kNumDirections; ++d) {
    const double side = kKirschSideThetaQ13[d] / 8192.0;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const double t = th.at(x, y) / 8192.0;
        const double c = std::cos(t - side);  // > 0: the gradient points to the 5-side
        const double off = std::acos(std::min(1.0, std::fabs(c)));  // orientation error
        if (std::fabs(off - M_PI / 6) < 1e-3 || std::fabs(c) < 1e-3) continue;  // at a boundary
        int expect = q.bw[d].at(x, y) == 0 ? 0 : (c > 0 ? 1 : 2);
        if (expect != 0 && off > M_PI / 6) expect = 0, ++gated;
        ASSERT_EQ(p.bw[d].at(x, y), expect) << d << " " << x << "," << y << " theta " << t;
        ones += expect == 1, twos += expect == 2;
      }
  }
  EXPECT_GT(ones, 0);
  EXPECT_GT(twos, 0);
  EXPECT_GT(gated, 0);
  // Without theta the split is refused, not guessed.
  EXPECT_FALSE(binarize(p.kv(), p.mag.cview(), {}, s, split, p.bwv()).ok());
}

// The per-pixel codes binarize computes are OrientationCodes' table (the rule written out) at
// every theta in [-pi, pi] and beyond it (clamped), for gates from off to pi/2, with and without
// the polarity split, through the row kernel's vectorized body and its tail.
TEST(Binarize, PerPixelCodesEqualTheTable) {
  const int span = 2 * kQ13Pi + 1 + 2 * 40;  // every theta, and 40 values past each end
  const int w = 1031, h = (span + w - 1) / w + 2;
  Planes p(w, h);
  Image<int16_t> th(w, h, 0);
  // Every pixel passes the high threshold in every plane (K above it, magnitude irrelevant).
  for (int d = 0; d < kNumDirections; ++d)
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) p.k[d].at(x, y) = 4000;
  for (int i = 0; i < span; ++i) th.at(i % w, 1 + i / w) = static_cast<int16_t>(-kQ13Pi - 40 + i);
  FrameStatistics s;
  s.valid = true;
  for (auto& d : s.direction) d.mean_q4 = 16, d.sigma_q4 = 16;  // thresholds far below 4000
  for (int32_t gate : {0, 1, 4289, 9000, kQ13HalfPi})
    for (bool split : {false, true}) {
      BinarizeOptions o;
      o.orientation_gate_q13 = static_cast<int16_t>(gate);
      o.split_polarity = split;
      o.shadow_floor_q8 = 256;
      o.contrast_floor_q8 = 256;
      for (int d = 0; d < kNumDirections; ++d) p.bw[d].resize(w, h, 0);
      ASSERT_TRUE(binarize(p.kv(), p.mag.cview(), th.cview(), s, o, p.bwv(), 2).ok());
      const OrientationCodes table(gate, split);
      for (int i = 0; i < span; ++i) {
        const int x = i % w, y = 1 + i / w;
        const uint8_t code = table.code(th.at(x, y));
        for (int d = 0; d < kNumDirections; ++d)
          ASSERT_EQ(p.bw[d].at(x, y), (code >> (2 * d)) & 3)
              << "theta " << th.at(x, y) << " gate " << gate << " split " << split << " plane " << d;
      }
    }
}

// Sparse edges, as on a frame: most vectors of the row kernel have no pixel that passes in any
// plane (where the kernels skip the codes), the others a few. The planes with the codes are the
// planes without them times OrientationCodes' table, on every pixel.
TEST(Binarize, SparseEdgesCodesAreThePlainPlanesTimesTheTable) {
  std::mt19937 rng(23);
  const int w = 1001, h = 23;
  Planes p(w, h), q(w, h);
  Image<int16_t> th(w, h, 0);
  for (int y = 1; y < h - 1; ++y)
    for (int x = 1; x < w - 1; ++x) {
      const bool edge = rng() % 61 == 0;
      for (int d = 0; d < kNumDirections; ++d)
        p.k[d].at(x, y) = static_cast<uint16_t>(edge && rng() % 2 ? 1500 + rng() % 2000 : rng() % 60);
      p.mag.at(x, y) = static_cast<int16_t>(rng() % 3000);
      th.at(x, y) = static_cast<int16_t>(static_cast<int>(rng() % 51473) - 25736);
    }
  const FrameStatistics s = computeStatistics(p.kv());
  BinarizeOptions coded;
  coded.contrast_floor_q8 = 256;
  BinarizeOptions plain = coded;
  plain.split_polarity = false;
  plain.orientation_gate_q13 = 0;
  ASSERT_TRUE(binarize(p.kv(), p.mag.cview(), th.cview(), s, coded, p.bwv()).ok());
  ASSERT_TRUE(binarize(p.kv(), p.mag.cview(), th.cview(), s, plain, q.bwv()).ok());
  const OrientationCodes table(coded.orientation_gate_q13, coded.split_polarity);
  int passing = 0;
  for (int d = 0; d < kNumDirections; ++d)
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const int expect = q.bw[d].at(x, y) ? (table.code(th.at(x, y)) >> (2 * d)) & 3 : 0;
        ASSERT_EQ(p.bw[d].at(x, y), expect) << "plane " << d << " at " << x << "," << y;
        passing += q.bw[d].at(x, y) != 0;
      }
  EXPECT_GT(passing, 100);
  EXPECT_LT(passing, w * h);
}

TEST(Binarize, InvalidStatisticsGiveEmptyPlanes) {
  std::mt19937 rng(9);
  Planes p(20, 20);
  fillRandom(&p, &rng);
  ASSERT_TRUE(binarize(p.kv(), p.mag.cview(), {}, FrameStatistics(), faithful, p.bwv()).ok());
  for (int d = 0; d < kNumDirections; ++d)
    for (int y = 0; y < 20; ++y)
      for (int x = 0; x < 20; ++x) EXPECT_EQ(p.bw[d].at(x, y), 0);
}

TEST(Binarize, BadOptionsAndSizes) {
  Planes p(20, 20);
  BinarizeOptions o;
  o.k_lo_q8 = 2000;
  o.k_hi_q8 = 1000;
  EXPECT_FALSE(binarize(p.kv(), p.mag.cview(), {}, FrameStatistics(), o, p.bwv()).ok());
  Planes q(21, 20);
  EXPECT_FALSE(binarize(p.kv(), q.mag.cview(), {}, FrameStatistics(), faithful, p.bwv()).ok());
}

namespace {
// The shadow compensation's rule written out independently: the tile's brightest gray, the scale
// floor(65536 white / (gray_max 230)) clamped to [floor, 256], the low threshold scaled.
std::vector<uint32_t> expectedScales(const Image<uint8_t>& gray, uint16_t floor_q8, int* tiles_x) {
  const int w = gray.width(), h = gray.height();
  const int tx = (w + 15) / 16, ty = (h + 15) / 16;
  std::vector<int> white(static_cast<std::size_t>(tx) * ty, 0);
  int gray_max = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      int& t = white[static_cast<std::size_t>(y / 16) * tx + x / 16];
      t = std::max<int>(t, gray.at(x, y));
      gray_max = std::max<int>(gray_max, gray.at(x, y));
    }
  std::vector<uint32_t> s(white.size(), 256);
  for (std::size_t i = 0; i < s.size() && floor_q8 < 256 && gray_max > 0; ++i) {
    const uint32_t v = static_cast<uint32_t>(65536.0 * white[i] / (gray_max * 230.0));
    s[i] = std::max<uint32_t>(floor_q8, std::min<uint32_t>(256, v));
  }
  *tiles_x = tx;
  return s;
}
}  // namespace

TEST(Binarize, ShadowCompensationRulePerPixel) {
  std::mt19937 rng(17);
  for (int trial = 0; trial < 6; ++trial) {
    const int w = 40 + static_cast<int>(rng() % 120), h = 30 + static_cast<int>(rng() % 90);  // not multiples of 16
    Planes p(w, h);
    fillRandom(&p, &rng);
    // Gray with a light level per 16 x 16 tile, some tiles deep in shadow.
    Image<uint8_t> gray(w, h);
    std::vector<int> level(static_cast<std::size_t>((w + 15) / 16 + 1) * ((h + 15) / 16 + 1));
    for (int& l : level) l = 20 + static_cast<int>(rng() % 236);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        gray.at(x, y) = static_cast<uint8_t>(level[static_cast<std::size_t>(y / 16) * ((w + 15) / 16 + 1) + x / 16] *
                                             (rng() % 100) / 99);
    BinarizeOptions o = faithful;
    o.shadow_floor_q8 = static_cast<uint16_t>(1 + rng() % 255);
    const FrameStatistics s = computeStatistics(p.kv(), 1, gray.cview());
    ASSERT_EQ(s.tiles_x, (w + 15) / 16);
    ASSERT_TRUE(binarize(p.kv(), p.mag.cview(), {}, s, o, p.bwv()).ok());
    // Threads change nothing; floor 256 and statistics without tiles are the frame's thresholds.
    Planes q(w, h), off(w, h), none(w, h);
    for (int d = 0; d < kNumDirections; ++d) q.k[d] = p.k[d], off.k[d] = p.k[d], none.k[d] = p.k[d];
    q.mag = off.mag = none.mag = p.mag;
    ASSERT_TRUE(binarize(q.kv(), q.mag.cview(), {}, s, o, q.bwv(), 3).ok());
    BinarizeOptions o_off = o;
    o_off.shadow_floor_q8 = 256;
    ASSERT_TRUE(binarize(off.kv(), off.mag.cview(), {}, s, o_off, off.bwv()).ok());
    ASSERT_TRUE(binarize(none.kv(), none.mag.cview(), {}, computeStatistics(p.kv()), o, none.bwv()).ok());
    int tiles_x = 0;
    const std::vector<uint32_t> scale = expectedScales(gray, o.shadow_floor_q8, &tiles_x);
    long lowered = 0, more = 0;
    for (int d = 0; d < kNumDirections; ++d) {
      const uint64_t t_lo = thresholdQ4(s.direction[d], o.k_lo_q8), t_hi = thresholdQ4(s.direction[d], o.k_hi_q8);
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          const uint32_t sc = scale[static_cast<std::size_t>(y / 16) * tiles_x + x / 16];
          const uint64_t k16 = uint64_t{p.k[d].at(x, y)} * 16;
          const bool expect = k16 > t_hi || (k16 > ((t_lo * sc) >> 8) && p.mag.at(x, y) > o.t_mag_q13);
          ASSERT_EQ(p.bw[d].at(x, y), expect ? 1 : 0) << d << " " << x << "," << y << " scale " << sc;
          ASSERT_EQ(q.bw[d].at(x, y), p.bw[d].at(x, y));
          ASSERT_EQ(none.bw[d].at(x, y), off.bw[d].at(x, y));
          // Thresholds only fall: every pixel set without the compensation stays set.
          ASSERT_GE(p.bw[d].at(x, y), off.bw[d].at(x, y));
          lowered += sc < 256;
          more += p.bw[d].at(x, y) > off.bw[d].at(x, y);
        }
    }
    EXPECT_GT(lowered, 0);
    EXPECT_GT(more, 0);
  }
  BinarizeOptions bad;
  bad.shadow_floor_q8 = 0;
  EXPECT_FALSE(checkBinarizeOptions(bad).ok());
  bad.shadow_floor_q8 = 257;
  EXPECT_FALSE(checkBinarizeOptions(bad).ok());
}

// The contrast compensation: the magnitude gate scales with the frame's gray range,
// floor(65536 (max - min) / (255 * 230)) clamped to [floor, 256], and nothing else changes;
// checked pixel by pixel against the rule written out here, on gray images of random ranges.
TEST(Binarize, ContrastCompensationRulePerPixel) {
  std::mt19937 rng(23);
  long lowered_frames = 0;
  for (int trial = 0; trial < 8; ++trial) {
    const int w = 40 + static_cast<int>(rng() % 100), h = 30 + static_cast<int>(rng() % 70);
    Planes p(w, h);
    fillRandom(&p, &rng);
    const int lo = static_cast<int>(rng() % 120), hi = lo + 5 + static_cast<int>(rng() % (251 - lo));
    Image<uint8_t> gray(w, h);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) gray.at(x, y) = static_cast<uint8_t>(lo + rng() % (hi - lo + 1));
    gray.at(1, 1) = static_cast<uint8_t>(lo), gray.at(w - 2, h - 2) = static_cast<uint8_t>(hi);
    BinarizeOptions o = faithful;
    o.shadow_floor_q8 = 256;
    o.contrast_floor_q8 = static_cast<uint16_t>(1 + rng() % 200);
    const FrameStatistics s = computeStatistics(p.kv(), 1, gray.cview());
    ASSERT_EQ(s.gray_min, lo);
    ASSERT_EQ(s.gray_max, hi);
    const uint32_t scale = std::clamp<uint32_t>(static_cast<uint32_t>((hi - lo) * 65536 / (255 * 230)), o.contrast_floor_q8, 256);
    ASSERT_EQ(contrastScaleQ8(s, o.contrast_floor_q8), scale);
    lowered_frames += scale < 256;
    const int32_t gate = (int32_t{o.t_mag_q13} * static_cast<int32_t>(scale)) >> 8;
    ASSERT_TRUE(binarize(p.kv(), p.mag.cview(), {}, s, o, p.bwv()).ok());
    Planes q(w, h), off(w, h);
    for (int d = 0; d < kNumDirections; ++d) q.k[d] = p.k[d], off.k[d] = p.k[d];
    q.mag = off.mag = p.mag;
    ASSERT_TRUE(binarize(q.kv(), q.mag.cview(), {}, s, o, q.bwv(), 3).ok());
    BinarizeOptions o_off = o;
    o_off.contrast_floor_q8 = 256;
    ASSERT_TRUE(binarize(off.kv(), off.mag.cview(), {}, s, o_off, off.bwv()).ok());
    for (int d = 0; d < kNumDirections; ++d) {
      const uint64_t t_lo = thresholdQ4(s.direction[d], o.k_lo_q8), t_hi = thresholdQ4(s.direction[d], o.k_hi_q8);
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          const uint64_t k16 = uint64_t{p.k[d].at(x, y)} * 16;
          const bool expect = k16 > t_hi || (k16 > t_lo && p.mag.at(x, y) > gate);
          ASSERT_EQ(p.bw[d].at(x, y), expect ? 1 : 0) << d << " " << x << "," << y << " scale " << scale;
          ASSERT_EQ(q.bw[d].at(x, y), p.bw[d].at(x, y));
          ASSERT_GE(p.bw[d].at(x, y), off.bw[d].at(x, y));  // the gate only falls
        }
    }
  }
  EXPECT_GT(lowered_frames, 0);
  // Statistics without a gray image keep the gate.
  EXPECT_EQ(contrastScaleQ8(FrameStatistics(), 64), 256u);
  BinarizeOptions bad;
  bad.contrast_floor_q8 = 0;
  EXPECT_FALSE(checkBinarizeOptions(bad).ok());
  bad.contrast_floor_q8 = 257;
  EXPECT_FALSE(checkBinarizeOptions(bad).ok());
}
