// Stage 6 `quads`: on rendered scenes every fully visible tag gives a quad whose corners match
// the ground truth (outer edge of the black border) to sub-pixel precision; the winding rule.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "ravven_tag/front_end.h"
#include "ravven_tag/quads.h"
#include "ravven_tag/sim/scene.h"
#include "support/grid_image.h"
#include <cstdlib>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

using namespace ravven_tag;

namespace {

// Smallest max-corner distance over the 4 cyclic shifts.
double quadDistance(const Quad& q, const std::array<cv::Point2d, 4>& gt) {
  double best = 1e9;
  for (int s = 0; s < 4; ++s) {
    double worst = 0;
    for (int i = 0; i < 4; ++i)
      worst = std::max(worst, std::hypot(q.p[(i + s) % 4].x - gt[i].x, q.p[(i + s) % 4].y - gt[i].y));
    best = std::min(best, worst);
  }
  return best;
}

struct Result {
  int tags = 0, found = 0;
  double sum_sq = 0;
  int corners = 0;
  size_t quads = 0;
};

Result runScene(const sim::SceneSpec& spec, bool verbose, const FrontEndOptions& options = FrontEndOptions(),
                const QuadOptions& quad_options = QuadOptions()) {
  sim::RenderedScene scene;
  Result r;
  if (!sim::renderScene(spec, &scene).ok()) return r;
  FrontEnd fe(options);
  FrontEndFrame f;
  if (!fe.process(ImageView<const uint8_t>(scene.image.data, scene.image.cols, scene.image.rows, scene.image.step),
                  PixelFormat::kMono8, &f).ok())
    return r;
  std::vector<Quad> quads;
  QuadCounters c;
  EXPECT_TRUE(findQuads(f.segments, f.gray.cview(), quad_options, &quads, &c).ok());
  r.quads = quads.size();
  if (const char* dir = std::getenv("RAVVEN_DEBUG_DIR")) {
    cv::Mat vis;
    cv::cvtColor(scene.image, vis, cv::COLOR_GRAY2BGR);
    for (const auto& l : f.segments)
      for (const auto& s : l.segments) cv::line(vis, {s.x0, s.y0}, {s.x1, s.y1}, {255, 100, 0}, 1);
    std::vector<OrientedSegment> segs;
    orientSegments(f.segments, f.gray.cview(), QuadOptions(), &segs, nullptr);
    for (const auto& s : segs)
      cv::arrowedLine(vis, {int(s.start.x), int(s.start.y)}, {int(s.end.x), int(s.end.y)}, {0, 255, 0}, 1, 8, 0, 0.2);
    for (const auto& q : quads)
      for (int i = 0; i < 4; ++i)
        cv::line(vis, {int(q.p[i].x), int(q.p[i].y)}, {int(q.p[(i + 1) % 4].x), int(q.p[(i + 1) % 4].y)}, {0, 0, 255}, 1);
    static int n = 0;
    cv::imwrite(std::string(dir) + "/quads_" + std::to_string(n) + ".png", vis);
    for (const auto& t : scene.truth) {
      cv::Rect box = cv::boundingRect(std::vector<cv::Point2f>(t.corners.begin(), t.corners.end()));
      box -= cv::Point(12, 12);
      box += cv::Size(24, 24);
      box &= cv::Rect(0, 0, vis.cols, vis.rows);
      cv::Mat crop;
      cv::resize(vis(box), crop, cv::Size(), 4, 4, cv::INTER_NEAREST);
      cv::imwrite(std::string(dir) + "/quads_" + std::to_string(n) + "_tag" + std::to_string(t.id) + ".png", crop);
    }
    ++n;
  }
  for (const auto& t : scene.truth) {
    if (!t.fully_visible || t.occluded) continue;
    ++r.tags;
    double best = 1e9;
    const Quad* bq = nullptr;
    for (const auto& q : quads) {
      const double d = quadDistance(q, t.corners);
      if (d < best) best = d, bq = &q;
    }
    if (best < 1.5) {
      ++r.found;
      for (int s = 0; s < 4; ++s) {
        double w = 0, sq = 0;
        for (int i = 0; i < 4; ++i) {
          const double dd = std::hypot(bq->p[(i + s) % 4].x - t.corners[i].x, bq->p[(i + s) % 4].y - t.corners[i].y);
          w = std::max(w, dd);
          sq += dd * dd;
        }
        if (w == best) {
          r.sum_sq += sq;
          r.corners += 4;
          break;
        }
      }
    } else if (verbose) {
      std::printf("[quads] missed tag %d at %.2f m (best quad %.1f px away); segments %u used %u merged %u loops %u quads %u rejected %u\n",
                  t.id, t.tvec[2], best, c.segments_in, c.segments_used, c.segments_merged, c.loops, c.quads, c.rejected);
    }
  }
  return r;
}

}  // namespace

