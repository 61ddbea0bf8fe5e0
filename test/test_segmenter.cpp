// Tests of stage 5 `segmenter` (thesis 2.4, 4.3.4.3, Fig. 7.2): the single-pass streaming CCA
// against the two-pass flood-fill oracle (test/support/segment_oracle.h) on random and structured
// planes, capacities, overflow, min_pixels, reuse and bad input.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <iostream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "ravven_tag/fixed_point.h"
#include "ravven_tag/image.h"
#include "ravven_tag/segmenter.h"
#include "support/segment_oracle.h"

namespace ravven_tag {
namespace {

// A binary plane and a theta plane of the same size, optionally with row padding. The padding of
// the binary plane is filled with 0xFF so that a read past the row end would show up as
// foreground.
struct Planes {
  int width = 0;
  int height = 0;
  int stride = 0;
  std::vector<uint8_t> bw;
  std::vector<int16_t> theta;

  Planes(int w, int h, int pad = 0) : width(w), height(h), stride(w + pad) {
    bw.assign(static_cast<std::size_t>(stride) * h, 0);
    theta.assign(static_cast<std::size_t>(stride) * h, 0);
    for (int y = 0; y < h; ++y) {
      for (int x = w; x < stride; ++x) bw[y * stride + x] = 0xFF;
    }
  }
  void set(int x, int y, uint8_t v = 1) {
    if (x >= 0 && y >= 0 && x < width && y < height) bw[y * stride + x] = v;
  }
  uint8_t get(int x, int y) const { return bw[y * stride + x]; }
  void randomTheta(std::mt19937* rng) {
    std::uniform_int_distribution<int> d(-kQ13Pi, kQ13Pi);
    for (int y = 0; y < height; ++y) {
      for (int x = 0; x < width; ++x) theta[y * stride + x] = static_cast<int16_t>(d(*rng));
    }
  }
  // Theta that encodes the position, so a feature point taken from the wrong pixel shows.
  void positionTheta() {
    for (int y = 0; y < height; ++y) {
      for (int x = 0; x < width; ++x)
        theta[y * stride + x] = static_cast<int16_t>((y * 131 + x) % 25000);
    }
  }
  ImageView<const uint8_t> bwView() const {
    return ImageView<const uint8_t>(bw.data(), width, height, stride);
  }
  ImageView<const int16_t> thetaView() const {
    return ImageView<const int16_t>(theta.data(), width, height, stride);
  }
  uint32_t foreground() const {
    uint32_t n = 0;
    for (int y = 0; y < height; ++y) {
      for (int x = 0; x < width; ++x) n += get(x, y) != 0;
    }
    return n;
  }
};

std::string describe(const Planes& p, const std::string& what) {
  std::ostringstream os;
  os << what << " (" << p.width << "x" << p.height << ", stride " << p.stride << ")";
  return os.str();
}

// Structural checks that hold for any output, capacities included.
::testing::AssertionResult wellFormed(const SegmentList& s, const Planes& p, Direction d,
                                      const SegmenterOptions& o) {
  if (s.segments.size() != s.features.size()) {
    return ::testing::AssertionFailure() << "segments and features not parallel";
  }
  if (static_cast<int>(s.segments.size()) > o.segment_capacity) {
    return ::testing::AssertionFailure() << "more segments than segment_capacity";
  }
  for (std::size_t i = 0; i < s.features.size(); ++i) {
    const BlobFeatures& f = s.features[i];
    if (!(s.segments[i] == segmentFromFeatures(f, d))) {
      return ::testing::AssertionFailure() << "segment " << i << " is not segmentFromFeatures";
    }
    if (static_cast<int64_t>(f.pixel_count) < std::max(o.min_pixels, 1)) {
      return ::testing::AssertionFailure() << "blob " << i << " below min_pixels";
    }
    for (const FeaturePoint* q : {&f.min_x, &f.max_x, &f.min_y, &f.max_y}) {
      if (q->x >= p.width || q->y >= p.height) {
        return ::testing::AssertionFailure() << "blob " << i << " point outside the image";
      }
      if (p.get(q->x, q->y) == 0) {
        return ::testing::AssertionFailure() << "blob " << i << " point on background";
      }
      if (q->theta_q13 != p.theta[q->y * p.stride + q->x]) {
        return ::testing::AssertionFailure() << "blob " << i << " theta not from its pixel";
      }
    }
    if (f.min_x.x > f.max_x.x || f.min_y.y > f.max_y.y || f.min_y.y > f.min_x.y ||
        f.min_y.y > f.max_x.y || f.max_y.y < f.min_x.y || f.max_y.y < f.max_x.y ||
        f.min_x.x > f.min_y.x || f.min_x.x > f.max_y.x || f.max_x.x < f.min_y.x ||
        f.max_x.x < f.max_y.x) {
      return ::testing::AssertionFailure() << "blob " << i << " extrema inconsistent";
    }
    if (i > 0) {
      const BlobFeatures& e = s.features[i - 1];
      const int64_t ki = static_cast<int64_t>(f.max_y.y) << 32 | (f.min_y.y * p.width + f.min_y.x);
      const int64_t ke = static_cast<int64_t>(e.max_y.y) << 32 | (e.min_y.y * p.width + e.min_y.x);
      if (ke >= ki) return ::testing::AssertionFailure() << "blob " << i << " out of order";
    }
  }
  return ::testing::AssertionSuccess();
}

// Runs `seg` on `p` and compares with the oracle; false (with a failure recorded) on mismatch.
bool matchesOracle(Segmenter* seg, const Planes& p, Direction d, const SegmenterOptions& o,
                   const std::string& what) {
  SegmentList got;
  const Status st = seg->run(p.bwView(), p.thetaView(), d, o, &got);
  if (!st.ok()) {
    ADD_FAILURE() << describe(p, what) << ": run failed: " << st.toString();
    return false;
  }
  const SegmentList want = oracle::segment(p.bwView(), p.thetaView(), d, o);
  const std::string diff = oracle::difference(got, want);
  if (!diff.empty()) {
    ADD_FAILURE() << describe(p, what) << ": " << diff;
    EXPECT_EQ(got.features, want.features);
    EXPECT_EQ(got.segments, want.segments);
    return false;
  }
  const ::testing::AssertionResult wf = wellFormed(got, p, d, o);
  if (!wf) {
    ADD_FAILURE() << describe(p, what) << ": " << wf.message();
    return false;
  }
  return true;
}

Direction directionOf(int i) { return static_cast<Direction>(i % kNumDirections); }

// ---- segmentFromFeatures ------------------------------------------------------------------------

FeaturePoint pt(int x, int y, int th = 0) {
  FeaturePoint p;
  p.x = static_cast<uint16_t>(x);
  p.y = static_cast<uint16_t>(y);
  p.theta_q13 = static_cast<int16_t>(th);
  return p;
}

TEST(SegmentFromFeatures, SinglePixelUsesFirstPair) {
  BlobFeatures f;
  f.min_x = f.max_x = f.min_y = f.max_y = pt(5, 7, 123);
  f.pixel_count = 1;
  const LineSegment s = segmentFromFeatures(f, Direction::kW);
  EXPECT_EQ(s.x0, 5);
  EXPECT_EQ(s.y0, 7);
  EXPECT_EQ(s.x1, 5);
  EXPECT_EQ(s.y1, 7);
  EXPECT_EQ(s.theta_q13, 123);
  EXPECT_EQ(s.direction, Direction::kW);
}

TEST(SegmentFromFeatures, LongestPairAndTies) {
  BlobFeatures f;
  // Horizontal bar: min_x and max_x far apart, the y points on top of min_x.
  f.min_x = pt(0, 3, 1);
  f.max_x = pt(9, 3, 2);
  f.min_y = pt(0, 3, 3);
  f.max_y = pt(0, 3, 4);
  LineSegment s = segmentFromFeatures(f, Direction::kN);
  // (minX,maxX) = 9, (maxX,minY) = 9, (maxX,maxY) = 9: the first wins.
  EXPECT_EQ(s, (LineSegment{0, 3, 9, 3, 2, Direction::kN}));

  // Vertical: (minY,maxY) longest, last in the order.
  f.min_x = pt(4, 2, 10);
  f.max_x = pt(5, 2, 11);
  f.min_y = pt(4, 0, 12);
  f.max_y = pt(4, 20, 13);
  s = segmentFromFeatures(f, Direction::kSW);
  // (minX,maxY) = 18, (maxX,maxY) = 19, (minY,maxY) = 20.
  EXPECT_EQ(s, (LineSegment{4, 0, 4, 20, 11, Direction::kSW}));

  // (minX,minY) strictly longest.
  f.min_x = pt(0, 10);
  f.max_x = pt(3, 0);
  f.min_y = pt(3, 0);
  f.max_y = pt(1, 11);
  s = segmentFromFeatures(f, Direction::kNW);
  // (minX,maxX)=13, (minX,minY)=13, (minX,maxY)=2, (maxX,minY)=0, (maxX,maxY)=13, (minY,maxY)=13.
  EXPECT_EQ(s.x0, 0);
  EXPECT_EQ(s.y0, 10);
  EXPECT_EQ(s.x1, 3);
  EXPECT_EQ(s.y1, 0);
  f.max_x = pt(2, 1);  // now (minX,minY)=13 beats (minX,maxX)=11
  s = segmentFromFeatures(f, Direction::kNW);
  EXPECT_EQ(s.x0, 0);
  EXPECT_EQ(s.y0, 10);
  EXPECT_EQ(s.x1, 3);
  EXPECT_EQ(s.y1, 0);
}

// ---- random planes against the oracle -----------------------------------------------------------

TEST(Segmenter, RandomPlanesMatchOracle) {
  Segmenter seg;  // one object for all: also exercises reuse across sizes
  int checked = 0;
  for (int i = 0; i < 1200; ++i) {
    const uint32_t seed = 1000 + i;
    std::mt19937 rng(seed);
    int w = std::uniform_int_distribution<int>(1, 200)(rng);
    int h = std::uniform_int_distribution<int>(1, 150)(rng);
    if (i % 10 == 0) w = 1;
    if (i % 10 == 1) h = 1;
    if (i % 97 == 0) w = h = 1;
    if (i % 10 == 2) {  // small planes hit the corner cases more often
      w = std::uniform_int_distribution<int>(1, 12)(rng);
      h = std::uniform_int_distribution<int>(1, 12)(rng);
    }
    const double density = std::uniform_real_distribution<double>(0.01, 0.9)(rng);
    const int pad = i % 3 == 0 ? std::uniform_int_distribution<int>(1, 9)(rng) : 0;
    Planes p(w, h, pad);
    std::bernoulli_distribution on(density);
    // Two of three planes binary (value 1); every third carries the two polarities 1 and 2,
    // which connect only to their own value.
    std::uniform_int_distribution<int> value(1, i % 3 == 1 ? 2 : 1);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        if (on(rng)) p.set(x, y, static_cast<uint8_t>(value(rng)));
      }
    }
    p.randomTheta(&rng);
    std::ostringstream what;
    what << "random seed " << seed << " density " << density;
    if (!matchesOracle(&seg, p, directionOf(i), SegmenterOptions(), what.str())) return;
    ++checked;
  }
  EXPECT_EQ(checked, 1200);
}

