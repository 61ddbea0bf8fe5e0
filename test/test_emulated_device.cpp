// Emulated FPGA device + FpgaFrameDecoder, end to end through a FileFrameSource (docs/design.md "FPGA
// backend"; thesis Table 7.1): on synthetic tag scenes the decoded gray equals the input and the
// decoded segment lists equal the CPU front end's lists of the previous frame (endpoints and
// direction exact, theta at 11-bit resolution); every injected fault is detected (bit flips: the
// check word; a truncated list: rejected; a stall: a timeout at the configured deadline); control
// registers written through the FrameSource change what the device produces.
#include "ravven_tag/fpga/emulated_device.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "ravven_tag/fpga/fpga_decoder.h"
#include "ravven_tag/fpga/frame_source.h"
#include "ravven_tag/sim/scene.h"
#include "support/temp_dir.h"

namespace ravven_tag {
namespace fpga {
namespace {

using Lists = std::array<SegmentList, kNumDirections>;

using testing_support::TempDir;  // removed with its files at the end of the test

constexpr int kWidth = 320;
constexpr int kHeight = 240;

// Frame i of a short synthetic sequence: two tags that turn and move a little frame to frame.
Image<uint8_t> sceneFrame(int i) {
  sim::SceneSpec spec;
  spec.camera.width = kWidth;
  spec.camera.height = kHeight;
  spec.camera.fx = spec.camera.fy = 320.0;
  spec.camera.cx = 160.0;
  spec.camera.cy = 120.0;
  sim::TagPlacement a;
  a.id = 3 + i;
  a.rvec = sim::rvecFromRollPitchYaw(0.15 * i, -0.2, 0.1 * i);
  a.tvec = cv::Vec3d(-0.12 + 0.01 * i, 0.0, 0.9);
  sim::TagPlacement b;
  b.id = 20;
  b.size_m = 0.1;
  b.rvec = sim::rvecFromRollPitchYaw(-0.4, 0.3 - 0.05 * i, 0.0);
  b.tvec = cv::Vec3d(0.2, 0.05 * i - 0.05, 1.1);
  spec.tags = {a, b};
  spec.blur_sigma_px = 0.6;
  spec.noise_sigma = 1.5;
  spec.seed = 10 + static_cast<uint64_t>(i);
  sim::RenderedScene scene;
  Image<uint8_t> out;
  if (!sim::renderScene(spec, &scene).ok()) return out;
  out.resize(kWidth, kHeight);
  for (int y = 0; y < kHeight; ++y) {
    for (int x = 0; x < kWidth; ++x) out.at(x, y) = scene.image.at<uint8_t>(y, x);
  }
  return out;
}

// What the decoder must give for a list the front end produced.
Lists expectedFromStream(const Lists& lists) {
  Lists out;
  for (int d = 0; d < kNumDirections; ++d) {
    for (LineSegment s : lists[d].segments) {
      s.theta_q13 = static_cast<int16_t>(theta11ToThetaQ13(thetaQ13ToTheta11(s.theta_q13)));
      out[d].segments.push_back(s);
    }
    // The device sends the extended records: the features come back without their theta.
    for (BlobFeatures f : lists[d].features) {
      for (const auto member : kFeaturePointOrder) (f.*member).theta_q13 = 0;
      f.pixel_count = std::min(f.pixel_count, kStreamCounterMax);
      out[d].features.push_back(f);
    }
    out[d].segment_overflow = lists[d].segment_overflow;
    out[d].dropped_pixels = lists[d].dropped_pixels;
  }
  return out;
}

void expectSameLists(const Lists& expected, const Lists& got, const std::string& what) {
  for (int d = 0; d < kNumDirections; ++d) {
    ASSERT_EQ(expected[d].segments.size(), got[d].segments.size()) << what << " direction " << d;
    for (std::size_t j = 0; j < expected[d].segments.size(); ++j) {
      ASSERT_TRUE(expected[d].segments[j] == got[d].segments[j]) << what << " d " << d << " #" << j;
    }
    ASSERT_EQ(expected[d].features.size(), got[d].features.size()) << what << " direction " << d;
    for (std::size_t j = 0; j < expected[d].features.size(); ++j) {
      ASSERT_TRUE(expected[d].features[j] == got[d].features[j]) << what << " d " << d << " #" << j;
    }
    EXPECT_EQ(expected[d].segment_overflow, got[d].segment_overflow) << what;
    EXPECT_EQ(expected[d].dropped_pixels, got[d].dropped_pixels) << what;
  }
}

std::size_t totalSegments(const Lists& l) {
  std::size_t n = 0;
  for (const SegmentList& s : l) n += s.segments.size();
  return n;
}

// Device + file source + decoder in one temporary directory.
class EmulatedDeviceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_FALSE(tmp_.path().empty());
    EmulatedDeviceOptions o;
    o.stride_words = kWidth + 5;  // VDMA line padding
    ASSERT_TRUE(EmulatedDevice::create(tmp_.path() + "/fpga", kWidth, kHeight, 3, &dev_, o).ok());
    FrameSourceConfig cfg;
    cfg.kind = FrameSourceKind::kFile;
    cfg.path = dev_->path();
    ASSERT_TRUE(openFrameSource(cfg, &source_).ok());
    FpgaDecoderOptions d;
    d.stall_timeout_ms = 150;
    decoder_.reset(new FpgaFrameDecoder(source_.get(), d));
    for (int i = 0; i < 5; ++i) {
      frames_.push_back(sceneFrame(i));
      ASSERT_EQ(frames_.back().width(), kWidth);
    }
  }