TEST(Quads, DemoSceneTagsAllFound) {
  const Result r = runScene(sim::defaultDemoScene(), true);
  std::printf("[quads] demo scene: %d/%d tags, %zu quads, corner RMS %.3f px\n", r.found, r.tags, r.quads,
              std::sqrt(r.sum_sq / std::max(1, r.corners)));
  EXPECT_EQ(r.found, r.tags);
  EXPECT_LT(std::sqrt(r.sum_sq / std::max(1, r.corners)), 0.5);
}

sim::SceneSpec sweepScene(int i) {
  sim::SceneSpec spec;
  spec.blur_sigma_px = 0.8;
  spec.noise_sigma = 2.0;
  spec.seed = 100 + i;
  sim::TagPlacement t;
  t.id = i;
  t.size_m = 0.16;
  const double dist = 0.5 + 0.1 * (i % 20);
  const double yaw = ((i * 7) % 9 - 4) * 12.0 * M_PI / 180;
  const double roll = (i * 23 % 360) * M_PI / 180;
  t.rvec = sim::rvecFromRollPitchYaw(roll, 0.0, yaw);
  t.tvec = {0.05 * ((i % 5) - 2), 0.04 * ((i % 3) - 1), dist};
  spec.tags.push_back(t);
  return spec;
}

// The thesis's planes (no polarity split, no orientation gate) against ours, same scenes.
TEST(Quads, OrientationGateAndPolarityFindMoreTags) {
  FrontEndOptions faithful;
  faithful.binarize.split_polarity = false;
  faithful.binarize.orientation_gate_q13 = 0;
  Result ours, thesis;
  for (int i = 0; i < 40; ++i) {
    const Result a = runScene(sweepScene(i), false), b = runScene(sweepScene(i), false, faithful);
    ours.tags += a.tags, ours.found += a.found, thesis.tags += b.tags, thesis.found += b.found;
  }
  const Result da = runScene(sim::defaultDemoScene(), false), db = runScene(sim::defaultDemoScene(), false, faithful);
  std::printf("[quads] sweep: ours %d/%d, thesis planes %d/%d; demo scene: ours %d/%d, thesis planes %d/%d\n",
              ours.found, ours.tags, thesis.found, thesis.tags, da.found, da.tags, db.found, db.tags);
  EXPECT_GE(ours.found, thesis.found);
}

TEST(Quads, SweepOfPosesAndRotations) {
  Result all;
  for (int i = 0; i < 40; ++i) {
    const sim::SceneSpec spec = sweepScene(i);
    const Result r = runScene(spec, true);
    all.tags += r.tags, all.found += r.found, all.sum_sq += r.sum_sq, all.corners += r.corners;
  }
  std::printf("[quads] sweep: %d/%d tags, corner RMS %.3f px\n", all.found, all.tags,
              std::sqrt(all.sum_sq / std::max(1, all.corners)));
  EXPECT_GE(all.found, all.tags * 95 / 100);
}

TEST(Quads, OrientationPutsDarkOnTheLeft) {
  // One horizontal segment with bright below (theta = +pi/2): dark above = left when walking
  // towards -x on the screen... so the oriented segment must run right to left.
  std::array<SegmentList, kNumDirections> lists;
  LineSegment s;
  s.x0 = 10, s.y0 = 20, s.x1 = 40, s.y1 = 20;
  s.theta_q13 = static_cast<int16_t>(std::lround(M_PI / 2 * 8192));
  lists[0].segments.push_back(s);
  std::vector<OrientedSegment> out;
  orientSegments(lists, ImageView<const uint8_t>(), QuadOptions(), &out, nullptr);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_GT(out[0].end.x, out[0].start.x);  // walking +x, left of travel (screen) is up = dark
}