// Random rectangles and lines: fewer, larger blobs with many ties on the extrema.
TEST(Segmenter, RandomShapesMatchOracle) {
  Segmenter seg;
  for (int i = 0; i < 300; ++i) {
    const uint32_t seed = 50000 + i;
    std::mt19937 rng(seed);
    const int w = std::uniform_int_distribution<int>(1, 200)(rng);
    const int h = std::uniform_int_distribution<int>(1, 150)(rng);
    Planes p(w, h, i % 2);
    const int shapes = std::uniform_int_distribution<int>(1, 40)(rng);
    for (int s = 0; s < shapes; ++s) {
      const int x0 = std::uniform_int_distribution<int>(0, w - 1)(rng);
      const int y0 = std::uniform_int_distribution<int>(0, h - 1)(rng);
      const int kind = std::uniform_int_distribution<int>(0, 2)(rng);
      if (kind == 0) {  // filled rectangle
        const int rw = std::uniform_int_distribution<int>(1, 20)(rng);
        const int rh = std::uniform_int_distribution<int>(1, 20)(rng);
        for (int y = y0; y < y0 + rh; ++y) {
          for (int x = x0; x < x0 + rw; ++x) p.set(x, y);
        }
      } else if (kind == 1) {  // rectangle outline
        const int rw = std::uniform_int_distribution<int>(2, 30)(rng);
        const int rh = std::uniform_int_distribution<int>(2, 30)(rng);
        for (int x = x0; x < x0 + rw; ++x) p.set(x, y0), p.set(x, y0 + rh - 1);
        for (int y = y0; y < y0 + rh; ++y) p.set(x0, y), p.set(x0 + rw - 1, y);
      } else {  // 4-connected random walk
        int x = x0, y = y0;
        const int steps = std::uniform_int_distribution<int>(1, 120)(rng);
        for (int k = 0; k < steps; ++k) {
          p.set(x, y);
          switch (std::uniform_int_distribution<int>(0, 3)(rng)) {
            case 0:
              ++x;
              break;
            case 1:
              --x;
              break;
            case 2:
              ++y;
              break;
            default:
              --y;
              break;
          }
        }
      }
    }
    p.randomTheta(&rng);
    if (!matchesOracle(&seg, p, directionOf(i), SegmenterOptions(),
                       "random shapes seed " + std::to_string(seed))) {
      return;
    }
  }
}

