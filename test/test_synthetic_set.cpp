// The fused detector on a fixed-seed synthetic set with ground truth (sim/dataset.h, scored by
// the bench tool's rules, src/tools/common/bench.h), beside AprilTag 3 (decimate 1) on the same
// frames: recall on tags within 0.3 .. 4 m and tilts below 60 degrees, no false positive on the
// distractor frames nor on the tag frames, corner RMS, and recall not below AprilTag 3's.
//
// When a check fails, the frames behind it are written to /tmp/bench_failures/ (the frame, and
// the frame with the ground truth in green and ravven's detections in red) and described on
// stdout, so the detector can be fixed from them.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <string>

#include "common/bench.h"
#include "ravven_tag/pose.h"
#include "ravven_tag/sim/dataset.h"

using namespace ravven_tag;
using namespace ravven_tag::tools;

namespace {

// Measured on this set (seed 20240612, 8 frames per cell, 8 per distractor kind; see the
// report printed by the test): the bounds sit a little below.
constexpr double kMinRecall = 0.98;
constexpr double kMaxCornerRmsPx = 0.5;
// Recall may trail AprilTag 3 (decimate 1) on the same tags by at most this much.
constexpr double kRecallToleranceVsAprilTag3 = 0.02;
constexpr const char* kFailureDir = "/tmp/bench_failures";
constexpr int kMaxSavedFrames = 8;

bool inScope(const TagOutcome& o) {
  return o.distance_m >= 0.3 && o.distance_m < 4.0 && o.tilt_deg < 60.0;
}

const DetectorRun& runNamed(const BenchResult& r, const std::string& name) {
  for (const DetectorRun& run : r.runs) {
    if (run.name == name) return run;
  }
  static const DetectorRun empty;
  return empty;
}

// Writes frame `index` and an annotated copy to kFailureDir; returns the annotated path.
std::string saveFrame(const BenchResult& r, int index, const std::vector<Detection>& dets) {
  std::filesystem::create_directories(kFailureDir);
  sim::RenderedScene scene;
  if (!sim::renderFrame(r.frames[index], &scene).ok()) return "(render failed)";
  const std::string stem = std::string(kFailureDir) + "/" + r.frames[index].name;
  cv::imwrite(stem + ".png", scene.image);
  cv::Mat colour;
  cv::cvtColor(scene.image, colour, cv::COLOR_GRAY2BGR);
  for (const auto& t : scene.truth) {
    for (int k = 0; k < 4; ++k) {
      cv::line(colour, t.corners[k], t.corners[(k + 1) % 4], cv::Scalar(0, 200, 0), 1, cv::LINE_AA);
    }
    cv::putText(colour, std::to_string(t.id), t.centre, cv::FONT_HERSHEY_PLAIN, 0.9,
                cv::Scalar(0, 200, 0));
  }
  for (const Detection& d : dets) {
    for (int k = 0; k < 4; ++k) {
      cv::line(colour, cv::Point2d(d.p[k].x, d.p[k].y),
               cv::Point2d(d.p[(k + 1) % 4].x, d.p[(k + 1) % 4].y), cv::Scalar(0, 0, 255), 1,
               cv::LINE_AA);
    }
  }
  cv::imwrite(stem + "_annotated.png", colour);
  return stem + "_annotated.png";
}

// Describes ravven's misses and false positives (always), and saves their frames when `save`.
void reportMisses(const BenchResult& r, bool save) {
  const DetectorRun& rv = runNamed(r, "ravven");
  const DetectorRun& at = runNamed(r, "apriltag3_dec1");
  std::set<std::pair<int, int>> at3_found;
  for (const TagOutcome& o : at.tags) {
    if (o.found) at3_found.insert({o.frame, o.tag});
  }
  std::set<int> frames;
  for (const TagOutcome& o : rv.tags) {
    if (!inScope(o) || o.found) continue;
    const sim::DatasetFrame& f = r.frames[o.frame];
    std::printf(
        "[synthetic] MISS %s tag %d (id %d): %.2f m, tilt %.1f deg, roll %.0f deg; frame blur %.2f "
        "px, "
        "noise %.1f, gain %.2f..%.2f; AprilTag 3 dec 1 %s it\n",
        f.name.c_str(), o.tag, o.id, o.distance_m, o.tilt_deg, f.tags[o.tag].roll_deg,
        f.scene.blur_sigma_px, f.scene.noise_sigma, f.scene.gain_start, f.scene.gain_end,
        at3_found.count({o.frame, o.tag}) ? "found" : "missed");
    frames.insert(o.frame);
  }
  for (const FalsePositive& fp : rv.false_positives) {
    std::printf("[synthetic] FALSE POSITIVE %s: id %d at (%.1f, %.1f), %s\n",
                r.frames[fp.frame].name.c_str(), fp.id, fp.centre.x, fp.centre.y, fp.why.c_str());
    frames.insert(fp.frame);
  }
  if (frames.empty() || !save) return;
  std::unique_ptr<Detector> det;
  DetectorOptions o;
  o.default_tag_size_m = r.frames[0].scene.tags.empty() ? 0.16 : r.frames[0].scene.tags[0].size_m;
  ASSERT_TRUE(Detector::create(o, &det).ok());
  int saved = 0;
  for (int index : frames) {
    if (saved++ >= kMaxSavedFrames) break;
    sim::RenderedScene scene;
    ASSERT_TRUE(sim::renderFrame(r.frames[index], &scene).ok());
    DetectionResult res;
    ASSERT_TRUE(det->detect(ImageView<const uint8_t>(scene.image.data, scene.image.cols,
                                                     scene.image.rows, scene.image.step),
                            PixelFormat::kMono8, &r.frames[index].intrinsics, &res)
                    .ok());
    const std::string path = saveFrame(r, index, res.detections);
    std::printf("[synthetic] saved %s (quads %u, decoded %u, detections %u)\n", path.c_str(),
                res.counters.quads.quads, res.counters.decoded, res.counters.detections);
  }
}

}  // namespace