namespace {

QuadCounters gridCounters(int n, int pitch, bool dark_lines, const QuadOptions& options = QuadOptions()) {
  const cv::Mat img = test::drawGrid(n, pitch, 3, dark_lines);
  FrontEnd fe{FrontEndOptions()};
  FrontEndFrame f;
  QuadCounters c;
  EXPECT_TRUE(fe.process(ImageView<const uint8_t>(img.data, img.cols, img.rows, img.step), PixelFormat::kMono8, &f).ok());
  std::vector<Quad> quads;
  EXPECT_TRUE(findQuads(f.segments, f.gray.cview(), options, &quads, &c).ok());
  return c;
}

}  // namespace

// The candidates of a grid (loops and three-side completions) grow with its cells: a bound per
// cell that holds at 36 and at 144 cells. Collinear pieces are merged only across a gap that
// shows their edge, a corner that both segments run on past (two lines crossing) closes no loop,
// and a quad with two sides whose contrast ring lies in the cells is cut. Without these, a grid
// of dark lines gave 72 (36 cells) and 66 (144 cells) candidates a cell, one of light lines 58 and
// 83; with them 46 and 35, 30 and 36.
TEST(Quads, GridCandidatesGrowWithItsCells) {
  for (bool dark_lines : {true, false}) {
    for (int n : {6, 12}) {
      const QuadCounters c = gridCounters(n, 18, dark_lines);
      const double per_cell = static_cast<double>(c.loops + c.completed) / (n * n);
      std::printf("[grid] %s lines, %dx%d cells: %u loops %u completions (%.1f a cell), %u quads, %u dropped\n",
                  dark_lines ? "dark" : "light", n, n, c.loops, c.completed, per_cell, c.quads, c.dropped);
      EXPECT_LE(per_cell, 50.0);
    }
  }
}

// The border-ring test (QuadOptions::border_cells): a grid's quads, whose edges are pieces of
// several lines, lack the one-tone rings a tag's border and margin give on both sides of its
// edges and are dropped after the first pass of refinement; every tag of the demo scene and of
// the pose sweep keeps its quad, at the same precision.
TEST(Quads, BorderRingDropsGridQuadsNotTags) {
  QuadOptions ring;
  ring.border_cells = 8;  // tag36h11
  for (bool dark_lines : {true, false}) {
    const QuadCounters off = gridCounters(6, 18, dark_lines);
    const QuadCounters on = gridCounters(6, 18, dark_lines, ring);
    std::printf("[ring] %s lines: %u quads without the test, %u with it (%u dropped by it)\n",
                dark_lines ? "dark" : "light", off.quads, on.quads, on.no_border);
    EXPECT_EQ(off.no_border, 0u);
    EXPECT_GT(on.no_border, 0u);
    EXPECT_LE(on.quads * 3, off.quads * 2);  // measured: 116 of 328 (dark lines), 123 of 240 (light)
  }
  const Result demo = runScene(sim::defaultDemoScene(), true, FrontEndOptions(), ring);
  EXPECT_EQ(demo.found, demo.tags);
  EXPECT_LT(std::sqrt(demo.sum_sq / std::max(1, demo.corners)), 0.5);
  int tags = 0, found = 0;
  for (int i = 0; i < 40; ++i) {
    const Result a = runScene(sweepScene(i), false);
    const Result b = runScene(sweepScene(i), true, FrontEndOptions(), ring);
    tags += b.tags;
    found += b.found;
    EXPECT_EQ(b.found, a.found) << "pose " << i;
  }
  std::printf("[ring] pose sweep: %d/%d tags with the test\n", found, tags);
  QuadOptions bad;
  bad.border_cells = -1;
  EXPECT_FALSE(checkQuadOptions(bad).ok());
}