// ---- structured shapes --------------------------------------------------------------------------

struct Shape {
  std::string name;
  Planes planes;
};

std::vector<Shape> structuredShapes() {
  std::vector<Shape> v;
  auto add = [&v](const std::string& name, Planes p) {
    p.positionTheta();
    v.push_back({name, std::move(p)});
  };
  {
    Planes p(60, 40);
    for (int x = 0; x < 60; ++x) p.set(x, 0), p.set(x, 39), p.set(x, 17);
    for (int x = 5; x < 23; ++x) p.set(x, 5);
    add("horizontal lines", p);
  }
  {
    Planes p(40, 60);
    for (int y = 0; y < 60; ++y) p.set(0, y), p.set(39, y), p.set(20, y);
    for (int y = 10; y < 30; ++y) p.set(7, y);
    add("vertical lines", p);
  }
  {
    Planes p(50, 50);
    for (int k = 0; k < 49; ++k) p.set(k, k), p.set(k + 1, k);  // down-right staircase
    add("staircase down-right", p);
  }
  {
    Planes p(50, 50);
    for (int k = 0; k < 49; ++k) p.set(49 - k, k), p.set(48 - k, k);  // down-left staircase
    add("staircase down-left", p);
  }
  {
    Planes p(31, 31);
    for (int k = 0; k < 31; ++k) p.set(k, k), p.set(30 - k, k);  // 8-connected only: all separate
    add("8-connected diagonals", p);
  }
  for (int size : {7, 8, 21, 40, 63}) {
    // Square spiral of width 1 with 1-pixel gaps between its turns, walking inwards.
    Planes p(size, size);
    int x0 = 0, y0 = 0, x1 = size - 1, y1 = size - 1;
    while (x0 <= x1 && y0 <= y1) {
      for (int x = x0; x <= x1; ++x) p.set(x, y0);
      for (int y = y0; y <= y1; ++y) p.set(x1, y);
      if (y1 > y0) {
        for (int x = x0; x <= x1; ++x) p.set(x, y1);
      }
      if (x0 + 2 <= x1) {
        for (int y = y0 + 2; y <= y1; ++y) p.set(x0, y);
      }
      x0 += 2;
      y0 += 2;
      x1 -= 2;
      y1 -= 2;
      if (x0 <= x1) p.set(x0 - 1, y0);  // joins the next turn
    }
    add("spiral " + std::to_string(size), p);
  }
  for (int gap : {1, 2, 3}) {
    // Comb: teeth that only merge on the last row, and the upside-down comb.
    Planes p(61, 30), q(61, 30);
    for (int x = 0; x < 61; x += gap + 1) {
      for (int y = 0; y < 29; ++y) p.set(x, y), q.set(x, y + 1);
    }
    for (int x = 0; x < 61; ++x) p.set(x, 29), q.set(x, 0);
    add("comb gap " + std::to_string(gap), p);
    add("upside-down comb gap " + std::to_string(gap), q);
  }
  {
    // Teeth of different lengths under the bar: the bottom ends finish at different rows.
    Planes p(40, 45);
    for (int x = 0; x < 40; ++x) p.set(x, 0);
    for (int x = 0; x < 40; x += 2) {
      for (int y = 1; y < 1 + x; ++y) p.set(x, y);
    }
    add("ragged upside-down comb", p);
  }
  {
    // Teeth that start later the further left they are, then a bottom bar: the merges on the bar
    // go from new (left) labels to old (right) ones, i.e. right to left in age.
    Planes p(41, 30), q(41, 30);
    for (int t = 0; t < 20; ++t) {
      for (int y = 20 - t; y < 29; ++y) p.set(2 * t, y);
      for (int y = t; y < 29; ++y) q.set(2 * t, y);
    }
    for (int x = 0; x < 41; ++x) p.set(x, 29), q.set(x, 29);
    add("teeth merge right-to-left", p);
    add("teeth merge left-to-right", q);
  }
  {
    // Staircases that step up to the right, joined at the bottom-left: each row merges a new
    // right-hand label into the left-hand one.
    Planes p(40, 40);
    for (int k = 0; k < 20; ++k) {
      for (int y = 39 - 2 * k; y < 40; ++y) p.set(2 * k, y);
      p.set(2 * k + 1, 39);
    }
    add("staircase merge", p);
  }
  {
    Planes p(30, 20);  // U
    for (int y = 0; y < 20; ++y) p.set(3, y), p.set(26, y);
    for (int x = 3; x <= 26; ++x) p.set(x, 19);
    add("U", p);
  }
  {
    Planes p(41, 20);  // W
    for (int y = 0; y < 20; ++y) p.set(0, y), p.set(20, y), p.set(40, y);
    for (int x = 0; x <= 40; ++x) p.set(x, 19);
    for (int y = 0; y < 10; ++y) p.set(10, y), p.set(30, y);
    for (int x = 10; x <= 30; ++x) p.set(x, 10);
    add("W", p);
  }
  {
    Planes p(41, 41);  // nested Us, each closed at its own bottom
    for (int k = 0; k < 10; ++k) {
      const int x0 = 2 * k, x1 = 40 - 2 * k, y1 = 40 - 2 * k;
      for (int y = 0; y <= y1; ++y) p.set(x0, y), p.set(x1, y);
      for (int x = x0; x <= x1; ++x) p.set(x, y1);
    }
    add("nested U", p);
  }
  {
    Planes p(41, 41);  // nested upside-down Us (∩)
    for (int k = 0; k < 10; ++k) {
      const int x0 = 2 * k, x1 = 40 - 2 * k, y0 = 2 * k;
      for (int y = y0; y < 41; ++y) p.set(x0, y), p.set(x1, y);
      for (int x = x0; x <= x1; ++x) p.set(x, y0);
    }
    add("nested n", p);
  }
  for (int size : {1, 2, 7, 8, 9, 33}) {
    Planes p(size, size + 1);
    for (int y = 0; y < size + 1; ++y) {
      for (int x = 0; x < size; ++x) {
        if ((x + y) % 2 == 0) p.set(x, y);
      }
    }
    add("checkerboard " + std::to_string(size), p);
  }
  for (auto wh : {std::pair<int, int>{1, 1}, {1, 50}, {50, 1}, {17, 9}, {200, 150}}) {
    Planes full(wh.first, wh.second, 3), empty(wh.first, wh.second, 3);
    for (int y = 0; y < wh.second; ++y) {
      for (int x = 0; x < wh.first; ++x) full.set(x, y, 255);
    }
    add("full " + std::to_string(wh.first) + "x" + std::to_string(wh.second), full);
    add("empty " + std::to_string(wh.first) + "x" + std::to_string(wh.second), empty);
  }
  return v;
}

