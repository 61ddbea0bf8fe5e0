// The fused detector (stages 1-8) end to end on rendered scenes, beside AprilTag 3 on the same
// frames: ids, corners against the ground truth, pose.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <tuple>

#include "ravven_tag/apriltag3_reference.h"
#include "ravven_tag/decode.h"
#include "ravven_tag/detector.h"
#include "ravven_tag/fpga/register_map.h"
#include "ravven_tag/front_end.h"
#include "ravven_tag/quads.h"
#include "ravven_tag/sim/dataset.h"
#include "ravven_tag/sim/scene.h"
#include "support/truth_match.h"

using namespace ravven_tag;

namespace {

// Sum over the four corners of the squared distance to the truth (for corner RMS).
double squaredCornerError(const Detection& d, const sim::TagGroundTruth& t) {
  double sq = 0;
  for (int k = 0; k < 4; ++k) sq += std::pow(d.p[k].x - t.corners[k].x, 2) + std::pow(d.p[k].y - t.corners[k].y, 2);
  return sq;
}

double cornerError(const Detection& d, const sim::TagGroundTruth& t) {
  double worst = 0;
  for (int i = 0; i < 4; ++i) worst = std::max(worst, std::hypot(d.p[i].x - t.corners[i].x, d.p[i].y - t.corners[i].y));
  return worst;
}

}  // namespace

TEST(Detector, DemoSceneAllTagsWithCorrectCornersAndPose) {
  sim::SceneSpec spec = sim::defaultDemoScene();
  sim::RenderedScene scene;
  ASSERT_TRUE(sim::renderScene(spec, &scene).ok());
  DetectorOptions o;
  o.default_tag_size_m = spec.tags[0].size_m;
  std::unique_ptr<Detector> det;
  ASSERT_TRUE(Detector::create(o, &det).ok());
  CameraIntrinsics cam;
  cam.fx = spec.camera.fx, cam.fy = spec.camera.fy, cam.cx = spec.camera.cx, cam.cy = spec.camera.cy;
  DetectionResult r;
  ASSERT_TRUE(det->detect(ImageView<const uint8_t>(scene.image.data, scene.image.cols, scene.image.rows, scene.image.step),
                          PixelFormat::kMono8, &cam, &r).ok());
  std::unique_ptr<AprilTag3Detector> ref;
  ASSERT_TRUE(AprilTag3Detector::create(AprilTag3Options(), &ref).ok());
  std::vector<Detection> at3;
  ASSERT_TRUE(ref->detect(ImageView<const uint8_t>(scene.image.data, scene.image.cols, scene.image.rows, scene.image.step), &at3).ok());
  int found = 0, found_at3 = 0;
  double sq = 0, sq_at3 = 0;
  for (const auto& t : scene.truth) {
    for (std::size_t i = 0; i < r.detections.size(); ++i) {
      const auto& d = r.detections[i];
      if (d.id != t.id) continue;
      ++found;
      const double e = cornerError(d, t);
      EXPECT_LT(e, 1.0) << "tag " << t.id;
      sq += squaredCornerError(d, t);
      ASSERT_TRUE(r.pose_status[i].ok()) << r.pose_status[i].toString();
      const auto& p = r.poses[i];
      EXPECT_NEAR(p.t[0], t.tvec[0], 0.02 * t.tvec[2]);
      EXPECT_NEAR(p.t[1], t.tvec[1], 0.02 * t.tvec[2]);
      EXPECT_NEAR(p.t[2], t.tvec[2], 0.03 * t.tvec[2]);
    }
    for (const auto& d : at3) {
      if (d.id != t.id) continue;
      ++found_at3;
      sq_at3 += squaredCornerError(d, t);
    }
  }
  std::printf("[detector] demo scene: ravven %d/%zu tags (corner RMS %.3f px, %zu detections), AprilTag 3 %d (corner RMS %.3f px)\n",
              found, scene.truth.size(), std::sqrt(sq / std::max(1, 4 * found)), r.detections.size(), found_at3,
              std::sqrt(sq_at3 / std::max(1, 4 * found_at3)));
  std::printf("[detector] stage ms:");
  for (const auto& s : r.timings) std::printf(" %s %.2f", s.stage, s.ms);
  std::printf("\n");
  EXPECT_EQ(found, static_cast<int>(scene.truth.size()));
  EXPECT_EQ(r.detections.size(), scene.truth.size());  // no false positives
}

