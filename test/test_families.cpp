// Every tag family the detector accepts, end to end in images: libapriltag's own drawing of each
// family (apriltag_to_image, the reference layout: the border's polarity, data bits outside the
// border for tagStandard*, tagCircle*, tagCustom*) warped into frames at several sizes, rolls and
// tilts, through the fused detector, through the back end on the front end's lists (the chain's
// QuadDecodePose) and on the lists decoded from the FPGA stream; then the synthetic set's frames
// of every family (sim/dataset.h family set) beside AprilTag 3 on the same frames.
#include <gtest/gtest.h>

#include <apriltag/apriltag.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "ravven_tag/apriltag3_reference.h"
#include "ravven_tag/decode.h"
#include "ravven_tag/detector.h"
#include "ravven_tag/fpga/stream_format.h"
#include "ravven_tag/front_end.h"
#include "ravven_tag/sim/dataset.h"
#include "support/truth_match.h"

namespace ravven_tag {
namespace {

using Lists = std::array<SegmentList, kNumDirections>;

ImageView<const uint8_t> viewOf(const cv::Mat& m) {
  return ImageView<const uint8_t>(m.data, m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step));
}

// One tag as libapriltag draws it (total_width cells, one pixel a cell), warped onto a 752x480
// gray (128) frame: its border square (width_at_border cells) `side` px wide, centred at
// (cx, cy), rolled by `roll_deg` and foreshortened across by cos(tilt); then a Gaussian blur of
// sigma 0.8. `corners` gets the border square's corners in detection.h's order.
cv::Mat drawTag(const apriltag_family_t& fam, int id, double side, double roll_deg, double tilt_deg, double cx,
                double cy, std::array<Point2d, 4>* corners) {
  image_u8_t* tag = apriltag_to_image(const_cast<apriltag_family_t*>(&fam), static_cast<uint32_t>(id));
  cv::Mat cells(tag->height, tag->width, CV_8UC1);
  for (int y = 0; y < tag->height; ++y)
    for (int x = 0; x < tag->width; ++x) cells.at<uint8_t>(y, x) = tag->buf[y * tag->stride + x];
  // (image_u8_destroy's body: libapriltag's shared library does not export it)
  free(tag->buf);
  free(tag);
  const int n = fam.total_width;
  const double cell = side / fam.width_at_border;
  const double r = roll_deg * M_PI / 180, c = std::cos(r), s = std::sin(r), f = std::cos(tilt_deg * M_PI / 180);
  // Cell coordinates (u, v) -> pixels: centre the grid, scale, squeeze x by f, roll, move.
  auto toPixel = [&](double u, double v) {
    const double x = (u - 0.5 * n) * cell * f, y = (v - 0.5 * n) * cell;
    return cv::Point2f(static_cast<float>(cx + c * x - s * y), static_cast<float>(cy + s * x + c * y));
  };
  // Cell corner (0,0) is the top-left corner of cell 0's pixel: pixel centres at +0.5.
  const cv::Point2f src[3] = {{-0.5f, -0.5f}, {n - 0.5f, -0.5f}, {-0.5f, n - 0.5f}};
  const cv::Point2f dst[3] = {toPixel(0, 0), toPixel(n, 0), toPixel(0, n)};
  cv::Mat frame(480, 752, CV_8UC1, cv::Scalar(128));
  cv::warpAffine(cells, frame, cv::getAffineTransform(src, dst), frame.size(), cv::INTER_NEAREST,
                 cv::BORDER_TRANSPARENT);
  cv::GaussianBlur(frame, frame, cv::Size(0, 0), 0.8);
  const double b0 = 0.5 * (n - fam.width_at_border), b1 = b0 + fam.width_at_border;
  // detection.h: p[0] = tag (-1, +1) bottom-left when upright, then counter-clockwise.
  const cv::Point2f q[4] = {toPixel(b0, b1), toPixel(b1, b1), toPixel(b1, b0), toPixel(b0, b0)};
  for (int k = 0; k < 4; ++k) (*corners)[k] = {q[k].x, q[k].y};
  return frame;
}

// The lists through the FPGA stream: encoded into a frame's pixel words and decoded again.
Status throughTheStream(const FrontEndFrame& carrier, Lists* decoded) {
  std::vector<uint64_t> words;
  fpga::EncodeReport rep;
  Status st = fpga::encodeFrame(carrier, carrier.segments, &words, &rep, fpga::SegmentRecordFormat::kWithFeatures);
  if (!st.ok()) return st;
  fpga::DecodedFrame out;
  st = fpga::decodeFrame(words.data(), carrier.gray.width(), carrier.gray.height(), &out);
  if (!st.ok()) return st;
  *decoded = out.segments;
  return Status::Ok();
}

// The detectors of one family, kept while a test asks for that family (the big code books take
// a while to build, and AprilTag 3's tables of the big families take gigabytes: one at a time).
struct FamilyDetectors {
  std::string family;
  std::unique_ptr<Detector> ravven;
  std::unique_ptr<AprilTag3Detector> at3;
};
FamilyDetectors& detectorsFor(const std::string& family) {
  static FamilyDetectors d;
  if (d.family != family) {
    d = FamilyDetectors();
    d.family = family;
    DetectorOptions o;
    o.families = {family};
    EXPECT_TRUE(Detector::create(o, &d.ravven).ok());
    AprilTag3Options ao;
    ao.families = {family};
    EXPECT_TRUE(AprilTag3Detector::create(ao, &d.at3).ok());
  }
  return d;
}

double worstCornerError(const Detection& d, const std::array<Point2d, 4>& truth) {
  double worst = 0;
  for (int k = 0; k < 4; ++k) worst = std::max(worst, std::hypot(d.p[k].x - truth[k].x, d.p[k].y - truth[k].y));
  return worst;
}

TEST(Families, EveryFamilyAsLibapriltagDrawsItIsFoundOnEveryPath) {
  // Sizes, rolls and tilts; AprilTag 3 is run on the same frames for the record.
  const double sides[] = {36, 60, 120, 180};
  const double rolls[] = {0, 17, 135};
  const double tilts[] = {0, 40};
  for (const std::string& name : TagFamily::knownNames()) {
    SCOPED_TRACE(name);
    TagFamily fam;
    ASSERT_TRUE(TagFamily::create(name, &fam).ok());
    Detector* det = detectorsFor(name).ravven.get();
    AprilTag3Detector* at3 = detectorsFor(name).at3.get();
    ASSERT_TRUE(det != nullptr && at3 != nullptr);
    FrontEnd front_end(det->options().front_end);
    int frames = 0, found = 0, found_at3 = 0, id = 0;
    for (double side : sides) {
      for (double roll : rolls) {
        for (double tilt : tilts) {
          id = (id * 7 + 3) % static_cast<int>(fam.get()->ncodes);
          std::array<Point2d, 4> truth;
          const cv::Mat frame = drawTag(*fam.get(), id, side, roll, tilt, 376.3, 240.6, &truth);
          SCOPED_TRACE("side " + std::to_string(side) + " roll " + std::to_string(roll) + " tilt " + std::to_string(tilt));
          ++frames;
          DetectionResult fused;
          ASSERT_TRUE(det->detect(viewOf(frame), PixelFormat::kMono8, nullptr, &fused).ok());
          ASSERT_GE(fused.detections.size(), 1u);
          ASSERT_EQ(fused.detections.size(), 1u) << "one tag, one detection";
          EXPECT_EQ(fused.detections[0].id, id);
          EXPECT_EQ(fused.detections[0].family, name);
          EXPECT_LT(worstCornerError(fused.detections[0], truth), 1.0);
          found += fused.detections[0].id == id ? 1 : 0;
          // The chain's back end on the front end's lists, and the FPGA backend's on the lists
          // decoded from the stream: the same detections.
          FrontEndFrame fe;
          ASSERT_TRUE(front_end.process(viewOf(frame), PixelFormat::kMono8, &fe).ok());
          DetectionResult chain, fpga_path;
          ASSERT_TRUE(det->detectFromSegments(fe.segments, fe.gray.cview(), nullptr, &chain).ok());
          Lists decoded;
          ASSERT_TRUE(throughTheStream(fe, &decoded).ok());
          ASSERT_TRUE(det->detectFromSegments(decoded, fe.gray.cview(), nullptr, &fpga_path).ok());
          ASSERT_EQ(chain.detections.size(), 1u);
          ASSERT_EQ(fpga_path.detections.size(), 1u);
          EXPECT_EQ(chain.detections[0].id, id);
          EXPECT_EQ(fpga_path.detections[0].id, id);
          std::vector<Detection> ref;
          ASSERT_TRUE(at3->detect(viewOf(frame), &ref).ok());
          for (const Detection& d : ref) found_at3 += d.id == id ? 1 : 0;
        }
      }
    }
    std::printf("[families] %-17s %d frames: ravven %d, AprilTag 3 %d\n", name.c_str(), frames, found, found_at3);
    EXPECT_GE(found, found_at3);
  }
}

// The layouts with data bits outside the border, at the frame's edge: a tag whose border square
// is in the image while a few of its outer data cells (1 to 3 cell centres) lie beyond the left
// edge still reads, those cells decoded as erasures (decode.h), with the right id.
TEST(Families, OuterDataCellsBeyondTheFrameEdgeAreErasures) {
  for (const std::string& name : TagFamily::knownNames()) {
    TagFamily fam;
    ASSERT_TRUE(TagFamily::create(name, &fam).ok());
    const apriltag_family_t& f = *fam.get();
    if (!f.reversed_border) continue;
    SCOPED_TRACE(name);
    Detector* det = detectorsFor(name).ravven.get();
    AprilTag3Detector* at3 = detectorsFor(name).at3.get();
    ASSERT_TRUE(det != nullptr && at3 != nullptr);
    const double side = 110, roll = 25;
    const int n = f.total_width;
    const double cell = side / f.width_at_border, r = roll * M_PI / 180;
    // Pixel x of cell (u, v)'s centre, as drawTag places it (no tilt), relative to cx.
    auto xOf = [&](double u, double v) { return std::cos(r) * (u - 0.5 * n) * cell - std::sin(r) * (v - 0.5 * n) * cell; };
    int tried = 0;
    for (int id : {3, 11}) {
      // The leftmost cx at which the border square keeps 4 px inside and at most 3 data cells
      // lie beyond x = 0; at least one must.
      double cx = -1;
      for (double x = 400; x > 0; x -= 0.5) {
        int out = 0;
        // libapriltag's bit coordinates count cells from the border square's corner (negative,
        // stored as unsigned, outside it).
        for (uint32_t i = 0; i < f.nbits; ++i)
          out += x + xOf(static_cast<int32_t>(f.bit_x[i]) + 0.5 * (n - f.width_at_border) + 0.5,
                         static_cast<int32_t>(f.bit_y[i]) + 0.5 * (n - f.width_at_border) + 0.5) < 0;
        const double b0 = 0.5 * (n - f.width_at_border), b1 = b0 + f.width_at_border;
        const double border_left = x + std::min(std::min(xOf(b0, b0), xOf(b1, b0)), std::min(xOf(b0, b1), xOf(b1, b1)));
        if (out > 3 || border_left < 4) break;
        if (out >= 1) cx = x;
      }
      ASSERT_GT(cx, 0) << "no placement with 1..3 data cells outside";
      std::array<Point2d, 4> truth;
      const cv::Mat frame = drawTag(f, id, side, roll, 0, cx, 240.3, &truth);
      DetectionResult res;
      ASSERT_TRUE(det->detect(viewOf(frame), PixelFormat::kMono8, nullptr, &res).ok());
      ASSERT_EQ(res.detections.size(), 1u) << "cx " << cx;
      EXPECT_EQ(res.detections[0].id, id);
      EXPECT_LT(worstCornerError(res.detections[0], truth), 1.0);
      std::vector<Detection> ref;
      ASSERT_TRUE(at3->detect(viewOf(frame), &ref).ok());
      std::printf("[families] %-17s id %d at the left edge (cx %.1f): ravven %s, AprilTag 3 %zu detection(s)\n",
                  name.c_str(), id, cx, res.detections.empty() ? "-" : std::to_string(res.detections[0].id).c_str(), ref.size());
      ++tried;
    }
    EXPECT_EQ(tried, 2);
  }
}

// A detector for classic and reversed families at once looks for quads of both polarities.
TEST(Families, MixedFamiliesFindBothLayouts) {
  DetectorOptions o;
  o.families = {"tag36h11", "tagStandard41h12"};
  std::unique_ptr<Detector> det;
  ASSERT_TRUE(Detector::create(o, &det).ok());
  for (const std::string& name : o.families) {
    TagFamily fam;
    ASSERT_TRUE(TagFamily::create(name, &fam).ok());
    std::array<Point2d, 4> truth;
    const cv::Mat frame = drawTag(*fam.get(), 5, 90, 20, 10, 300.5, 200.2, &truth);
    DetectionResult r;
    ASSERT_TRUE(det->detect(viewOf(frame), PixelFormat::kMono8, nullptr, &r).ok());
    ASSERT_EQ(r.detections.size(), 1u) << name;
    EXPECT_EQ(r.detections[0].family, name);
    EXPECT_EQ(r.detections[0].id, 5);
    EXPECT_LT(worstCornerError(r.detections[0], truth), 1.0);
  }
}

// The synthetic set's frames of every family (distance and tilt bins, lighting, blur, noise,
// occluded and clipped extras): recall at least AprilTag 3's on the same frames, no false
// positive.
TEST(Families, SyntheticFramesOfEveryFamilyRecallAtLeastAprilTag3s) {
  sim::DatasetSpec spec;
  spec.seed = 7;
  spec.frames_per_bin = 0;
  spec.distractors_per_kind = 0;
  spec.family_frames_per_bin = 1;
  // The tests' share: the near and middle bins, up to 60 degrees (the bench has them all).
  spec.max_distance_m = 2.0;
  spec.max_tilt_deg = 60.0;
  const std::vector<sim::DatasetFrame> set = sim::makeSyntheticSet(spec);
  ASSERT_FALSE(set.empty());
  std::string family;
  Detector* det = nullptr;
  AprilTag3Detector* at3 = nullptr;
  int counted = 0, found = 0, found_at3 = 0, false_positives = 0;
  auto report = [&]() {
    if (family.empty()) return;
    std::printf("[families] %-17s synthetic: %d tags, ravven %d, AprilTag 3 %d, false positives %d\n",
                family.c_str(), counted, found, found_at3, false_positives);
    EXPECT_GE(found, found_at3) << family;
    EXPECT_EQ(false_positives, 0) << family;
  };
  for (const sim::DatasetFrame& f : set) {
    if (f.family != family) {
      report();
      family = f.family;
      counted = found = found_at3 = false_positives = 0;
      det = detectorsFor(family).ravven.get();
      at3 = detectorsFor(family).at3.get();
      ASSERT_TRUE(det != nullptr && at3 != nullptr);
    }
    sim::RenderedScene scene;
    ASSERT_TRUE(sim::renderFrame(f, &scene).ok()) << f.name;
    DetectionResult r;
    ASSERT_TRUE(det->detect(viewOf(scene.image), PixelFormat::kMono8, nullptr, &r).ok());
    std::vector<Detection> ref;
    ASSERT_TRUE(at3->detect(viewOf(scene.image), &ref).ok());
    const auto matches = test::matchesTruth;
    for (const sim::TagGroundTruth& t : scene.truth) {
      if (!t.fully_visible || t.occluded) continue;
      ++counted;
      found += std::any_of(r.detections.begin(), r.detections.end(), [&](const Detection& d) { return matches(d, t); });
      found_at3 += std::any_of(ref.begin(), ref.end(), [&](const Detection& d) { return matches(d, t); });
    }
    for (const Detection& d : r.detections) {
      const bool fp = std::none_of(scene.truth.begin(), scene.truth.end(),
                                   [&](const sim::TagGroundTruth& t) { return matches(d, t); });
      if (fp) std::printf("  false positive on %s: %s id %d hamming %d margin %.1f at (%.1f, %.1f)\n", f.name.c_str(),
                          d.family.c_str(), d.id, d.hamming, d.decision_margin, d.c.x, d.c.y);
      false_positives += fp;
    }
  }
  report();
}

}  // namespace
}  // namespace ravven_tag