TEST(Segmenter, StructuredShapesMatchOracle) {
  Segmenter seg;
  for (const Shape& s : structuredShapes()) {
    for (int d = 0; d < kNumDirections; ++d) {
      EXPECT_TRUE(matchesOracle(&seg, s.planes, directionOf(d), SegmenterOptions(), s.name));
    }
  }
}

TEST(Segmenter, StructuredShapesKnownAnswers) {
  Segmenter seg;
  SegmentList out;
  SegmenterOptions every_blob;  // the known answers count every blob, single pixels too
  every_blob.min_pixels = 1;
  for (const Shape& s : structuredShapes()) {
    ASSERT_TRUE(
        seg.run(s.planes.bwView(), s.planes.thetaView(), Direction::kN, every_blob, &out)
            .ok());
    if (s.name.rfind("spiral", 0) == 0 || s.name.rfind("comb", 0) == 0 ||
        s.name.rfind("upside-down comb", 0) == 0 || s.name.rfind("teeth", 0) == 0 ||
        s.name == "U" || s.name == "W" || s.name == "staircase merge" ||
        s.name.rfind("staircase down", 0) == 0 || s.name.rfind("full", 0) == 0 ||
        s.name == "ragged upside-down comb") {
      EXPECT_EQ(out.segments.size(), 1u) << s.name;
      if (!out.features.empty()) {
        EXPECT_EQ(out.features[0].pixel_count, s.planes.foreground()) << s.name;
      }
    } else if (s.name.rfind("checkerboard", 0) == 0 || s.name == "8-connected diagonals") {
      EXPECT_EQ(out.segments.size(), s.planes.foreground()) << s.name;
    } else if (s.name.rfind("empty", 0) == 0) {
      EXPECT_TRUE(out.segments.empty()) << s.name;
    } else if (s.name == "nested U" || s.name == "nested n") {
      EXPECT_EQ(out.segments.size(), 10u) << s.name;
    } else if (s.name == "horizontal lines" || s.name == "vertical lines") {
      EXPECT_EQ(out.segments.size(), 4u) << s.name;
    }
  }
  // A full frame gives its corners: min_x = (0,0), max_x = (w-1,0), min_y = (0,0),
  // max_y = (0,h-1); the longest pair is (maxX,maxY).
  Planes p(17, 9);
  for (int y = 0; y < 9; ++y) {
    for (int x = 0; x < 17; ++x) p.set(x, y);
  }
  ASSERT_TRUE(seg.run(p.bwView(), p.thetaView(), Direction::kNW, SegmenterOptions(), &out).ok());
  ASSERT_EQ(out.features.size(), 1u);
  EXPECT_EQ(out.features[0].min_x, pt(0, 0));
  EXPECT_EQ(out.features[0].max_x, pt(16, 0));
  EXPECT_EQ(out.features[0].min_y, pt(0, 0));
  EXPECT_EQ(out.features[0].max_y, pt(0, 8));
  EXPECT_EQ(out.features[0].pixel_count, 153u);
  EXPECT_EQ(out.segments[0], (LineSegment{16, 0, 0, 8, 0, Direction::kNW}));
}