TEST(Detector, BadOptionsAndInput) {
  DetectorOptions o;
  o.families = {"tag99h99"};
  std::unique_ptr<Detector> det;
  EXPECT_FALSE(Detector::create(o, &det).ok());
  o = DetectorOptions();
  o.front_end.binarize.k_lo_q8 = 2000, o.front_end.binarize.k_hi_q8 = 100;
  EXPECT_FALSE(Detector::create(o, &det).ok());
  ASSERT_TRUE(Detector::create(DetectorOptions(), &det).ok());
  DetectionResult r;
  uint8_t tiny[9] = {};
  EXPECT_FALSE(det->detect(ImageView<const uint8_t>(tiny, 3, 3, 3), PixelFormat::kMono8, nullptr, &r).ok());
  // Unknown tag size: the detection stands, its pose reports the error.
  sim::RenderedScene scene;
  ASSERT_TRUE(sim::renderScene(sim::defaultDemoScene(), &scene).ok());
  CameraIntrinsics cam;
  cam.fx = cam.fy = 600, cam.cx = 376, cam.cy = 240;
  ASSERT_TRUE(det->detect(ImageView<const uint8_t>(scene.image.data, scene.image.cols, scene.image.rows, scene.image.step),
                          PixelFormat::kMono8, &cam, &r).ok());
  ASSERT_FALSE(r.detections.empty());
  for (const auto& s : r.pose_status) EXPECT_FALSE(s.ok());
}

// Several threads (front end; orientation, connection, loop search and refinement of the quads;
// poses) give exactly the single-thread detections, poses and counters.
TEST(Detector, ThreadsGiveTheSameDetections) {
  sim::DatasetSpec spec;
  spec.frames_per_bin = 1;
  spec.distractors_per_kind = 1;
  const auto frames = sim::makeSyntheticSet(spec);
  std::unique_ptr<Detector> one, two, three;
  {
    DetectorOptions o;
    ASSERT_TRUE(Detector::create(o, &one).ok());
    o.front_end.threads = o.quads.threads = 2;
    ASSERT_TRUE(Detector::create(o, &two).ok());
    o.front_end.threads = o.quads.threads = 3;
    ASSERT_TRUE(Detector::create(o, &three).ok());
  }
  CameraIntrinsics cam;
  cam.fx = cam.fy = 500;
  cam.cx = 376;
  cam.cy = 240;
  int total = 0;
  for (std::size_t i = 0; i < frames.size(); i += 3) {
    sim::RenderedScene scene;
    ASSERT_TRUE(sim::renderFrame(frames[i], &scene).ok());
    const ImageView<const uint8_t> v(scene.image.data, scene.image.cols, scene.image.rows, scene.image.step);
    DetectionResult a;
    ASSERT_TRUE(one->detect(v, PixelFormat::kMono8, &cam, &a).ok());
    for (Detector* other : {two.get(), three.get()}) {
      DetectionResult b;
      ASSERT_TRUE(other->detect(v, PixelFormat::kMono8, &cam, &b).ok());
      ASSERT_EQ(a.detections.size(), b.detections.size()) << frames[i].name;
      for (std::size_t k = 0; k < a.detections.size(); ++k) {
        EXPECT_EQ(a.detections[k].id, b.detections[k].id);
        for (int c = 0; c < 4; ++c) {
          EXPECT_EQ(a.detections[k].p[c].x, b.detections[k].p[c].x);
          EXPECT_EQ(a.detections[k].p[c].y, b.detections[k].p[c].y);
        }
        EXPECT_EQ(a.pose_status[k].ok(), b.pose_status[k].ok());
        for (int j = 0; j < 3; ++j) EXPECT_EQ(a.poses[k].t[j], b.poses[k].t[j]);
        EXPECT_EQ(a.poses[k].reprojection_error, b.poses[k].reprojection_error);
      }
      const QuadCounters &x = a.counters.quads, &y = b.counters.quads;
      EXPECT_EQ(x.segments_used, y.segments_used) << frames[i].name;
      EXPECT_EQ(x.segments_merged, y.segments_merged) << frames[i].name;
      EXPECT_EQ(x.loops, y.loops) << frames[i].name;
      EXPECT_EQ(x.completed, y.completed) << frames[i].name;
      EXPECT_EQ(x.quads, y.quads) << frames[i].name;
      EXPECT_EQ(x.rejected, y.rejected) << frames[i].name;
      EXPECT_EQ(x.duplicates, y.duplicates) << frames[i].name;
      EXPECT_EQ(x.no_border, y.no_border) << frames[i].name;
    }
    total += static_cast<int>(a.detections.size());
  }
  EXPECT_GT(total, 10);
}

