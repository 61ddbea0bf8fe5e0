// The FPGA backend's segment stream carries what stages 6-8 need (docs/design.md "FPGA backend";
// stream_format.h extended records; thesis Table 7.1): on synthetic frames
// (sim/dataset.h makeSyntheticSet / renderFrame), the back end run on the lists decoded from the
// extended stream gives exactly the detections it gives on the CPU segmenter's lists, although
// the decoded theta has 11-bit resolution and the feature points carry no theta. The basic
// (thesis) records lack the blob features; how often that changes the detections is printed for
// the record, not asserted.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "ravven_tag/detector.h"
#include "ravven_tag/fpga/stream_format.h"
#include "ravven_tag/front_end.h"
#include "ravven_tag/sim/dataset.h"

namespace ravven_tag {
namespace {

using Lists = std::array<SegmentList, kNumDirections>;

// Detections equal field for field (corners and homography bit for bit: the same arithmetic on
// the same inputs).
bool sameDetections(const DetectionResult& a, const DetectionResult& b, std::string* why) {
  if (a.detections.size() != b.detections.size()) {
    *why = std::to_string(a.detections.size()) + " vs " + std::to_string(b.detections.size()) +
           " detections";
    return false;
  }
  for (std::size_t i = 0; i < a.detections.size(); ++i) {
    const Detection& x = a.detections[i];
    const Detection& y = b.detections[i];
    bool same = x.family == y.family && x.id == y.id && x.hamming == y.hamming &&
                x.decision_margin == y.decision_margin && x.c.x == y.c.x && x.c.y == y.c.y &&
                x.H == y.H;
    for (int k = 0; k < 4; ++k) same = same && x.p[k].x == y.p[k].x && x.p[k].y == y.p[k].y;
    if (!same) {
      *why = "detection " + std::to_string(i) + " (id " + std::to_string(x.id) + " vs " +
             std::to_string(y.id) + ") differs";
      return false;
    }
  }
  return true;
}

// The lists as the host sees them: encoded into the pixel words of a frame of the same size (as
// the device sends frame N's list in frame N+1) and decoded again.
Status throughTheStream(const FrontEndFrame& carrier, const Lists& lists,
                        fpga::SegmentRecordFormat format, Lists* decoded) {
  std::vector<uint64_t> words;
  fpga::EncodeReport rep;
  Status st = fpga::encodeFrame(carrier, lists, &words, &rep, format);
  if (!st.ok()) return st;
  for (int d = 0; d < kNumDirections; ++d) {
    if (rep.segments_dropped[d] != 0) {
      return Status::Error(StatusCode::kCapacityExceeded, "the list did not fit the frame");
    }
  }
  fpga::DecodedFrame out;
  st = fpga::decodeFrame(words.data(), carrier.gray.width(), carrier.gray.height(), &out);
  if (!st.ok()) return st;
  *decoded = out.segments;
  return Status::Ok();
}

TEST(FpgaFeatures, DecodedExtendedListsGiveTheCpuDetections) {
  sim::DatasetSpec spec;
  spec.seed = 20250501;
  spec.frames_per_bin = 1;
  spec.distractors_per_kind = 1;
  const std::vector<sim::DatasetFrame> set = sim::makeSyntheticSet(spec);
  ASSERT_GE(set.size(), 20u);

  DetectorOptions options;
  std::unique_ptr<Detector> detector;
  ASSERT_TRUE(Detector::create(options, &detector).ok());
  FrontEnd front_end(options.front_end);

  int frames = 0, detections = 0, segments = 0, basic_differs = 0;
  std::size_t widest_list = 0;
  // Every third frame: tag frames of every distance and tilt, and a few distractors.
  for (std::size_t f = 0; f < set.size(); f += 3) {
    SCOPED_TRACE(set[f].name);
    sim::RenderedScene scene;
    ASSERT_TRUE(sim::renderFrame(set[f], &scene).ok());
    const ImageView<const uint8_t> image(scene.image.data, scene.image.cols, scene.image.rows,
                                         static_cast<std::ptrdiff_t>(scene.image.step));
    FrontEndFrame frame;
    ASSERT_TRUE(front_end.process(image, PixelFormat::kMono8, &frame).ok());
    const Lists& cpu = frame.segments;
    std::size_t words = fpga::listOverheadWords(fpga::SegmentRecordFormat::kWithFeatures);
    for (const SegmentList& l : cpu) {
      ASSERT_EQ(l.features.size(), l.segments.size());
      segments += static_cast<int>(l.segments.size());
      words += l.segments.size() * fpga::kExtendedRecordWords;
    }
    widest_list = std::max(widest_list, words);

    Lists extended, basic;
    ASSERT_TRUE(
        throughTheStream(frame, cpu, fpga::SegmentRecordFormat::kWithFeatures, &extended).ok());
    ASSERT_TRUE(throughTheStream(frame, cpu, fpga::SegmentRecordFormat::kBasic, &basic).ok());
    for (int d = 0; d < kNumDirections; ++d) {
      ASSERT_EQ(extended[d].features.size(), cpu[d].segments.size());
      EXPECT_TRUE(basic[d].features.empty());
    }

    const ImageView<const uint8_t> gray = frame.gray.cview();
    DetectionResult want, got, got_basic;
    ASSERT_TRUE(detector->detectFromSegments(cpu, gray, nullptr, &want).ok());
    ASSERT_TRUE(detector->detectFromSegments(extended, gray, nullptr, &got).ok());
    ASSERT_TRUE(detector->detectFromSegments(basic, gray, nullptr, &got_basic).ok());
    std::string why;
    EXPECT_TRUE(sameDetections(want, got, &why)) << why;
    if (!sameDetections(want, got_basic, &why)) ++basic_differs;
    ++frames;
    detections += static_cast<int>(want.detections.size());
  }
  std::printf("[fpga features] %d frames, %d segments, %d detections identical through the "
              "extended stream; basic records changed the detections of %d frames; longest "
              "extended list %zu words of %d\n",
              frames, segments, detections, basic_differs, widest_list, 752 * 480);
  EXPECT_GT(detections, frames / 2);  // the frames do have tags the back end finds
  EXPECT_LE(widest_list, static_cast<std::size_t>(752 * 480));
}

}  // namespace
}  // namespace ravven_tag