// ---- capacities ---------------------------------------------------------------------------------

TEST(Segmenter, SmallCapacitiesMatchModelAndStayWellFormed) {
  Segmenter seg;
  for (int i = 0; i < 600; ++i) {
    const uint32_t seed = 90000 + i;
    std::mt19937 rng(seed);
    const int w = std::uniform_int_distribution<int>(1, 80)(rng);
    const int h = std::uniform_int_distribution<int>(1, 60)(rng);
    const double density = std::uniform_real_distribution<double>(0.01, 0.9)(rng);
    Planes p(w, h, i % 2);
    std::bernoulli_distribution on(density);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        if (on(rng)) p.set(x, y);
      }
    }
    p.randomTheta(&rng);
    SegmenterOptions o;
    o.label_capacity = std::uniform_int_distribution<int>(1, 8)(rng);
    o.segment_capacity = std::uniform_int_distribution<int>(0, 6)(rng);
    o.min_pixels = std::uniform_int_distribution<int>(0, 3)(rng);
    std::ostringstream what;
    what << "capacity seed " << seed << " labels " << o.label_capacity << " segments "
         << o.segment_capacity << " min_pixels " << o.min_pixels;
    if (!matchesOracle(&seg, p, directionOf(i), o, what.str())) return;

    // Every foreground pixel is either in exactly one blob or dropped.
    SegmenterOptions all = o;
    all.segment_capacity = 65535;
    all.min_pixels = 1;
    SegmentList full, capped;
    ASSERT_TRUE(seg.run(p.bwView(), p.thetaView(), Direction::kN, all, &full).ok());
    uint64_t pixels = full.dropped_pixels;
    for (const BlobFeatures& f : full.features) pixels += f.pixel_count;
    EXPECT_EQ(pixels, p.foreground()) << what.str();
    EXPECT_EQ(full.segment_overflow, 0u);
    // A smaller segment capacity keeps a prefix and counts the rest.
    all.segment_capacity = o.segment_capacity;
    ASSERT_TRUE(seg.run(p.bwView(), p.thetaView(), Direction::kN, all, &capped).ok());
    ASSERT_LE(capped.segments.size(), full.segments.size());
    EXPECT_EQ(capped.segments.size() + capped.segment_overflow, full.segments.size()) << what.str();
    EXPECT_EQ(capped.dropped_pixels, full.dropped_pixels);
    for (std::size_t k = 0; k < capped.segments.size(); ++k) {
      EXPECT_EQ(capped.features[k], full.features[k]) << what.str();
    }
    EXPECT_TRUE(wellFormed(capped, p, Direction::kN, all)) << what.str();
  }
}