// The detector decodes each quad as findQuads outputs it and skips the candidates inside a tag
// it has read (quads.h): the detections must be those of refining every candidate and decoding
// every quad afterwards, on a set with many tags per frame, blur, tilt and distractors.
TEST(Detector, SkippingThePiecesOfReadTagsChangesNoDetection) {
  sim::DatasetSpec spec;
  spec.frames_per_bin = 1;
  spec.distractors_per_kind = 1;
  const auto frames = sim::makeSyntheticSet(spec);
  DetectorOptions o;
  std::unique_ptr<Detector> det;
  ASSERT_TRUE(Detector::create(o, &det).ok());
  std::vector<TagFamily> families(1);
  ASSERT_TRUE(TagFamily::create("tag36h11", &families[0]).ok());
  Decoder decoder(std::move(families), o.decode);
  ASSERT_TRUE(decoder.status().ok());
  FrontEnd fe(o.front_end);
  FrontEndFrame f;
  auto key = [](const Detection& d) { return std::make_tuple(d.id, d.p[0].x, d.p[0].y, d.p[2].x, d.p[2].y); };
  int total = 0;
  uint32_t skipped = 0, refined_all = 0, refined_skipping = 0;
  for (std::size_t i = 0; i < frames.size(); i += 2) {
    sim::RenderedScene scene;
    ASSERT_TRUE(sim::renderFrame(frames[i], &scene).ok());
    const ImageView<const uint8_t> v(scene.image.data, scene.image.cols, scene.image.rows, scene.image.step);
    DetectionResult a;
    ASSERT_TRUE(det->detect(v, PixelFormat::kMono8, nullptr, &a).ok());
    ASSERT_TRUE(fe.process(v, PixelFormat::kMono8, &f).ok());
    std::vector<Quad> quads;
    QuadCounters c;
    ASSERT_TRUE(findQuads(f.segments, f.gray.cview(), o.quads, &quads, &c).ok());
    EXPECT_EQ(c.inside_tag, 0u);
    std::vector<Detection> b;
    for (const Quad& q : quads) ASSERT_TRUE(decoder.decode(f.gray.cview(), q, &b).ok());
    deduplicate(&b);
    auto sa = a.detections;
    std::sort(sa.begin(), sa.end(), [&](const Detection& x, const Detection& y) { return key(x) < key(y); });
    std::sort(b.begin(), b.end(), [&](const Detection& x, const Detection& y) { return key(x) < key(y); });
    ASSERT_EQ(sa.size(), b.size()) << frames[i].name;
    for (std::size_t k = 0; k < sa.size(); ++k) EXPECT_EQ(key(sa[k]), key(b[k])) << frames[i].name;
    total += static_cast<int>(b.size());
    skipped += a.counters.quads.inside_tag;
    refined_all += c.quads;
    refined_skipping += a.counters.quads.quads;
  }
  std::printf("[skip] %d detections; %u candidate groups skipped inside read tags; quads out %u -> %u\n", total,
              skipped, refined_all, refined_skipping);
  EXPECT_GT(total, 30);
  EXPECT_GT(skipped, 100u);
}

