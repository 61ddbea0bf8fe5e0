// Tests of the FPGA supervisor (fpga/supervisor.h) without hardware and without ROS: the emulated
// device's file is the source, a manual clock drives the stall logic (its sleeps advance it), and
// a recording listener sees what the FpgaFrontend nodelet would publish and log.
#include "ravven_tag/fpga/supervisor.h"

#include <sys/stat.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <cstdint>
#include <cstdlib>
#include <cstdio>
#include <string>
#include <vector>

#include "ravven_tag/fpga/emulated_device.h"
#include "ravven_tag/fpga/register_map.h"
#include "support/temp_dir.h"

namespace ravven_tag {
namespace fpga {
namespace {

constexpr int kW = 80;  // a small frame: the stall logic, not the pixels, is under test
constexpr int kH = 60;

using testing_support::TempDir;  // removed with its files at the end of the test

// Time that moves only when told to (and by the supervisor's own sleeps).
class ManualClock : public SupervisorClock {
 public:
  double nowS() override { return t_; }
  uint64_t stampNs() override { return 777000000ull + static_cast<uint64_t>(t_ * 1e9); }
  void sleepMs(int ms) override { t_ += ms / 1000.0; }
  void advance(double s) { t_ += s; }

 private:
  double t_ = 100.0;
};

struct PairSeen {
  uint32_t frame_counter;
  uint64_t stamp_ns;
  std::size_t segments;
};

struct Recorder : SupervisorListener {
  void onPair(const FpgaFrame& held, const std::array<SegmentList, kNumDirections>& lists,
              uint64_t stamp_ns) override {
    std::size_t n = 0;
    for (const SegmentList& l : lists) n += l.segments.size();
    pairs.push_back({held.frame_counter, stamp_ns, n});
  }
  void onStateChange(SupervisorState from, SupervisorState to, const std::string& error) override {
    states.push_back(to);
    if (!error.empty()) errors.push_back(error);
  }
  void onFrameDropped(const std::string& why) override { dropped.push_back(why); }
  void onSourceError(const std::string& why) override { errors.push_back(why); }
  void onConfigError(const std::string& why) override { config_errors.push_back(why); }
  void onNote(const std::string& what, bool warning) override { (warning ? warnings : notes).push_back(what); }

  std::vector<PairSeen> pairs;
  std::vector<SupervisorState> states;
  std::vector<std::string> errors, dropped, config_errors, notes, warnings;
};

// A dark square on a light background, moved by i: blobs and segments in every frame.
std::vector<uint8_t> squareFrame(int i) {
  std::vector<uint8_t> img(static_cast<std::size_t>(kW) * kH, 200);
  for (int y = 12; y < 36; ++y) {
    for (int x = 16 + i % 8; x < 40 + i % 8; ++x) img[static_cast<std::size_t>(y) * kW + x] = 30;
  }
  return img;
}

ImageView<const uint8_t> viewOf(const std::vector<uint8_t>& img) {
  return ImageView<const uint8_t>(img.data(), kW, kH, kW);
}

class SupervisorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_FALSE(tmp_.path().empty());
    path_ = tmp_.path() + "/fpga";
    ASSERT_TRUE(EmulatedDevice::create(path_, kW, kH, 3, &dev_).ok());
    options_.source.kind = FrameSourceKind::kFile;
    options_.source.path = path_;
  }

  void make() { sup_.reset(new FpgaSupervisor(options_, &rec_, &clock_)); }

  // One device frame with capture stamp 1000 + frame number (ns), then `steps` supervisor steps.
  void frame(int i, int steps = 1) {
    const std::vector<uint8_t> img = squareFrame(i);
    EmulatedFrameReport rep;
    ASSERT_TRUE(dev_->writeFrame(viewOf(img), PixelFormat::kMono8, &rep, 1000 + i).ok());
    for (int s = 0; s < steps; ++s) sup_->step();
  }