TEST(Segmenter, LabelCapacityAtFullWidth) {
  // 1024 isolated pixels on row 0 of a 2048-wide plane and 1000 labels: the last 24 are dropped.
  Planes p(2048, 2);
  for (int x = 0; x < 2048; x += 2) p.set(x, 0);
  p.positionTheta();
  SegmenterOptions o;
  o.min_pixels = 1;  // single-pixel blobs
  o.label_capacity = 1000;
  Segmenter seg;
  SegmentList out;
  ASSERT_TRUE(seg.run(p.bwView(), p.thetaView(), Direction::kN, o, &out).ok());
  EXPECT_EQ(out.segments.size(), 1000u);
  EXPECT_EQ(out.dropped_pixels, 24u);
  EXPECT_EQ(out.segment_overflow, 0u);
  ASSERT_FALSE(out.features.empty());
  EXPECT_EQ(out.features.back().min_y, pt(1998, 0, 1998));
  EXPECT_TRUE(matchesOracle(&seg, p, Direction::kN, o, "label capacity at full width"));
  o.label_capacity = 1;  // one label: a new blob only once the previous one has finished
  EXPECT_TRUE(matchesOracle(&seg, p, Direction::kN, o, "one label"));
}

// ---- segment overflow ---------------------------------------------------------------------------

Planes isolatedPixels(int n) {
  // 256x128 with a grid of spacing 2 in both axes: 128 * 64 = 8192 slots, filled in raster order.
  Planes p(256, 128);
  int placed = 0;
  for (int y = 0; y < 128 && placed < n; y += 2) {
    for (int x = 0; x < 256 && placed < n; x += 2, ++placed) p.set(x, y);
  }
  p.positionTheta();
  return p;
}

TEST(Segmenter, SegmentOverflow) {
  EXPECT_EQ(SegmenterOptions().segment_capacity, kDefaultSegmentCapacity);
  EXPECT_EQ(kDefaultSegmentCapacity, 4096);
  Segmenter seg;
  // The default (4096, list layout 1's regions) and the thesis's results BRAM (2048, layout 0).
  for (const int cap : {kDefaultSegmentCapacity, kSegmentCapacity}) {
    for (const int n : {cap - 1, cap, cap + 1, cap + 952, 2 * cap}) {
      const Planes p = isolatedPixels(n);
      ASSERT_EQ(p.foreground(), static_cast<uint32_t>(n));
      SegmentList out;
      SegmenterOptions every_blob;  // single-pixel blobs
      every_blob.min_pixels = 1;
      every_blob.segment_capacity = cap;
      ASSERT_TRUE(seg.run(p.bwView(), p.thetaView(), Direction::kW, every_blob, &out).ok());
      EXPECT_EQ(out.segments.size(), static_cast<std::size_t>(std::min(n, cap)));
      EXPECT_EQ(out.features.size(), out.segments.size());
      EXPECT_EQ(out.segment_overflow, static_cast<uint32_t>(std::max(0, n - cap))) << n << " blobs, capacity " << cap;
      EXPECT_EQ(out.dropped_pixels, 0u);
      // The kept blobs are the first `cap` in raster order.
      for (std::size_t i = 0; i < out.segments.size(); ++i) {
        const int x = static_cast<int>(i % 128) * 2;
        const int y = static_cast<int>(i / 128) * 2;
        if (out.segments[i].x0 != x || out.segments[i].y0 != y) {
          ADD_FAILURE() << "blob " << i << " at " << out.segments[i].x0 << "," << out.segments[i].y0;
          break;
        }
      }
      EXPECT_TRUE(matchesOracle(&seg, p, Direction::kW, every_blob,
                                std::to_string(n) + " isolated pixels, capacity " + std::to_string(cap)));
    }
  }
}

// ---- min_pixels ---------------------------------------------------------------------------------