namespace {

// The demo scene with every camera dimension multiplied by `scale` (the same view at a higher
// resolution; blur in pixels scaled with it).
sim::SceneSpec scaledDemoScene(double scale) {
  sim::SceneSpec spec = sim::defaultDemoScene();
  spec.camera.width = static_cast<int>(std::lround(spec.camera.width * scale));
  spec.camera.height = static_cast<int>(std::lround(spec.camera.height * scale));
  spec.camera.fx *= scale, spec.camera.fy *= scale;
  spec.camera.cx = (spec.camera.cx + 0.5) * scale - 0.5, spec.camera.cy = (spec.camera.cy + 0.5) * scale - 0.5;
  spec.blur_sigma_px *= scale;
  spec.texture_scale_px *= scale;
  spec.supersample = 2;
  return spec;
}

ImageView<const uint8_t> viewOf(const cv::Mat& m) { return ImageView<const uint8_t>(m.data, m.cols, m.rows, m.step); }

}  // namespace

// An image beyond the front end's 2048 x 2048 (the demo scene at 2256 x 1440) is decimated by 2
// automatically; the quads are refined and decoded on the full image, so every tag is found with
// corners as close to the truth as AprilTag 3's at full resolution, and the poses hold.
TEST(Detector, LargeImageIsDecimatedAndKeepsFullResolutionCorners) {
  const sim::SceneSpec spec = scaledDemoScene(3.0);
  sim::RenderedScene scene;
  ASSERT_TRUE(sim::renderScene(spec, &scene).ok());
  ASSERT_GT(scene.image.cols, kMaxImageWidth);
  DetectorOptions o;
  o.default_tag_size_m = spec.tags[0].size_m;
  std::unique_ptr<Detector> det;
  ASSERT_TRUE(Detector::create(o, &det).ok());
  CameraIntrinsics cam;
  cam.fx = spec.camera.fx, cam.fy = spec.camera.fy, cam.cx = spec.camera.cx, cam.cy = spec.camera.cy;
  DetectionResult r;
  ASSERT_TRUE(det->detect(viewOf(scene.image), PixelFormat::kMono8, &cam, &r).ok());
  EXPECT_EQ(det->lastDecimation(), 2);
  EXPECT_EQ(det->lastFrame().gray.width(), scene.image.cols / 2);
  std::unique_ptr<AprilTag3Detector> ref;
  ASSERT_TRUE(AprilTag3Detector::create(AprilTag3Options(), &ref).ok());
  std::vector<Detection> at3;
  ASSERT_TRUE(ref->detect(viewOf(scene.image), &at3).ok());
  int found = 0, found_at3 = 0;
  double sq = 0, sq_at3 = 0;
  for (const auto& t : scene.truth) {
    for (std::size_t i = 0; i < r.detections.size(); ++i) {
      const auto& d = r.detections[i];
      if (d.id != t.id) continue;
      ++found;
      EXPECT_LT(cornerError(d, t), 1.5) << "tag " << t.id;  // 0.5 px of the 752 x 480 scene
      sq += squaredCornerError(d, t);
      ASSERT_TRUE(r.pose_status[i].ok()) << r.pose_status[i].toString();
      EXPECT_NEAR(r.poses[i].t[0], t.tvec[0], 0.02 * t.tvec[2]);
      EXPECT_NEAR(r.poses[i].t[1], t.tvec[1], 0.02 * t.tvec[2]);
      EXPECT_NEAR(r.poses[i].t[2], t.tvec[2], 0.03 * t.tvec[2]);
    }
    for (const auto& d : at3) {
      if (d.id != t.id) continue;
      ++found_at3;
      sq_at3 += squaredCornerError(d, t);
    }
  }
  const double rms = std::sqrt(sq / std::max(1, 4 * found)), rms_at3 = std::sqrt(sq_at3 / std::max(1, 4 * found_at3));
  std::printf("[detector] demo scene x3 (%dx%d, decimated by %d): ravven %d/%zu tags, corner RMS %.3f px; "
              "AprilTag 3 (full resolution) %d, corner RMS %.3f px\n",
              scene.image.cols, scene.image.rows, det->lastDecimation(), found, scene.truth.size(), rms, found_at3, rms_at3);
  EXPECT_EQ(found, static_cast<int>(scene.truth.size()));
  EXPECT_EQ(r.detections.size(), scene.truth.size());
  EXPECT_LE(rms, 1.2 * rms_at3);
  // An explicit factor applies at any size; one that leaves the image too large is refused.
  o.decimate = 2;
  ASSERT_TRUE(Detector::create(o, &det).ok());
  const sim::SceneSpec spec2 = scaledDemoScene(2.0);
  sim::RenderedScene scene2;
  ASSERT_TRUE(sim::renderScene(spec2, &scene2).ok());
  ASSERT_TRUE(det->detect(viewOf(scene2.image), PixelFormat::kMono8, nullptr, &r).ok());
  EXPECT_EQ(det->lastDecimation(), 2);
  EXPECT_EQ(r.detections.size(), scene2.truth.size());
  o.decimate = 1;
  ASSERT_TRUE(Detector::create(o, &det).ok());
  const Status st = det->detect(viewOf(scene.image), PixelFormat::kMono8, nullptr, &r);
  EXPECT_EQ(st.code, StatusCode::kImageTooLarge) << st.toString();
  o.decimate = 9;
  EXPECT_FALSE(Detector::create(o, &det).ok());
}