  TempDir tmp_;
  std::string path_;
  std::unique_ptr<EmulatedDevice> dev_;
  SupervisorOptions options_;
  ManualClock clock_;
  Recorder rec_;
  std::unique_ptr<FpgaSupervisor> sup_;
};

TEST_F(SupervisorTest, PairsEachFrameWithTheListTheNextOneCarries) {
  make();
  sup_->step();  // opens the source; nothing published yet
  ASSERT_EQ(rec_.notes.size(), 1u);
  EXPECT_EQ(sup_->state(), SupervisorState::kNoDevice);
  for (int i = 1; i <= 5; ++i) {
    clock_.advance(0.02);
    frame(i);
  }
  EXPECT_EQ(sup_->state(), SupervisorState::kFpga);
  // Frames 1..4 are handed on (frame 5 waits for its list), each with its own device stamp.
  ASSERT_EQ(rec_.pairs.size(), 4u);
  for (std::size_t k = 0; k < rec_.pairs.size(); ++k) {
    EXPECT_EQ(rec_.pairs[k].frame_counter, static_cast<uint32_t>(k + 1));
    EXPECT_EQ(rec_.pairs[k].stamp_ns, 1000u + k + 1);
    // (Frame 1 is thresholded with the statistics of no frame: the device's previous-frame mode.)
    if (k > 0) EXPECT_GT(rec_.pairs[k].segments, 0u) << "frame " << k + 1;
  }
  const SupervisorStatus st = sup_->status();
  EXPECT_EQ(st.counters.frames_decoded, 5u);
  EXPECT_EQ(st.unpaired, 0u);
  EXPECT_EQ(st.stalls, 0u);
  EXPECT_TRUE(st.open_error.empty());
  ASSERT_EQ(rec_.states.size(), 1u);  // no device -> fpga, once
  EXPECT_EQ(rec_.states[0], SupervisorState::kFpga);
}

TEST_F(SupervisorTest, AutomaticStallTimeoutFollowsTheFramePeriod) {
  make();
  EXPECT_TRUE(sup_->status().auto_stall_timeout);
  EXPECT_DOUBLE_EQ(sup_->status().stall_timeout_s, kStartupStallTimeoutS);
  sup_->step();
  for (int i = 1; i <= 4; ++i) {
    clock_.advance(0.05);
    frame(i);
  }
  // 3 x the longest interval (50 ms).
  EXPECT_NEAR(sup_->status().stall_timeout_s, kStallPeriods * 0.05, 1e-9);
  // A 1 s interval: the timeout grows with it at once; a 2 s one hits the upper bound.
  clock_.advance(1.0);
  frame(5);
  EXPECT_NEAR(sup_->status().stall_timeout_s, kStallPeriods * 1.0, 1e-9);
  clock_.advance(2.0);
  frame(6);
  EXPECT_NEAR(sup_->status().stall_timeout_s, kMaxAutoStallTimeoutS, 1e-9);
  EXPECT_EQ(sup_->status().stalls, 0u);
}

TEST_F(SupervisorTest, FixedTimeoutStallKeepsTheHeldFrameForItsList) {
  options_.stall_timeout_s = 0.5;
  make();
  sup_->step();
  clock_.advance(0.02);
  frame(1);
  clock_.advance(0.02);
  frame(2);
  ASSERT_EQ(rec_.pairs.size(), 1u);
  clock_.advance(0.6);
  sup_->step();
  EXPECT_EQ(sup_->state(), SupervisorState::kStalled);
  SupervisorStatus st = sup_->status();
  EXPECT_EQ(st.stalls, 1u);
  EXPECT_GE(st.stall_detected_after_s, 0.5);
  ASSERT_EQ(rec_.errors.size(), 1u);
  EXPECT_NE(rec_.errors[0].find("stalled"), std::string::npos) << rec_.errors[0];
  // Still stalled: counted once.
  clock_.advance(1.0);
  sup_->step();
  EXPECT_EQ(sup_->status().stalls, 1u);
  // The next frame still carries frame 2's list: paired, and the stream is back.
  frame(3);
  EXPECT_EQ(sup_->state(), SupervisorState::kFpga);
  ASSERT_EQ(rec_.pairs.size(), 2u);
  EXPECT_EQ(rec_.pairs[1].frame_counter, 2u);
  EXPECT_FALSE(sup_->status().auto_stall_timeout);
  EXPECT_DOUBLE_EQ(sup_->status().stall_timeout_s, 0.5);
}

TEST_F(SupervisorTest, FailoverRunsTheCpuFrontEndAndDropsTheStaleHeldFrame) {
  options_.stall_timeout_s = 0.3;
  options_.failover = true;
  make();
  sup_->step();
  frame(1);
  clock_.advance(0.4);
  sup_->step();
  EXPECT_EQ(sup_->state(), SupervisorState::kFailover);
  EXPECT_EQ(sup_->status().failovers, 1u);
  // The CPU front end gives what the device's model gives for the same frame.
  const std::vector<uint8_t> img = squareFrame(7);
  FrontEndFrame cpu;
  ASSERT_TRUE(sup_->runFailover(viewOf(img), PixelFormat::kMono8, &cpu).ok());
  FrontEnd reference(deviceResetOptions());
  FrontEndFrame ref;
  ASSERT_TRUE(reference.process(viewOf(img), PixelFormat::kMono8, &ref).ok());
  for (int d = 0; d < kNumDirections; ++d) EXPECT_EQ(cpu.segments[d].segments.size(), ref.segments[d].segments.size());
  sup_->noteFailoverFrame();
  EXPECT_EQ(sup_->status().failover_frames, 1u);
  // The device is back: frame 1's list arrives, but the failover published since, so no pair.
  frame(2);
  EXPECT_EQ(sup_->state(), SupervisorState::kFpga);
  EXPECT_TRUE(rec_.pairs.empty());
  frame(3);
  ASSERT_EQ(rec_.pairs.size(), 1u);
  EXPECT_EQ(rec_.pairs[0].frame_counter, 2u);
  ASSERT_GE(rec_.states.size(), 3u);
  EXPECT_EQ(rec_.states[rec_.states.size() - 2], SupervisorState::kFailover);
}

TEST_F(SupervisorTest, CorruptAndSkippedFramesAreCountedAndNotPaired) {
  make();
  sup_->step();
  frame(1);
  dev_->flipBitsInNextList(3, 42);
  frame(2);  // carries frame 1's list, corrupted: dropped
  ASSERT_EQ(rec_.dropped.size(), 1u);
  EXPECT_EQ(sup_->status().counters.corrupt_frames, 1u);
  EXPECT_TRUE(rec_.pairs.empty());
  frame(3);  // frame 2 was dropped, so frame 3's list has no held frame
  EXPECT_TRUE(rec_.pairs.empty());
  // Two frames before the next step: frame 4 is skipped, frame 3 loses its list.
  const std::vector<uint8_t> img = squareFrame(4);
  ASSERT_TRUE(dev_->writeFrame(viewOf(img)).ok());
  frame(5);
  EXPECT_TRUE(rec_.pairs.empty());
  EXPECT_EQ(sup_->status().unpaired, 1u);
  EXPECT_EQ(sup_->status().counters.frames_skipped, 1u);
  frame(6);
  ASSERT_EQ(rec_.pairs.size(), 1u);
  EXPECT_EQ(rec_.pairs[0].frame_counter, 5u);
}

TEST_F(SupervisorTest, RequestedOptionsAreCommittedAndTheDeviceTakesThem) {
  make();
  FrontEndOptions wanted = deviceResetOptions();
  wanted.segmenter.min_pixels = 9;
  wanted.binarize.k_lo_q8 = static_cast<uint16_t>(wanted.binarize.k_lo_q8 + 64);
  sup_->requestOptions(wanted);
  sup_->step();  // open, write the registers
  ASSERT_EQ(rec_.config_errors.size(), 1u);
  EXPECT_TRUE(rec_.config_errors[0].empty());
  frame(1);  // the device latches the commit at this frame
  frame(2);
  EXPECT_EQ(dev_->activeOptions().segmenter.min_pixels, 9);
  EXPECT_EQ(dev_->activeOptions().binarize.k_lo_q8, wanted.binarize.k_lo_q8);
  const SupervisorStatus st = sup_->status();
  EXPECT_NE(st.config_applied, 0u);
  EXPECT_FALSE(st.config_refused);
  // The failover front end runs the same options.
  const std::vector<uint8_t> img = squareFrame(3);
  FrontEndFrame cpu, ref;
  ASSERT_TRUE(sup_->runFailover(viewOf(img), PixelFormat::kMono8, &cpu).ok());
  FrontEnd reference(dev_->activeOptions());
  ASSERT_TRUE(reference.process(viewOf(img), PixelFormat::kMono8, &ref).ok());
  for (int d = 0; d < kNumDirections; ++d) EXPECT_EQ(cpu.segments[d].segments.size(), ref.segments[d].segments.size());
}

TEST_F(SupervisorTest, OptionsTheDeviceCannotHoldAreReported) {
  dev_.reset();
  EmulatedDeviceOptions lean;
  lean.capabilities = 0;  // no current-frame statistics
  ASSERT_TRUE(EmulatedDevice::create(path_, kW, kH, 3, &dev_, lean).ok());
  make();
  FrontEndOptions wanted = deviceResetOptions();
  wanted.binarize.statistics_mode = StatisticsMode::kCurrentFrame;
  sup_->requestOptions(wanted);
  sup_->step();
  ASSERT_EQ(rec_.config_errors.size(), 1u);
  EXPECT_EQ(rec_.config_errors[0].rfind("reconfigure: ", 0), 0u) << rec_.config_errors[0];
}

TEST_F(SupervisorTest, RetriesTheOpenAndReportsWhyItFails) {
  options_.source.path = tmp_.path() + "/not-yet";
  options_.reopen_interval_s = 0.5;
  make();
  sup_->step();
  EXPECT_EQ(sup_->state(), SupervisorState::kNoDevice);
  EXPECT_FALSE(sup_->status().open_error.empty());
  // Not due again yet: the step only sleeps.
  sup_->step();
  EXPECT_TRUE(rec_.notes.empty());
  // The device appears; the next due attempt opens it.
  std::unique_ptr<EmulatedDevice> late;
  ASSERT_TRUE(EmulatedDevice::create(options_.source.path, kW, kH, 2, &late).ok());
  clock_.advance(0.6);
  sup_->step();
  EXPECT_EQ(rec_.notes.size(), 1u);
  EXPECT_TRUE(sup_->status().open_error.empty());
  // Without frames the startup timeout runs out: a stall, though the device never streamed.
  clock_.advance(kStartupStallTimeoutS + 0.1);
  sup_->step();
  EXPECT_EQ(sup_->state(), SupervisorState::kStalled);
}

TEST_F(SupervisorTest, ReopensAReplacedEmulatorFileWhileStalled) {
  options_.stall_timeout_s = 0.2;
  make();
  sup_->step();
  frame(1);
  clock_.advance(0.3);
  sup_->step();
  ASSERT_EQ(sup_->state(), SupervisorState::kStalled);
  // The emulator restarts: a new file renamed over the old one.
  const std::string fresh = tmp_.path() + "/fpga.new";
  std::unique_ptr<EmulatedDevice> restarted;
  ASSERT_TRUE(EmulatedDevice::create(fresh, kW, kH, 3, &restarted).ok());
  ASSERT_EQ(std::rename(fresh.c_str(), path_.c_str()), 0);
  sup_->step();
  ASSERT_EQ(rec_.warnings.size(), 1u);
  EXPECT_NE(rec_.warnings[0].find("replaced"), std::string::npos);
  const std::vector<uint8_t> img = squareFrame(2);
  ASSERT_TRUE(restarted->writeFrame(viewOf(img)).ok());
  sup_->step();
  EXPECT_EQ(sup_->state(), SupervisorState::kFpga);
}

TEST(SupervisorState, Names) {
  EXPECT_STREQ(supervisorStateName(SupervisorState::kNoDevice), "no device");
  EXPECT_STREQ(supervisorStateName(SupervisorState::kFpga), "fpga");
  EXPECT_STREQ(supervisorStateName(SupervisorState::kStalled), "stalled");
  EXPECT_STREQ(supervisorStateName(SupervisorState::kFailover), "failover");
}

}  // namespace
}  // namespace fpga
}  // namespace ravven_tag