TEST(SyntheticSet, RecallFalsePositivesAndCornersAgainstAprilTag3) {
  BenchConfig cfg;
  cfg.dataset.seed = 20240612;
  cfg.dataset.max_distance_m = 4.0;
  cfg.dataset.max_tilt_deg = 60.0;
#ifdef RAVVEN_SANITIZED
  cfg.dataset.frames_per_bin = 1;
  cfg.dataset.distractors_per_kind = 1;
#else
  cfg.dataset.frames_per_bin = 8;
  cfg.dataset.distractors_per_kind = 8;
#endif
  cfg.apriltag3_decimates = {1.0f};
  BenchResult r;
  const Status st = runSyntheticBench(cfg, &r);
  ASSERT_TRUE(st.ok()) << st.toString();
  const DetectorRun& rv = runNamed(r, "ravven");
  const DetectorRun& at = runNamed(r, "apriltag3_dec1");
  ASSERT_EQ(rv.name, "ravven");
  ASSERT_EQ(at.name, "apriltag3_dec1");

  const Summary s_rv = summarize(rv, inScope);
  const Summary s_at = summarize(at, inScope);
  std::printf("[synthetic] %zu frames (%d with tags, %d distractors), %d counted tags in scope\n",
              r.frames.size(), r.tag_frames, r.distractor_frames, s_rv.counted);
  std::printf(
      "[synthetic] ravven:           recall %d/%d = %.4f, corner RMS %.3f px, FP %d on distractors "
      "+ %d on "
      "tag frames, mislocated %d, order differs %d\n",
      s_rv.found, s_rv.counted, s_rv.recall, s_rv.corner_rms_px, distractorFalsePositives(rv),
      tagFrameFalsePositives(rv), rv.mislocated, s_rv.order_differs);
  std::printf(
      "[synthetic] AprilTag 3 dec 1: recall %d/%d = %.4f, corner RMS %.3f px, FP %d on distractors "
      "+ %d on "
      "tag frames, mislocated %d\n",
      s_at.found, s_at.counted, s_at.recall, s_at.corner_rms_px, distractorFalsePositives(at),
      tagFrameFalsePositives(at), at.mislocated);
  std::printf(
      "[synthetic] bounds: recall >= %.2f, corner RMS < %.2f px, recall >= AprilTag 3's - %.2f\n",
      kMinRecall, kMaxCornerRmsPx, kRecallToleranceVsAprilTag3);
  for (int b = 0; b < 4; ++b) {
    const Summary d =
        summarize(rv, [&](const TagOutcome& o) { return inScope(o) && o.distance_bin == b; });
    const Summary a =
        summarize(rv, [&](const TagOutcome& o) { return inScope(o) && o.angle_bin == b; });
    std::printf("[synthetic] ravven %-9s %3d/%3d   %-10s %3d/%3d\n",
                sim::distanceBinLabel(b).c_str(), d.found, d.counted, sim::angleBinLabel(b).c_str(),
                a.found, a.counted);
  }

  ASSERT_GT(s_rv.counted, 0);
  EXPECT_GE(s_rv.recall, kMinRecall);
  EXPECT_EQ(distractorFalsePositives(rv), 0);
  EXPECT_EQ(tagFrameFalsePositives(rv), 0);
  EXPECT_LT(s_rv.corner_rms_px, kMaxCornerRmsPx);
  EXPECT_GE(s_rv.recall, s_at.recall - kRecallToleranceVsAprilTag3);
  reportMisses(r, ::testing::Test::HasFailure());
}