  TempDir tmp_;
  std::unique_ptr<EmulatedDevice> dev_;
  std::unique_ptr<FrameSource> source_;
  std::unique_ptr<FpgaFrameDecoder> decoder_;
  std::vector<Image<uint8_t>> frames_;
};

TEST_F(EmulatedDeviceTest, RoundTripEqualsTheCpuFrontEndOfThePreviousFrame) {
  FrontEnd reference(deviceResetOptions());
  FrontEndFrame ref_frame;
  Lists previous;  // empty before the first frame
  std::size_t segments_seen = 0;
  for (int i = 0; i < static_cast<int>(frames_.size()); ++i) {
    EmulatedFrameReport rep;
    ASSERT_TRUE(dev_->writeFrame(frames_[i].cview(), PixelFormat::kMono8, &rep).ok());
    ASSERT_TRUE(rep.written);
    FpgaFrame got;
    const Status st = decoder_->nextFrame(&got);
    ASSERT_TRUE(st.ok()) << st.toString();
    EXPECT_EQ(got.frame_counter, static_cast<uint32_t>(i + 1));
    EXPECT_EQ(got.buffer_index, i % 3);
    ASSERT_TRUE(reference.process(frames_[i].cview(), PixelFormat::kMono8, &ref_frame).ok());
    for (int y = 0; y < kHeight; ++y) {
      for (int x = 0; x < kWidth; ++x) {
        ASSERT_EQ(got.decoded.gray.at(x, y), frames_[i].at(x, y)) << "frame " << i;
        for (int d = 0; d < kNumDirections; ++d) {
          ASSERT_EQ(got.decoded.kirsch[d].at(x, y), kirschByte(ref_frame.kirsch[d].at(x, y)));
        }
      }
    }
    expectSameLists(expectedFromStream(previous), got.decoded.segments, "frame " + std::to_string(i));
    segments_seen += totalSegments(got.decoded.segments);
    // The status registers describe the list the buffer carries.
    for (int d = 0; d < kNumDirections; ++d) {
      uint32_t count = 0;
      ASSERT_TRUE(source_->readRegister(regSegmentCount(d), &count).ok());
      EXPECT_EQ(count, got.decoded.segments[d].segments.size());
    }
    for (int d = 0; d < kNumDirections; ++d) previous[d] = ref_frame.segments[d];
  }
  // Frame 0 has no statistics (hardware mode), so frame 1 carries an empty list; later ones not.
  EXPECT_GT(segments_seen, 20u);
  EXPECT_EQ(decoder_->counters().frames_decoded, frames_.size());
  EXPECT_EQ(decoder_->counters().corrupt_frames, 0u);
}

TEST_F(EmulatedDeviceTest, EachBufferCarriesItsCaptureStamp) {
  // Stamps of frames 0..4 in the ring of 3: each buffer's pair names its own frame, also for a
  // buffer read after the device moved on.
  const uint64_t base = 1700000000ull * 1000000000ull + 123;
  for (int i = 0; i < static_cast<int>(frames_.size()); ++i) {
    EmulatedFrameReport rep;
    const uint64_t stamp = base + static_cast<uint64_t>(i) * 33333333ull + (static_cast<uint64_t>(i) << 33);
    ASSERT_TRUE(dev_->writeFrame(frames_[i].cview(), PixelFormat::kMono8, &rep, stamp).ok());
    uint32_t lo = 0, hi = 0;
    ASSERT_TRUE(source_->readRegister(regBufferStampLo(rep.index), &lo).ok());
    ASSERT_TRUE(source_->readRegister(regBufferStampHi(rep.index), &hi).ok());
    EXPECT_EQ((static_cast<uint64_t>(hi) << 32) | lo, stamp) << "frame " << i;
    if (i >= 1) {
      const int older = (rep.index + 2) % 3;  // the buffer of frame i - 1
      ASSERT_TRUE(source_->readRegister(regBufferStampLo(older), &lo).ok());
      ASSERT_TRUE(source_->readRegister(regBufferStampHi(older), &hi).ok());
      EXPECT_EQ((static_cast<uint64_t>(hi) << 32) | lo,
                base + static_cast<uint64_t>(i - 1) * 33333333ull + (static_cast<uint64_t>(i - 1) << 33));
    }
  }
  uint32_t version = 0;
  ASSERT_TRUE(source_->readRegister(kRegVersion, &version).ok());
  EXPECT_EQ(version & 0xFFFFu, kVersionMinor);
  EXPECT_GE(kVersionMinor, 1u);  // the stamp table is a version 1.1 addition
}

TEST(EmulatedDevice, BasicRecordFormatCarriesNoFeatures) {
  TempDir tmp;
  ASSERT_FALSE(tmp.path().empty());
  EmulatedDeviceOptions o;
  o.record_format = SegmentRecordFormat::kBasic;
  std::unique_ptr<EmulatedDevice> dev;
  ASSERT_TRUE(EmulatedDevice::create(tmp.path() + "/fpga", kWidth, kHeight, 2, &dev, o).ok());
  FrameSourceConfig cfg;
  cfg.kind = FrameSourceKind::kFile;
  cfg.path = dev->path();
  std::unique_ptr<FrameSource> source;
  ASSERT_TRUE(openFrameSource(cfg, &source).ok());
  FpgaFrameDecoder decoder(source.get());
  std::size_t seen = 0;
  for (int i = 0; i < 4; ++i) {
    ASSERT_TRUE(dev->writeFrame(sceneFrame(i).cview()).ok());
    FpgaFrame got;
    ASSERT_TRUE(decoder.nextFrame(&got).ok());
    EXPECT_EQ(got.decoded.stream.format, SegmentRecordFormat::kBasic);
    for (const SegmentList& l : got.decoded.segments) {
      EXPECT_TRUE(l.features.empty());
      seen += l.segments.size();
    }
  }
  EXPECT_GT(seen, 0u);
  o.record_format = static_cast<SegmentRecordFormat>(9);
  EXPECT_EQ(EmulatedDevice::create(tmp.path() + "/bad", kWidth, kHeight, 2, &dev, o).code,
            StatusCode::kInvalidArgument);
}

TEST_F(EmulatedDeviceTest, EveryBitFlipFaultFailsTheCheckWord) {
  // Two frames first, so the lists carried from here on are not empty.
  FpgaFrame got;
  for (int i = 0; i < 2; ++i) {
    ASSERT_TRUE(dev_->writeFrame(frames_[i].cview()).ok());
    ASSERT_TRUE(decoder_->nextFrame(&got).ok());
  }
  int frame = 2;
  uint64_t corrupt = 0;
  for (int flips : {1, 2, 3}) {
    for (uint64_t seed = 1; seed <= 4; ++seed) {
      dev_->flipBitsInNextList(flips, seed * 31 + flips);
      EmulatedFrameReport rep;
      ASSERT_TRUE(dev_->writeFrame(frames_[frame++ % 5].cview(), PixelFormat::kMono8, &rep).ok());
      ASSERT_EQ(rep.flipped_bits.size(), static_cast<std::size_t>(flips));
      ASSERT_GT(rep.encode.list_words, static_cast<std::size_t>(kListOverheadWords));
      const Status st = decoder_->nextFrame(&got);
      EXPECT_EQ(st.code, StatusCode::kCorruptStream) << flips << " flips, seed " << seed;
      EXPECT_NE(st.message.find("CRC mismatch"), std::string::npos) << st.message;
      ++corrupt;
      EXPECT_EQ(decoder_->counters().corrupt_frames, corrupt);
    }
  }
  // Flips anywhere in the list words (field codes, check words): still never accepted.
  for (uint64_t seed = 1; seed <= 12; ++seed) {
    dev_->flipBitsInNextList(1 + static_cast<int>(seed % 5), seed, BitFlipTarget::kListAnyBit);
    ASSERT_TRUE(dev_->writeFrame(frames_[frame++ % 5].cview()).ok());
    EXPECT_EQ(decoder_->nextFrame(&got).code, StatusCode::kCorruptStream) << "seed " << seed;
  }
  // The fault was one frame's: the next one decodes.
  ASSERT_TRUE(dev_->writeFrame(frames_[0].cview()).ok());
  EXPECT_TRUE(decoder_->nextFrame(&got).ok());
}

TEST_F(EmulatedDeviceTest, TruncatedListsAreRejected) {
  FpgaFrame got;
  for (int i = 0; i < 2; ++i) {
    ASSERT_TRUE(dev_->writeFrame(frames_[i].cview()).ok());
    ASSERT_TRUE(decoder_->nextFrame(&got).ok());
  }
  EmulatedFrameReport rep;
  ASSERT_TRUE(dev_->writeFrame(frames_[2].cview(), PixelFormat::kMono8, &rep).ok());
  ASSERT_TRUE(decoder_->nextFrame(&got).ok());
  const std::size_t n = rep.encode.list_words;
  ASSERT_GT(n, static_cast<std::size_t>(kListOverheadWords));
  int frame = 3;
  for (std::size_t keep : {std::size_t{0}, std::size_t{1}, std::size_t{5}, n / 2, n - 26, n - 2, n - 1}) {
    dev_->truncateNextList(keep);
    ASSERT_TRUE(dev_->writeFrame(frames_[frame % 5].cview(), PixelFormat::kMono8, &rep).ok());
    ++frame;
    if (keep >= rep.encode.list_words) continue;  // this frame's list happened to be shorter
    EXPECT_EQ(rep.truncated_to, keep);
    const Status st = decoder_->nextFrame(&got);
    EXPECT_EQ(st.code, StatusCode::kCorruptStream) << "kept " << keep << " of " << rep.encode.list_words;
  }
  EXPECT_GE(decoder_->counters().corrupt_frames, 5u);
}

TEST_F(EmulatedDeviceTest, AStallIsReportedAtTheDeadline) {
  FpgaFrame got;
  ASSERT_TRUE(dev_->writeFrame(frames_[0].cview()).ok());
  ASSERT_TRUE(decoder_->nextFrame(&got).ok());
  dev_->setStalled(true);
  EmulatedFrameReport rep;
  ASSERT_TRUE(dev_->writeFrame(frames_[1].cview(), PixelFormat::kMono8, &rep).ok());
  EXPECT_FALSE(rep.written);
  const auto t0 = std::chrono::steady_clock::now();
  const Status st = decoder_->nextFrame(&got);
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(st.code, StatusCode::kTimeout) << st.toString();
  EXPECT_EQ(decoder_->counters().stalls, 1u);
  // The issue's acceptance: reported no earlier than the deadline and within 100 ms after it.
  EXPECT_GE(ms, 150.0);
  EXPECT_LE(ms, 250.0);
  dev_->setStalled(false);
  ASSERT_TRUE(dev_->writeFrame(frames_[2].cview()).ok());
  EXPECT_TRUE(decoder_->nextFrame(&got).ok());
  EXPECT_EQ(got.frame_counter, 2u);
}

TEST_F(EmulatedDeviceTest, ControlRegistersChangeTheOutput) {
  // Current-frame statistics so that each frame's list depends on that frame only; one image
  // repeated, so only the options differ.
  const Image<uint8_t>& img = frames_[2];
  const auto listsWith = [&](const FrontEndOptions& o, Lists* lists) {
    uint32_t commit = 0;
    ASSERT_TRUE(writeFrontEndOptions(source_.get(), o, &commit).ok());
    EmulatedFrameReport rep;
    ASSERT_TRUE(dev_->writeFrame(img.cview(), PixelFormat::kMono8, &rep).ok());  // latched here
    ASSERT_TRUE(rep.config_latched);
    ASSERT_FALSE(rep.config_rejected);
    ASSERT_TRUE(dev_->writeFrame(img.cview()).ok());  // carries the list of the frame above
    FpgaFrame got;
    ASSERT_TRUE(decoder_->nextFrame(&got).ok());
    *lists = got.decoded.segments;
    // Exactly what the CPU front end gives with the same options.
    FrontEnd cpu(o);
    FrontEndFrame f;
    ASSERT_TRUE(cpu.process(img.cview(), PixelFormat::kMono8, &f).ok());
    expectSameLists(expectedFromStream(f.segments), *lists, "options via registers");
  };
  FrontEndOptions o = deviceResetOptions();
  o.binarize.statistics_mode = StatisticsMode::kCurrentFrame;
  Lists defaults, base, high, very_high;
  listsWith(o, &defaults);
  // With the default t_mag every pixel above the high threshold also passes the low one with the
  // gradient gate, so k_hi alone changes nothing on this scene (measured: 166 segments either
  // way); with the gate closed (t_mag at its maximum) the high threshold is the only path and k_hi
  // decides. The segment count is not monotonic in k_hi (thinner bands break into more blobs:
  // 158 at k_hi = 7, 400 at 9), so the test asserts that the output changes, equals the CPU front
  // end with the same options each time, and vanishes for a threshold nothing reaches.
  o.binarize.t_mag_q13 = 32767;
  o.binarize.threshold_cap_q8 = 0;  // with the cap (default 0.24) no threshold is out of reach
  listsWith(o, &base);
  o.binarize.k_hi_q8 = 9 * 256;
  listsWith(o, &high);
  o.binarize.k_hi_q8 = 40 * 256;
  listsWith(o, &very_high);
  EXPECT_GT(totalSegments(defaults), 0u);
  EXPECT_GT(totalSegments(base), 0u);
  EXPECT_GT(totalSegments(high), 0u);
  bool changed = false;
  for (int d = 0; d < kNumDirections; ++d) {
    changed = changed || !(base[d].segments == high[d].segments);
  }
  EXPECT_TRUE(changed) << "k_hi 7 -> 9 left the stream unchanged";
  EXPECT_EQ(totalSegments(very_high), 0u);

  // THRESHOLD_CAP_Q8 (version 1.5): latched, read back and honoured. 0.24 (the cap of cluttered
  // frames) and a cap low enough to bound this plain scene's thresholds (so the lists change).
  o = deviceResetOptions();
  o.binarize.statistics_mode = StatisticsMode::kCurrentFrame;
  Lists capped, capped_low;
  o.binarize.threshold_cap_q8 = 61;
  listsWith(o, &capped);
  EXPECT_EQ(dev_->activeOptions().binarize.threshold_cap_q8, 61);
  uint32_t cap_reg = 0;
  ASSERT_TRUE(source_->readRegister(kRegThresholdCapQ8, &cap_reg).ok());
  EXPECT_EQ(cap_reg, 61u);
  FrontEndOptions read_back;
  ASSERT_TRUE(readFrontEndOptions(*source_, &read_back).ok());
  EXPECT_EQ(read_back.binarize.threshold_cap_q8, 61);
  o.binarize.threshold_cap_q8 = 4;
  listsWith(o, &capped_low);
  bool cap_changed = false;
  for (int d = 0; d < kNumDirections; ++d) {
    cap_changed = cap_changed || !(defaults[d].segments == capped_low[d].segments);
  }
  EXPECT_TRUE(cap_changed) << "a threshold cap of 4/256 left the stream unchanged";

  // A commit that fails the option checks is refused: old options kept, error flag set.
  const FrontEndOptions before = dev_->activeOptions();
  ASSERT_TRUE(source_->writeRegister(kRegKLoQ8, 5000).ok());
  ASSERT_TRUE(source_->writeRegister(kRegKHiQ8, 100).ok());
  uint32_t commit = 0;
  ASSERT_TRUE(source_->readRegister(kRegConfigCommit, &commit).ok());
  ASSERT_TRUE(source_->writeRegister(kRegConfigCommit, commit + 1).ok());
  EmulatedFrameReport rep;
  ASSERT_TRUE(dev_->writeFrame(img.cview(), PixelFormat::kMono8, &rep).ok());
  EXPECT_TRUE(rep.config_rejected);
  EXPECT_EQ(dev_->activeOptions().binarize.k_hi_q8, before.binarize.k_hi_q8);
  uint32_t flags = 0, applied = 0;
  ASSERT_TRUE(source_->readRegister(kRegErrorFlags, &flags).ok());
  ASSERT_TRUE(source_->readRegister(kRegConfigApplied, &applied).ok());
  EXPECT_NE(flags & kErrorBadConfig, 0u);
  EXPECT_EQ(applied, commit + 1);
  ASSERT_TRUE(source_->writeRegister(kRegErrorClear, kErrorBadConfig).ok());
  ASSERT_TRUE(dev_->writeFrame(img.cview()).ok());
  ASSERT_TRUE(source_->readRegister(kRegErrorFlags, &flags).ok());
  EXPECT_EQ(flags & kErrorBadConfig, 0u);
}

TEST_F(EmulatedDeviceTest, ResetAndEnableBehaveAsTheHardware) {
  FpgaFrame got;
  FrontEndOptions o = deviceResetOptions();
  o.binarize.statistics_mode = StatisticsMode::kCurrentFrame;
  ASSERT_TRUE(writeFrontEndOptions(source_.get(), o).ok());
  ASSERT_TRUE(dev_->writeFrame(frames_[1].cview()).ok());
  ASSERT_TRUE(decoder_->nextFrame(&got).ok());
  // Reset drops the pending list: the next frame carries an empty one.
  uint32_t control = 0;
  ASSERT_TRUE(source_->readRegister(kRegControl, &control).ok());
  ASSERT_TRUE(source_->writeRegister(kRegControl, control | kControlReset).ok());
  ASSERT_TRUE(dev_->writeFrame(frames_[1].cview()).ok());
  ASSERT_TRUE(decoder_->nextFrame(&got).ok());
  EXPECT_EQ(totalSegments(got.decoded.segments), 0u);
  EXPECT_EQ(dev_->readRegister(kRegControl) & kControlReset, 0u) << "self-clearing";
  ASSERT_TRUE(dev_->writeFrame(frames_[1].cview()).ok());
  ASSERT_TRUE(decoder_->nextFrame(&got).ok());
  EXPECT_GT(totalSegments(got.decoded.segments), 0u);
  // Disabled: nothing is published.
  ASSERT_TRUE(source_->writeRegister(kRegControl, 0).ok());
  EmulatedFrameReport rep;
  ASSERT_TRUE(dev_->writeFrame(frames_[1].cview(), PixelFormat::kMono8, &rep).ok());
  EXPECT_FALSE(rep.written);
  FrameRef ref;
  EXPECT_EQ(source_->waitFrame(std::chrono::milliseconds(5), &ref).code, StatusCode::kTimeout);
}

// The same device with the lists after the pixel words (ListLayout::kAfterPixels): each buffer
// carries its own frame's lists, so nothing is held for a frame.
class EmulatedDeviceAfterPixelsTest : public EmulatedDeviceTest {
 protected:
  void SetUp() override {
    ASSERT_FALSE(tmp_.path().empty());
    EmulatedDeviceOptions o;
    o.stride_words = kWidth + 5;
    o.list_layout = ListLayout::kAfterPixels;
    o.initial.segmenter.segment_capacity = 4096;  // the regions hold 4096 records a direction
    ASSERT_TRUE(EmulatedDevice::create(tmp_.path() + "/fpga", kWidth, kHeight, 3, &dev_, o).ok());
    FrameSourceConfig cfg;
    cfg.kind = FrameSourceKind::kFile;
    cfg.path = dev_->path();
    ASSERT_TRUE(openFrameSource(cfg, &source_).ok());
    FpgaDecoderOptions d;
    d.stall_timeout_ms = 150;
    decoder_.reset(new FpgaFrameDecoder(source_.get(), d));
    for (int i = 0; i < 5; ++i) frames_.push_back(sceneFrame(i));
  }
};

TEST_F(EmulatedDeviceAfterPixelsTest, EachBufferCarriesTheListOfItsOwnFrame) {
  uint32_t layout = 0, offset = 0, region = 0, buffer = 0;
  ASSERT_TRUE(source_->readRegister(kRegListLayout, &layout).ok());
  ASSERT_TRUE(source_->readRegister(kRegListOffsetBytes, &offset).ok());
  ASSERT_TRUE(source_->readRegister(kRegListDirectionBytes, &region).ok());
  ASSERT_TRUE(source_->readRegister(kRegBufferBytes, &buffer).ok());
  EXPECT_EQ(layout, 1u);
  EXPECT_EQ(offset, static_cast<uint32_t>((kWidth + 5) * kHeight * 8));
  EXPECT_EQ(region, directionRegionBytes(4096));
  EXPECT_GE(buffer, offset + 4 * region);
  FrontEnd reference(deviceResetOptions());
  FrontEndFrame ref_frame;
  std::size_t segments_seen = 0;
  for (int round = 0; round < 2; ++round) {  // the second round over buffers holding older lists
    for (int i = 0; i < static_cast<int>(frames_.size()); ++i) {
      EmulatedFrameReport rep;
      ASSERT_TRUE(dev_->writeFrame(frames_[i].cview(), PixelFormat::kMono8, &rep).ok());
      FpgaFrame got;
      const Status st = decoder_->nextFrame(&got);
      ASSERT_TRUE(st.ok()) << st.toString();
      EXPECT_TRUE(got.decoded.list_of_this_frame);
      ASSERT_TRUE(reference.process(frames_[i].cview(), PixelFormat::kMono8, &ref_frame).ok());
      for (int y = 0; y < kHeight; y += 7) {
        for (int x = 0; x < kWidth; ++x) ASSERT_EQ(got.decoded.gray.at(x, y), frames_[i].at(x, y));
      }
      expectSameLists(expectedFromStream(ref_frame.segments), got.decoded.segments,
                      "round " + std::to_string(round) + " frame " + std::to_string(i));
      segments_seen += totalSegments(got.decoded.segments);
      for (int d = 0; d < kNumDirections; ++d) {
        uint32_t count = 0;
        ASSERT_TRUE(source_->readRegister(regSegmentCount(d), &count).ok());
        EXPECT_EQ(count, got.decoded.segments[d].segments.size());
      }
    }
  }
  EXPECT_GT(segments_seen, 40u);
  EXPECT_EQ(decoder_->counters().corrupt_frames, 0u);
}

TEST_F(EmulatedDeviceAfterPixelsTest, FlippedBitsAndTruncatedListsAreRejected) {
  FpgaFrame got;
  ASSERT_TRUE(dev_->writeFrame(frames_[0].cview()).ok());
  ASSERT_TRUE(decoder_->nextFrame(&got).ok());
  int frame = 1, crc = 0, corrupt = 0;
  for (uint64_t seed = 1; seed <= 12; ++seed) {
    dev_->flipBitsInNextList(1 + static_cast<int>(seed % 3), seed,
                             seed <= 8 ? BitFlipTarget::kListPayload : BitFlipTarget::kListAnyBit);
    ASSERT_TRUE(dev_->writeFrame(frames_[frame++ % 5].cview()).ok());
    const Status st = decoder_->nextFrame(&got);
    EXPECT_EQ(st.code, StatusCode::kCorruptStream) << "seed " << seed;
    if (st.message.find("CRC mismatch") != std::string::npos) ++crc;
    ++corrupt;
  }
  EXPECT_GE(crc, 6);  // payload flips are what the check words are for
  EmulatedFrameReport rep;
  for (std::size_t keep : {std::size_t{0}, std::size_t{3}, std::size_t{40}, std::size_t{200}}) {
    dev_->truncateNextList(keep);
    ASSERT_TRUE(dev_->writeFrame(frames_[frame++ % 5].cview(), PixelFormat::kMono8, &rep).ok());
    if (keep >= rep.encode.list_words) continue;
    EXPECT_EQ(decoder_->nextFrame(&got).code, StatusCode::kCorruptStream) << "kept " << keep;
    ++corrupt;
  }
  EXPECT_EQ(decoder_->counters().corrupt_frames, static_cast<uint64_t>(corrupt));
  ASSERT_TRUE(dev_->writeFrame(frames_[0].cview()).ok());
  EXPECT_TRUE(decoder_->nextFrame(&got).ok());
}

TEST(EmulatedDevice, ListsAfterThePixelWordsNeedACapacity) {
  TempDir tmp;
  std::unique_ptr<EmulatedDevice> dev;
  EmulatedDeviceOptions o;
  o.list_layout = ListLayout::kAfterPixels;
  o.initial.segmenter.segment_capacity = 0;
  EXPECT_EQ(EmulatedDevice::create(tmp.path() + "/a", 64, 48, 2, &dev, o).code, StatusCode::kInvalidArgument);
  o.initial.segmenter.segment_capacity = 70000;
  EXPECT_NE(EmulatedDevice::create(tmp.path() + "/b", 64, 48, 2, &dev, o).code, StatusCode::kOk);
  o.initial.segmenter.segment_capacity = 1;  // one record a direction: the rest counted as overflow
  ASSERT_TRUE(EmulatedDevice::create(tmp.path() + "/c", 64, 48, 2, &dev, o).ok());
}

TEST(EmulatedDevice, RefusesBadArguments) {
  TempDir tmp;
  std::unique_ptr<EmulatedDevice> dev;
  EXPECT_EQ(EmulatedDevice::create(tmp.path() + "/a", 4, 4, 2, &dev).code, StatusCode::kImageTooSmall);
  EXPECT_EQ(EmulatedDevice::create(tmp.path() + "/a", 64, 64, 0, &dev).code, StatusCode::kInvalidArgument);
  EXPECT_EQ(EmulatedDevice::create(tmp.path() + "/a", 64, 64, kMaxBuffers + 1, &dev).code,
            StatusCode::kInvalidArgument);
  EmulatedDeviceOptions o;
  o.stride_words = 10;
  EXPECT_EQ(EmulatedDevice::create(tmp.path() + "/a", 64, 64, 2, &dev, o).code, StatusCode::kInvalidArgument);
  EXPECT_EQ(EmulatedDevice::create(tmp.path() + "/no/such/dir/a", 64, 64, 2, &dev).code, StatusCode::kIoError);
  ASSERT_TRUE(EmulatedDevice::create(tmp.path() + "/a", 64, 64, 2, &dev).ok());
  Image<uint8_t> wrong(32, 32, 0);
  EXPECT_EQ(dev->writeFrame(wrong.cview()).code, StatusCode::kInvalidArgument);
  EXPECT_EQ(dev->readRegister(kRegFrameCounter), 0u);
  EXPECT_EQ(dev->readRegister(kRegisterPageBytes), 0u);  // outside the page: 0, no crash
}

}  // namespace
}  // namespace fpga
}  // namespace ravven_tag