TEST(Segmenter, MinPixelsDropsSmallBlobsWithoutOverflow) {
  // Horizontal runs of 1 .. 10 pixels on separate rows.
  Planes p(16, 20);
  for (int n = 1; n <= 10; ++n) {
    for (int x = 0; x < n; ++x) p.set(x + 3, 2 * (n - 1));
  }
  p.positionTheta();
  Segmenter seg;
  SegmentList out;
  SegmenterOptions o;
  o.min_pixels = 5;
  ASSERT_TRUE(seg.run(p.bwView(), p.thetaView(), Direction::kN, o, &out).ok());
  ASSERT_EQ(out.segments.size(), 6u);
  EXPECT_EQ(out.segment_overflow, 0u);
  for (std::size_t i = 0; i < out.features.size(); ++i) {
    EXPECT_EQ(out.features[i].pixel_count, 5u + i);
    EXPECT_EQ(out.segments[i],
              (LineSegment{3, static_cast<uint16_t>(2 * (4 + i)), static_cast<uint16_t>(3 + 4 + i),
                       static_cast<uint16_t>(2 * (4 + i)), out.features[i].max_x.theta_q13,
                       Direction::kN}));
  }
  o.segment_capacity = 6;  // exactly enough for the kept ones: the small ones are no overflow
  ASSERT_TRUE(seg.run(p.bwView(), p.thetaView(), Direction::kN, o, &out).ok());
  EXPECT_EQ(out.segments.size(), 6u);
  EXPECT_EQ(out.segment_overflow, 0u);
  o.segment_capacity = 4;
  ASSERT_TRUE(seg.run(p.bwView(), p.thetaView(), Direction::kN, o, &out).ok());
  EXPECT_EQ(out.segments.size(), 4u);
  EXPECT_EQ(out.segment_overflow, 2u);
  o.min_pixels = 11;
  ASSERT_TRUE(seg.run(p.bwView(), p.thetaView(), Direction::kN, o, &out).ok());
  EXPECT_TRUE(out.segments.empty());
  EXPECT_EQ(out.segment_overflow, 0u);
  o.min_pixels = 0;  // same as 1
  o.segment_capacity = 2048;
  ASSERT_TRUE(seg.run(p.bwView(), p.thetaView(), Direction::kN, o, &out).ok());
  EXPECT_EQ(out.segments.size(), 10u);
  EXPECT_TRUE(matchesOracle(&seg, p, Direction::kN, o, "min_pixels 0"));
}

// ---- reuse --------------------------------------------------------------------------------------

TEST(Segmenter, ReuseMatchesFreshObject) {
  Segmenter reused;
  std::vector<std::pair<int, int>> sizes = {{200, 150}, {7, 3},    {1, 90},   {752, 48}, {64, 64},
                                            {3, 1},     {2048, 4}, {33, 120}, {200, 150}};
  for (std::size_t i = 0; i < sizes.size(); ++i) {
    std::mt19937 rng(777 + static_cast<uint32_t>(i));
    Planes p(sizes[i].first, sizes[i].second, static_cast<int>(i % 3));
    std::bernoulli_distribution on(0.45);
    for (int y = 0; y < p.height; ++y) {
      for (int x = 0; x < p.width; ++x) {
        if (on(rng)) p.set(x, y);
      }
    }
    p.randomTheta(&rng);
    SegmenterOptions o;
    if (i % 4 == 3) o.label_capacity = 5;  // capacity changes between calls too
    SegmentList a, b;
    ASSERT_TRUE(reused.run(p.bwView(), p.thetaView(), directionOf(i), o, &a).ok());
    Segmenter fresh;
    ASSERT_TRUE(fresh.run(p.bwView(), p.thetaView(), directionOf(i), o, &b).ok());
    EXPECT_EQ(oracle::difference(a, b), "") << "size " << p.width << "x" << p.height;
    EXPECT_EQ(a.segments, b.segments);
    // An error in between must not disturb the next call.
    SegmentList junk;
    EXPECT_FALSE(
        reused.run(ImageView<const uint8_t>(), p.thetaView(), Direction::kN, o, &junk).ok());
  }
}

// ---- bad input ----------------------------------------------------------------------------------