// The segment capacity grows with the image area beyond 2^19 pixels: with a capacity that a
// 1504 x 960 frame overruns, the fixed capacity loses segments (and tags) while the grown one
// keeps them all; at 752 x 480 nothing changes.
TEST(Detector, SegmentCapacityGrowsWithTheImage) {
  EXPECT_EQ(grownCapacity(2048, 752, 480), 2048);
  EXPECT_EQ(grownCapacity(2048, 1024, 512), 2048);
  EXPECT_EQ(grownCapacity(2048, 1504, 960), (int64_t{2048} * 1504 * 960 + kCapacityReferencePixels - 1) / kCapacityReferencePixels);
  EXPECT_EQ(grownCapacity(2048, 2048, 2048), 16384);
  EXPECT_EQ(grownCapacity(20000, 2048, 2048), 65535);
  const sim::SceneSpec spec = scaledDemoScene(2.0);
  sim::RenderedScene scene;
  ASSERT_TRUE(sim::renderScene(spec, &scene).ok());
  DetectorOptions o;
  std::unique_ptr<Detector> det;
  ASSERT_TRUE(Detector::create(o, &det).ok());
  DetectionResult full;
  ASSERT_TRUE(det->detect(viewOf(scene.image), PixelFormat::kMono8, nullptr, &full).ok());
  uint32_t most = 0;
  for (uint32_t n : full.counters.segments) most = std::max(most, n);
  ASSERT_GT(most, 8u);
  // A configured capacity of half the busiest direction's count: overrun at the fixed capacity.
  o.front_end.segmenter.segment_capacity = static_cast<int>(most / 2);
  o.grow_capacity = false;
  ASSERT_TRUE(Detector::create(o, &det).ok());
  DetectionResult fixed;
  ASSERT_TRUE(det->detect(viewOf(scene.image), PixelFormat::kMono8, nullptr, &fixed).ok());
  uint32_t overflow = 0;
  for (uint32_t n : fixed.counters.segment_overflow) overflow += n;
  EXPECT_GT(overflow, 0u);
  EXPECT_LT(fixed.detections.size(), full.detections.size());
  o.grow_capacity = true;  // x2.75 at 1504 x 960: more than the busiest direction needs
  ASSERT_TRUE(Detector::create(o, &det).ok());
  DetectionResult grown;
  ASSERT_TRUE(det->detect(viewOf(scene.image), PixelFormat::kMono8, nullptr, &grown).ok());
  for (uint32_t n : grown.counters.segment_overflow) EXPECT_EQ(n, 0u);
  ASSERT_EQ(grown.detections.size(), full.detections.size());
  for (std::size_t i = 0; i < grown.detections.size(); ++i) EXPECT_EQ(grown.detections[i].id, full.detections[i].id);
  // The configured capacity stays what was set (options()), only the front end's copy grows.
  EXPECT_EQ(det->options().front_end.segmenter.segment_capacity, static_cast<int>(most / 2));
}