TEST(SyntheticSet, DeterministicLabelledAndInItsBins) {
  sim::DatasetSpec spec;
  spec.seed = 7;
  spec.frames_per_bin = 1;
  spec.distractors_per_kind = 1;
  const std::vector<sim::DatasetFrame> frames = sim::makeSyntheticSet(spec);
  ASSERT_EQ(frames.size(), 25u + sim::kNumDistractorKinds);
  EXPECT_EQ(sim::makeSyntheticSet(spec)[3].scene.tags[0].tvec, frames[3].scene.tags[0].tvec);
  spec.max_distance_m = 4.0;
  spec.max_tilt_deg = 60.0;
  EXPECT_EQ(sim::makeSyntheticSet(spec).size(), 16u + sim::kNumDistractorKinds);
  spec.frames_per_bin = -1;
  EXPECT_TRUE(sim::makeSyntheticSet(spec).empty());

  int clipped = 0, occluded = 0;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const sim::DatasetFrame& f = frames[i];
    EXPECT_EQ(f.intrinsics.fx, 600.0);
    EXPECT_EQ(f.intrinsics.cx, 376.0);
    sim::RenderedScene a, b;
    ASSERT_TRUE(sim::renderFrame(f, &a).ok()) << f.name;
    ASSERT_EQ(a.image.cols, 752);
    ASSERT_EQ(a.image.rows, 480);
    // Same bytes every time.
    if (i % 4 == 0) {
      ASSERT_TRUE(sim::renderFrame(f, &b).ok());
      EXPECT_EQ(cv::norm(a.image, b.image, cv::NORM_INF), 0.0) << f.name;
    }
    if (f.distractor) {
      EXPECT_EQ(f.distance_bin, -1);
      for (const auto& t : a.truth) EXPECT_NE(t.family, "tag36h11") << f.name;
      continue;
    }
    ASSERT_EQ(f.tags.size(), a.truth.size());
    ASSERT_FALSE(f.tags.empty()) << f.name;
    std::set<int> ids;
    for (std::size_t k = 0; k < f.tags.size(); ++k) {
      const sim::DatasetTag& t = f.tags[k];
      EXPECT_EQ(t.distance_bin, f.distance_bin) << f.name;
      EXPECT_EQ(t.angle_bin, f.angle_bin) << f.name;
      EXPECT_NEAR(cv::norm(a.truth[k].tvec), t.distance_m, 1e-9);
      // The tilt is the angle between the tag's normal and the line of sight.
      const cv::Vec3d rv = a.truth[k].rvec, tv = a.truth[k].tvec;
      const std::array<double, 9> r = rodriguesToRotation({rv[0], rv[1], rv[2]});
      const double cos_tilt = (r[2] * tv[0] + r[5] * tv[1] + r[8] * tv[2]) / cv::norm(tv);
      EXPECT_NEAR(std::acos(cos_tilt) * 180.0 / 3.14159265358979323846, t.tilt_deg, 1e-6) << f.name;
      EXPECT_EQ(a.truth[k].fully_visible, !t.clipped) << f.name << " tag " << k;
      if (t.occluder_target) {
        EXPECT_TRUE(a.truth[k].occluded) << f.name << " tag " << k;
      }
      ids.insert(a.truth[k].id);
      clipped += t.clipped ? 1 : 0;
      occluded += a.truth[k].occluded ? 1 : 0;
    }
    EXPECT_EQ(ids.size(), f.tags.size()) << f.name << ": ids repeat";
  }
  std::printf("[synthetic] seed 7, 1 frame per cell: %d clipped and %d occluded tags\n", clipped,
              occluded);
}