TEST(Segmenter, BadInputReturnsError) {
  Planes p(20, 10);
  p.set(3, 3);
  Segmenter seg;
  SegmentList out;
  auto fill = [&out]() {
    out.segments.assign(3, LineSegment{});
    out.features.assign(3, BlobFeatures{});
    out.dropped_pixels = 5;
    out.segment_overflow = 6;
  };
  auto expectError = [&](ImageView<const uint8_t> bw, ImageView<const int16_t> th, Direction d,
                         const SegmenterOptions& o, const char* what) {
    fill();
    const Status st = seg.run(bw, th, d, o, &out);
    EXPECT_FALSE(st.ok()) << what;
    EXPECT_FALSE(st.message.empty()) << what;
    EXPECT_TRUE(out.segments.empty() && out.features.empty()) << what;
    EXPECT_EQ(out.dropped_pixels + out.segment_overflow, 0u) << what;
  };
  const SegmenterOptions def;
  const auto bw = p.bwView();
  const auto th = p.thetaView();
  expectError(ImageView<const uint8_t>(), th, Direction::kN, def, "empty bw");
  expectError(bw, ImageView<const int16_t>(), Direction::kN, def, "empty theta");
  expectError(ImageView<const uint8_t>(bw.data, 0, 10, 20), th, Direction::kN, def, "width 0");
  expectError(ImageView<const uint8_t>(bw.data, 20, 0, 20), th, Direction::kN, def, "height 0");
  expectError(ImageView<const uint8_t>(bw.data, -5, 10, 20), th, Direction::kN, def, "width < 0");
  expectError(bw, ImageView<const int16_t>(th.data, 19, 10, 20), Direction::kN, def,
              "theta width differs");
  expectError(bw, ImageView<const int16_t>(th.data, 20, 9, 20), Direction::kN, def,
              "theta height differs");
  expectError(ImageView<const uint8_t>(bw.data, 20, 10, 19), th, Direction::kN, def,
              "bw stride < width");
  expectError(bw, ImageView<const int16_t>(th.data, 20, 10, -20), Direction::kN, def,
              "negative theta stride");
  expectError(bw, th, static_cast<Direction>(4), def, "bad direction");
  {
    std::vector<uint8_t> wide(2049 * 2, 0);
    std::vector<int16_t> wide_th(2049 * 2, 0);
    fill();
    Status st =
        seg.run(ImageView<const uint8_t>(wide.data(), 2049, 2, 2049),
                ImageView<const int16_t>(wide_th.data(), 2049, 2, 2049), Direction::kN, def, &out);
    EXPECT_EQ(st.code, StatusCode::kImageTooLarge);
    st = seg.run(ImageView<const uint8_t>(wide.data(), 2, 2049, 2),
                 ImageView<const int16_t>(wide_th.data(), 2, 2049, 2), Direction::kN, def, &out);
    EXPECT_EQ(st.code, StatusCode::kImageTooLarge);
    EXPECT_TRUE(out.segments.empty());
  }
  for (int cap : {0, -1, 65536}) {
    SegmenterOptions o;
    o.label_capacity = cap;
    expectError(bw, th, Direction::kN, o, "label_capacity");
  }
  for (int cap : {-1, 65536}) {
    SegmenterOptions o;
    o.segment_capacity = cap;
    expectError(bw, th, Direction::kN, o, "segment_capacity");
  }
  {
    SegmenterOptions o;
    o.min_pixels = -1;
    expectError(bw, th, Direction::kN, o, "min_pixels");
  }
  EXPECT_EQ(seg.run(bw, th, Direction::kN, def, nullptr).code, StatusCode::kInvalidArgument);
  // Limits that are fine.
  SegmenterOptions edge;
  edge.min_pixels = 1;
  edge.label_capacity = 65535;
  edge.segment_capacity = 0;
  ASSERT_TRUE(seg.run(bw, th, Direction::kN, edge, &out).ok());
  EXPECT_TRUE(out.segments.empty());
  EXPECT_EQ(out.segment_overflow, 1u);
  edge.label_capacity = 1;
  edge.segment_capacity = 65535;
  ASSERT_TRUE(seg.run(bw, th, Direction::kN, edge, &out).ok());
  EXPECT_EQ(out.segments.size(), 1u);
}

// ---- speed --------------------------------------------------------------------------------------

// A 752x480 plane with about 5% foreground in short random lines, as a binarized Kirsch plane.
Planes edgeLikePlane(uint32_t seed) {
  std::mt19937 rng(seed);
  Planes p(752, 480);
  const uint32_t target = 752 * 480 / 20;
  uint32_t count = 0;
  std::uniform_int_distribution<int> ux(0, 751), uy(0, 479), len(3, 20), kind(0, 3);
  while (count < target) {
    int x = ux(rng), y = uy(rng);
    const int n = len(rng), k = kind(rng);
    for (int i = 0; i < n; ++i) {
      if (x >= 0 && y >= 0 && x < 752 && y < 480 && p.get(x, y) == 0) {
        p.set(x, y);
        ++count;
      }
      switch (k) {
        case 0:
          ++x;
          break;  // horizontal
        case 1:
          ++y;
          break;  // vertical
        case 2:   // staircase down-right
          if (i % 2)
            ++y;
          else
            ++x;
          break;
        default:  // staircase down-left
          if (i % 2)
            ++y;
          else
            --x;
          break;
      }
    }
  }
  p.randomTheta(&rng);
  return p;
}

TEST(Segmenter, EdgeLikePlaneMatchesOracleAndTiming) {
  const Planes p = edgeLikePlane(2024);
  Segmenter seg;
  ASSERT_TRUE(matchesOracle(&seg, p, Direction::kN, SegmenterOptions(), "752x480 edge-like plane"));
  SegmentList out;
  const int runs = 50;
  double total_ms = 0, best_ms = 1e9;
  for (int r = 0; r < runs; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    const Status st = seg.run(p.bwView(), p.thetaView(), Direction::kN, SegmenterOptions(), &out);
    const auto t1 = std::chrono::steady_clock::now();
    ASSERT_TRUE(st.ok());
    const double ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
    total_ms += ms;
    best_ms = std::min(best_ms, ms);
  }
  std::cout << "[ timing ] Segmenter::run 752x480, " << p.foreground() << " foreground pixels ("
            << 100.0 * p.foreground() / (752.0 * 480.0) << "%), " << out.segments.size()
            << " segments: mean " << total_ms / runs << " ms, best " << best_ms << " ms over "
            << runs << " runs" << std::endl;
  ::testing::Test::RecordProperty("segmenter_mean_us", static_cast<int>(1000 * total_ms / runs));
}

}  // namespace
}  // namespace ravven_tag