// BinarizeOptions::threshold_cap_q8 (on by default) over a checkerboard floor (sim/dataset.h's
// clutter): the floor's edges set mean + k sigma above the tags' own edges; with the cap more of
// the tags are found, none falsely.
TEST(Detector, ThresholdCapFindsMoreTagsOverACheckerboardFloor) {
  sim::DatasetSpec spec;
  spec.seed = 3;
  spec.frames_per_bin = 0;
  spec.distractors_per_kind = 0;
  spec.clutter_frames_per_bin = 1;
  spec.max_distance_m = 3.0;
  const std::vector<sim::DatasetFrame> set = sim::makeSyntheticSet(spec);
  DetectorOptions plain, capped;
  plain.front_end.binarize.threshold_cap_q8 = 0;
  EXPECT_EQ(capped.front_end.binarize.threshold_cap_q8, 61);  // the default
  std::unique_ptr<Detector> a, b;
  ASSERT_TRUE(Detector::create(plain, &a).ok());
  ASSERT_TRUE(Detector::create(capped, &b).ok());
  int counted = 0, found_plain = 0, found_capped = 0, false_positives = 0;
  for (const sim::DatasetFrame& f : set) {
    if (f.clutter != sim::Clutter::kCheckerFloor) continue;
    sim::RenderedScene scene;
    ASSERT_TRUE(sim::renderFrame(f, &scene).ok()) << f.name;
    const ImageView<const uint8_t> view(scene.image.data, scene.image.cols, scene.image.rows, scene.image.step);
    DetectionResult ra, rb;
    ASSERT_TRUE(a->detect(view, PixelFormat::kMono8, nullptr, &ra).ok());
    ASSERT_TRUE(b->detect(view, PixelFormat::kMono8, nullptr, &rb).ok());
    const auto near = test::matchesTruth;
    for (const sim::TagGroundTruth& t : scene.truth) {
      if (!t.fully_visible || t.occluded) continue;
      ++counted;
      found_plain += std::any_of(ra.detections.begin(), ra.detections.end(), [&](const Detection& d) { return near(d, t); });
      found_capped += std::any_of(rb.detections.begin(), rb.detections.end(), [&](const Detection& d) { return near(d, t); });
    }
    for (const Detection& d : rb.detections)
      false_positives += std::none_of(scene.truth.begin(), scene.truth.end(), [&](const sim::TagGroundTruth& t) { return near(d, t); });
  }
  std::printf("[threshold cap] checkerboard floor: %d tags, found %d without the cap, %d with it, %d false\n", counted,
              found_plain, found_capped, false_positives);
  EXPECT_GT(found_capped, found_plain);
  EXPECT_EQ(false_positives, 0);
  // The device has the cap too (THRESHOLD_CAP_Q8): the FPGA backend takes the same options.
  fpga::FrontEndRegisters regs;
  EXPECT_TRUE(fpga::frontEndRegistersFromOptions(capped.front_end, &regs).ok());
}
