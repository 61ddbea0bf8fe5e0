// ravven_tag/FpgaFrontend: stages 1-5 on the FPGA (docs/design.md "FPGA backend"; thesis 4.3,
// Table 7.1). Replaces Preprocess .. Segmenter: it reads the device's frames (FrameSource: a UIO
// device, a /dev/mem window or the emulator's file, include/ravven_tag/fpga/frame_source.h),
// decodes them (FpgaFrameDecoder) and publishes what the CPU chain publishes, so QuadDecodePose
// runs unchanged:
//   device frames -> preprocess/gray (mono8), segmenter/segments (SegmentArray)
//   image (only while failed over) -> the same two topics through the CPU FrontEnd
// The segment list of frame N rides in frame N+1 (the results BRAM is read out during the next
// frame), so gray N is held for one frame and published with segments N, both with frame N's
// stamp (the device's BUFFER_STAMP of N: the camera stamp; the host's time when it is 0).
//
// Parameters (private): ~source (file | uio | devmem), ~device (the path), ~register_base,
// ~register_size, ~buffer_base, ~buffer_size (devmem only: the physical windows), ~register_map,
// ~buffer_map (uio), ~use_interrupt, ~stall_timeout (s), ~failover (bool), ~frame_id,
// ~poll_interval_ms, ~reopen_interval (s). dynamic_reconfigure (cfg/FpgaFrontend.cfg) goes to the
// control registers.
//
// Stall timeout: ~stall_timeout > 0 is a fixed time in seconds. <= 0 (the default) follows the
// camera: kStallPeriods times the longest of the last kStallIntervals frame intervals, within
// [kMinAutoStallTimeoutS, kMaxAutoStallTimeoutS], and kStartupStallTimeoutS until two frames have
// come. So a camera at 1-120 Hz, or one that changes its rate in flight, is never taken for a
// stalled stream (a fixed 0.2 s declared a 5 Hz camera stalled at every frame). A stall keeps the
// frame held for its list: the frame after it still carries that list (the pairing checks the
// frame counters), unless the CPU failover has published frames meanwhile.
//
// Threads: one device thread owns the FrameSource (not thread-safe) and does every register access;
// it runs while `running_` is set and is joined in the destructor (never a thread that only checks
// ros::ok(): unloading the nodelet must not hang). The image callback (failover) runs on the
// manager's threads and only uses the CPU FrontEnd, under `failover_mutex_`.
//
// Diagnostics: the StageNodelet status ("<name>: fpga_frontend") and a device status
// ("<name>: fpga device"): source, state (fpga / stalled / failover / no device), frames decoded,
// corrupt frames (check word or structure failed: dropped and counted), overwritten frames,
// stalls, frames skipped, the stall detection delay, the configuration the device applied. A
// stalled stream (no frame within ~stall_timeout) is an ERROR, published at once.
#include <sys/stat.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cstring>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include <boost/make_shared.hpp>
#include <diagnostic_updater/diagnostic_updater.h>
#include <dynamic_reconfigure/server.h>
#include <pluginlib/class_list_macros.hpp>

#include "common/config_options.h"
#include "common/ros_conversions.h"
#include "common/stage_nodelet.h"
#include "ravven_tag/FpgaFrontendConfig.h"
#include "ravven_tag/fpga/fpga_decoder.h"
#include "ravven_tag/fpga/frame_source.h"
#include "ravven_tag/fpga/register_map.h"
#include "ravven_tag/front_end.h"
#include "ravven_tag/stage_names.h"

namespace ravven_tag {

namespace {

// Config -> the front-end options the registers hold; the capacities are the device's.
FrontEndOptions optionsFromConfig(const FpgaFrontendConfig& c, const FrontEndOptions& device) {
  FrontEndOptions o = device;
  o.preprocess = preprocessFromConfig(c);
  o.kirsch = kirschFromConfig(c);
  o.binarize = binarizeFromConfig(c);
  o.segmenter.min_pixels = c.min_pixels;
  return o;
}

const char* stateName(int s) {
  switch (s) {
    case 0: return "no device";
    case 1: return "fpga";
    case 2: return "stalled";
    default: return "failover";
  }
}

}  // namespace

class FpgaFrontendNodelet : public StageNodelet {
 public:
  ~FpgaFrontendNodelet() override {
    running_ = false;
    if (device_thread_.joinable()) device_thread_.join();
  }

 private:
  enum State : int { kNoDevice = 0, kFpga = 1, kStalled = 2, kFailover = 3 };

  void onInit() override {
    initStage("fpga_frontend");
    ros::NodeHandle& pnh = getPrivateNodeHandle();
    std::string source = pnh.param<std::string>("source", "file");
    config_.path = pnh.param<std::string>("device", "/tmp/ravven_fpga");
    if (source == "uio") {
      config_.kind = fpga::FrameSourceKind::kUio;
    } else if (source == "devmem") {
      config_.kind = fpga::FrameSourceKind::kDevMem;
    } else {
      if (source != "file") NODELET_ERROR("~source '%s' unknown (file, uio, devmem): using file", source.c_str());
      config_.kind = fpga::FrameSourceKind::kFile;
    }
    // Physical windows as doubles would lose bits above 2^53; they are below 2^40 on a Zynq, but
    // read them as strings so "0x..." works.
    config_.registers.base = parseAddress(pnh.param<std::string>("register_base", "0"));
    config_.registers.size = parseAddress(pnh.param<std::string>("register_size", "0x1000"));
    config_.buffers.base = parseAddress(pnh.param<std::string>("buffer_base", "0"));
    config_.buffers.size = parseAddress(pnh.param<std::string>("buffer_size", "0"));
    config_.register_map = pnh.param("register_map", 0);
    config_.buffer_map = pnh.param("buffer_map", 1);
    config_.use_interrupt = pnh.param("use_interrupt", true);
    config_.poll_interval_ms = std::max(1, pnh.param("poll_interval_ms", 2));
    const double stall_timeout = pnh.param("stall_timeout", 0.0);
    auto_stall_timeout_ = stall_timeout <= 0.0;
    stall_timeout_s_ = auto_stall_timeout_ ? kStartupStallTimeoutS : std::max(0.001, stall_timeout);
    failover_ = pnh.param("failover", false);
    frame_id_ = pnh.param<std::string>("frame_id", "camera");
    reopen_interval_s_ = std::max(0.05, pnh.param("reopen_interval", 0.5));

    device_updater_.reset(new diagnostic_updater::Updater(getNodeHandle(), pnh, getName()));
    device_updater_->setHardwareID("ravven_tag fpga " + config_.path);
    device_updater_->add("fpga device", this, &FpgaFrontendNodelet::diagnoseDevice);
    device_timer_ = getNodeHandle().createTimer(ros::Duration(0.1), [this](const ros::TimerEvent&) {
      device_updater_->update();
    });

    reconfigure_.reset(new ReconfigureServer(reconfigure_mutex_, pnh));
    reconfigure_->setCallback([this](FpgaFrontendConfig& c, uint32_t) {
      std::lock_guard<std::mutex> lock(shared_mutex_);
      rc_config_ = c;
      config_dirty_ = true;
    });
    gray_pub_ = advertiseLazy<sensor_msgs::Image>("preprocess/gray", 5);
    segments_pub_ = advertiseLazy<SegmentArray>("segmenter/segments", 5);
    startLazy();
    last_frame_wall_ = ros::WallTime::now();  // the stall deadline runs from the start
    running_ = true;
    device_thread_ = std::thread([this] { deviceLoop(); });
  }

  static uint64_t parseAddress(const std::string& s) {
    try {
      return std::stoull(s, nullptr, 0);
    } catch (...) {
      return 0;
    }
  }

  // Outputs are produced by the device thread whatever the subscribers (the ring must be drained
  // to see stalls); the lazy callbacks only record whether anybody listens.
  void subscribe() override { listened_ = true; }
  void unsubscribe() override { listened_ = false; }

  // ---- Device thread -----------------------------------------------------------------------
  void deviceLoop() {
    ros::WallTime next_open;
    while (running_) {
      if (!source_) {
        if (ros::WallTime::now() < next_open) {
          std::this_thread::sleep_for(std::chrono::milliseconds(20));
          continue;
        }
        next_open = ros::WallTime::now() + ros::WallDuration(reopen_interval_s_);
        openDevice();
        if (!source_) {
          checkStall();
          continue;
        }
      }
      applyConfigIfChanged();
      // Wait in short slices: the running flag and the stall deadline are checked between them.
      const double left_s = stall_timeout_s_ - (ros::WallTime::now() - last_frame_wall_).toSec();
      const int slice_ms = static_cast<int>(std::clamp(left_s * 1000.0 + 1.0, 1.0, 20.0));
      fpga::FrameRef ref;
      Status st = source_->waitFrame(std::chrono::milliseconds(slice_ms), &ref);
      if (st.code == StatusCode::kTimeout) {
        checkStall();
        if (state_ == kStalled || state_ == kFailover) maybeReopenReplacedFile();
        continue;
      }
      if (!st.ok()) {
        reportError("fpga source: " + st.message);
        checkStall();
        std::this_thread::sleep_for(std::chrono::milliseconds(config_.poll_interval_ms));
        continue;
      }
      handleFrame(ref);
    }
  }

  void openDevice() {
    std::unique_ptr<fpga::FrameSource> src;
    const Status st = fpga::openFrameSource(config_, &src);
    {
      std::lock_guard<std::mutex> lock(shared_mutex_);
      open_error_ = st.ok() ? "" : st.message;
    }
    if (!st.ok()) return;
    fpga::FpgaDecoderOptions dopt;
    dopt.stall_timeout_ms = static_cast<int>(stall_timeout_s_ * 1000.0);
    decoder_.reset(new fpga::FpgaFrameDecoder(src.get(), dopt));
    source_ = std::move(src);
    struct stat sb;
    opened_inode_ = ::stat(config_.path.c_str(), &sb) == 0 ? sb.st_ino : 0;
    have_held_ = false;
    last_frame_wall_ = ros::WallTime::now();  // the stall clock starts at open
    resetFramePeriod();
    {
      std::lock_guard<std::mutex> lock(shared_mutex_);
      config_dirty_ = true;  // the node's configuration wins over what the registers held
    }
    NODELET_INFO("fpga source %s open", config_.path.c_str());
  }

  // The emulator replaces its file (rename) when it restarts: a stalled mapping of the old inode
  // is reopened on the new one.
  void maybeReopenReplacedFile() {
    if (config_.kind != fpga::FrameSourceKind::kFile) return;
    struct stat sb;
    if (::stat(config_.path.c_str(), &sb) != 0 || sb.st_ino == opened_inode_) return;
    NODELET_WARN("fpga source %s was replaced: reopening", config_.path.c_str());
    decoder_.reset();
    source_.reset();
    openDevice();
  }

  void applyConfigIfChanged() {
    FpgaFrontendConfig c;
    {
      std::lock_guard<std::mutex> lock(shared_mutex_);
      if (!config_dirty_) return;
      config_dirty_ = false;
      c = rc_config_;
    }
    FrontEndOptions device;
    Status st = fpga::readFrontEndOptions(*source_, &device);
    if (!st.ok()) device = fpga::deviceResetOptions();
    const FrontEndOptions options = optionsFromConfig(c, device);
    uint32_t commit = 0;
    st = fpga::writeFrontEndOptions(source_.get(), options, &commit);
    if (!st.ok()) {
      setConfigError("reconfigure: " + st.message);
      return;
    }
    setConfigError("");
    std::lock_guard<std::mutex> lock(shared_mutex_);
    pending_commit_ = commit;
    commit_pending_ = true;
    cpu_options_ = options;
    cpu_options_dirty_ = true;
  }

  // After each frame: did the device take the last commit, or refuse it?
  void checkCommit() {
    uint32_t applied = 0, errors = 0;
    bool pending;
    uint32_t commit;
    {
      std::lock_guard<std::mutex> lock(shared_mutex_);
      pending = commit_pending_;
      commit = pending_commit_;
    }
    if (!pending || !source_->readRegister(fpga::kRegConfigApplied, &applied).ok() || applied != commit) return;
    source_->readRegister(fpga::kRegErrorFlags, &errors);
    std::lock_guard<std::mutex> lock(shared_mutex_);
    commit_pending_ = false;
    config_applied_ = commit;
    if ((errors & fpga::kErrorBadConfig) != 0) {
      config_refused_ = true;
      source_->writeRegister(fpga::kRegErrorClear, fpga::kErrorBadConfig);
    } else {
      config_refused_ = false;
    }
  }

  void checkStall() {
    const double since = (ros::WallTime::now() - last_frame_wall_).toSec();
    if (since < stall_timeout_s_ || state_ == kStalled || state_ == kFailover) return;
    {
      std::lock_guard<std::mutex> lock(shared_mutex_);
      ++stalls_;
      stall_detected_after_s_ = since;
    }
    // The held frame's list comes with the next frame, late or not (handleFrame pairs by frame
    // counter); only frames the failover publishes meanwhile would make it stale.
    if (failover_) have_held_ = false;
    setState(failover_ ? kFailover : kStalled);
    reportError("fpga stream stalled: no frame within " + std::to_string(stall_timeout_s_) + " s" +
                (failover_ ? " (CPU front end takes over from `image`)" : ""));
    device_updater_->force_update();
    if (failover_) startFailover();
  }

  void handleFrame(const fpga::FrameRef& ref) {
    fpga::FpgaFrame& frame = frames_[current_];
    Status st = decoder_->decodeFrame(ref, &frame);
    {
      std::lock_guard<std::mutex> lock(shared_mutex_);
      counters_ = decoder_->counters();
    }
    if (!st.ok()) {
      // A corrupt or overwritten frame is dropped; the gray held before it has lost its list.
      have_held_ = false;
      dropFrame("fpga frame " + std::to_string(ref.frame_counter) + ": " + st.message);
      noteFrameArrived();
      return;
    }
    // The stamp pair of the buffer, read before the check that the device did not reuse it.
    uint32_t lo = 0, hi = 0;
    const bool have_stamp = source_->readRegister(fpga::regBufferStampLo(ref.index), &lo).ok() &&
                            source_->readRegister(fpga::regBufferStampHi(ref.index), &hi).ok() &&
                            source_->isCurrent(ref);
    const uint64_t stamp_ns = have_stamp ? (static_cast<uint64_t>(hi) << 32) | lo : 0;
    ros::Time stamp;
    if (stamp_ns != 0) {
      stamp.fromNSec(stamp_ns);
    } else {
      stamp = ros::Time::now();
    }
    noteFrameArrived();
    checkCommit();

    // Pair: this frame carries the list of the frame before it, which must be the held one.
    const bool consecutive = have_held_ && ref.frames_skipped == 0 &&
                             fpga::nextFrameCounter(held_counter_) == ref.frame_counter;
    if (consecutive) publishPair(frames_[1 - current_], frame.decoded.segments, held_stamp_);
    {
      std::lock_guard<std::mutex> lock(shared_mutex_);
      if (!consecutive && have_held_) ++unpaired_;
    }
    have_held_ = true;
    held_counter_ = ref.frame_counter;
    held_stamp_ = stamp;
    current_ = 1 - current_;
  }

  void noteFrameArrived() {
    const ros::WallTime now = ros::WallTime::now();
    notePeriod(now);
    last_frame_wall_ = now;
    if (state_ != kFpga) {
      if (state_ == kFailover) stopFailover();
      setState(kFpga);
      device_updater_->force_update();
    }
  }

  // Gray of the held frame + the list that just arrived for it, with the held frame's stamp.
  void publishPair(const fpga::FpgaFrame& held, const std::array<SegmentList, kNumDirections>& lists,
                   const ros::Time& stamp) {
    std_msgs::Header header;
    header.stamp = stamp;
    header.frame_id = frame_id_;
    const Image<uint8_t>& g = held.decoded.gray;
    uint64_t overflow = 0, dropped = 0;
    for (const SegmentList& l : lists) overflow += l.segment_overflow, dropped += l.dropped_pixels;
    setSegmentCounters(overflow, dropped);
    if (listened_ || wanted(gray_pub_) || wanted(segments_pub_)) {
      // One message per frame, written once and published as a shared pointer (never copied
      // again inside the manager).
      sensor_msgs::Image::Ptr gray = boost::make_shared<sensor_msgs::Image>();
      allocatePlanes<uint8_t>(header, g.width(), g.height(), 1, gray.get());
      for (int y = 0; y < g.height(); ++y) {
        std::memcpy(&gray->data[static_cast<std::size_t>(y) * gray->step], &g.at(0, y), g.width());
      }
      SegmentArray::Ptr segments = boost::make_shared<SegmentArray>();
      segments->header = header;
      segmentsToMsg(lists, g.width(), g.height(), segments.get());
      std::lock_guard<std::mutex> lock(publish_mutex_);
      publishShared(gray_pub_, gray);
      publishShared(segments_pub_, segments);
    }
    frameDone(header);
  }

  // ---- Failover: the CPU front end on the camera topic ----------------------------------------
  void startFailover() {
    std::lock_guard<std::mutex> lock(failover_mutex_);
    {
      std::lock_guard<std::mutex> l2(shared_mutex_);
      ++failovers_;
    }
    if (!image_sub_) {
      image_sub_ = getNodeHandle().subscribe("image", queueSize(), &FpgaFrontendNodelet::imageCb, this);
    }
  }

  void stopFailover() {
    // Shut down outside the lock: shutdown() waits for a callback in flight, which may be waiting
    // for this lock.
    ros::Subscriber sub;
    {
      std::lock_guard<std::mutex> lock(failover_mutex_);
      sub = image_sub_;
      image_sub_ = ros::Subscriber();
    }
    sub.shutdown();
  }

  void imageCb(const sensor_msgs::ImageConstPtr& msg) {
    noteInput("image", bufferOf(*msg));
    std::lock_guard<std::mutex> lock(failover_mutex_);
    if (state_ != kFailover || !image_sub_) return;  // the FPGA is back: its frames win
    {
      std::lock_guard<std::mutex> l2(shared_mutex_);
      if (cpu_options_dirty_ || !cpu_front_end_) {
        if (!cpu_front_end_) cpu_front_end_.reset(new FrontEnd(cpu_options_));
        cpu_front_end_->setOptions(cpu_options_);
        cpu_options_dirty_ = false;
      }
    }
    PixelFormat format;
    ImageView<const uint8_t> in;
    Status st = imageView(*msg, &format, &in);
    if (!st.ok()) return dropFrame("image: " + st.message);
    st = cpu_front_end_->process(in, format, &cpu_frame_);
    if (!st.ok()) return dropFrame("failover front end: " + st.message);
    std_msgs::Header header = msg->header;
    if (header.frame_id.empty()) header.frame_id = frame_id_;
    sensor_msgs::Image::Ptr gray = boost::make_shared<sensor_msgs::Image>();
    allocatePlanes<uint8_t>(header, in.width, in.height, 1, gray.get());
    for (int y = 0; y < in.height; ++y) {
      std::memcpy(&gray->data[static_cast<std::size_t>(y) * gray->step], &cpu_frame_.gray.at(0, y), in.width);
    }
    SegmentArray::Ptr segments = boost::make_shared<SegmentArray>();
    segments->header = header;
    segmentsToMsg(cpu_frame_.segments, in.width, in.height, segments.get());
    {
      std::lock_guard<std::mutex> l2(publish_mutex_);
      publishShared(gray_pub_, gray);
      publishShared(segments_pub_, segments);
    }
    {
      std::lock_guard<std::mutex> l2(shared_mutex_);
      ++failover_frames_;
    }
    frameDone(header);
  }

  // ---- Automatic stall timeout (see the top of this file) -------------------------------------
  void resetFramePeriod() {
    have_prev_arrival_ = false;
    intervals_seen_ = 0;
    if (auto_stall_timeout_) setStallTimeout(kStartupStallTimeoutS);
  }

  void notePeriod(const ros::WallTime& now) {
    if (have_prev_arrival_) {
      intervals_[intervals_seen_ % kStallIntervals] = (now - prev_arrival_).toSec();
      ++intervals_seen_;
    }
    prev_arrival_ = now;
    have_prev_arrival_ = true;
    if (!auto_stall_timeout_ || intervals_seen_ == 0) return;
    const std::size_t n = std::min<std::size_t>(intervals_seen_, kStallIntervals);
    const double longest = *std::max_element(intervals_.begin(), intervals_.begin() + n);
    setStallTimeout(std::clamp(kStallPeriods * longest, kMinAutoStallTimeoutS, kMaxAutoStallTimeoutS));
  }

  void setStallTimeout(double s) {
    std::lock_guard<std::mutex> lock(shared_mutex_);
    stall_timeout_s_ = s;
  }

  void setState(State s) {
    state_ = s;
    setWarning("fpga", s == kFpga ? "" : std::string("fpga source ") + stateName(s));
  }

  void diagnoseDevice(diagnostic_updater::DiagnosticStatusWrapper& stat) {
    const State s = static_cast<State>(state_.load());
    std::lock_guard<std::mutex> lock(shared_mutex_);
    if (s == kStalled || s == kFailover) {
      stat.summary(diagnostic_msgs::DiagnosticStatus::ERROR,
                   std::string("stalled: no frame within ") + std::to_string(stall_timeout_s_) + " s" +
                       (s == kFailover ? "; CPU front end on `image`" : ""));
    } else if (s == kNoDevice) {
      stat.summary(diagnostic_msgs::DiagnosticStatus::ERROR,
                   open_error_.empty() ? "waiting for the first frame" : "no device: " + open_error_);
    } else if (config_refused_) {
      stat.summary(diagnostic_msgs::DiagnosticStatus::WARN, "the device refused the last configuration");
    } else {
      stat.summary(diagnostic_msgs::DiagnosticStatus::OK, "streaming");
    }
    const fpga::FpgaDecoderCounters& c = counters_;
    stat.add("source", config_.path);
    stat.add("state", stateName(s));
    stat.add("frames decoded", c.frames_decoded);
    stat.add("corrupt frames", c.corrupt_frames);
    stat.add("overwritten frames", c.overwritten_frames);
    stat.add("frames skipped", c.frames_skipped);
    stat.add("unpaired frames", unpaired_);
    stat.add("stalls", stalls_);
    stat.add("stall timeout (s)", stall_timeout_s_);
    stat.add("stall timeout", auto_stall_timeout_ ? "auto (frame period)" : "fixed");
    stat.add("stall detected after (s)", stall_detected_after_s_);
    stat.add("failover", failover_);
    stat.add("failovers", failovers_);
    stat.add("failover frames", failover_frames_);
    stat.add("config applied", config_applied_);
    stat.add("config refused", config_refused_);
  }

  using ReconfigureServer = dynamic_reconfigure::Server<FpgaFrontendConfig>;
  boost::recursive_mutex reconfigure_mutex_;
  std::unique_ptr<ReconfigureServer> reconfigure_;
  std::unique_ptr<diagnostic_updater::Updater> device_updater_;
  ros::Timer device_timer_;
  ros::Publisher gray_pub_, segments_pub_;
  std::atomic<bool> listened_{false};

  // Automatic stall timeout: kStallPeriods x the longest of the last kStallIntervals intervals.
  static constexpr double kStartupStallTimeoutS = 2.5;  // before two frames: a 1 Hz camera's first
  static constexpr double kMinAutoStallTimeoutS = 0.1;
  static constexpr double kMaxAutoStallTimeoutS = 5.0;
  static constexpr double kStallPeriods = 3.0;
  static constexpr std::size_t kStallIntervals = 16;

  // Fixed after onInit.
  fpga::FrameSourceConfig config_;
  bool auto_stall_timeout_ = true;
  // Written by the device thread (automatic mode) under shared_mutex_; read without the lock by
  // the device thread, with it by the diagnostics.
  double stall_timeout_s_ = kStartupStallTimeoutS;
  double reopen_interval_s_ = 0.5;
  bool failover_ = false;
  std::string frame_id_;

  // Device thread only.
  std::atomic<bool> running_{false};
  std::thread device_thread_;
  std::unique_ptr<fpga::FrameSource> source_;
  std::unique_ptr<fpga::FpgaFrameDecoder> decoder_;
  ino_t opened_inode_ = 0;
  fpga::FpgaFrame frames_[2];  // the held frame and the one being decoded
  int current_ = 0;
  bool have_held_ = false;
  uint32_t held_counter_ = 0;
  ros::Time held_stamp_;
  ros::WallTime last_frame_wall_;
  std::array<double, kStallIntervals> intervals_{};
  std::size_t intervals_seen_ = 0;
  ros::WallTime prev_arrival_;
  bool have_prev_arrival_ = false;
  std::atomic<int> state_{kNoDevice};

  // Under shared_mutex_: configuration hand-over and the device counters.
  std::mutex shared_mutex_;
  FpgaFrontendConfig rc_config_ = FpgaFrontendConfig::__getDefault__();
  bool config_dirty_ = true;
  bool commit_pending_ = false;
  uint32_t pending_commit_ = 0;
  uint32_t config_applied_ = 0;
  bool config_refused_ = false;
  std::string open_error_ = "not opened yet";
  uint64_t stalls_ = 0, failovers_ = 0, failover_frames_ = 0, unpaired_ = 0;
  double stall_detected_after_s_ = 0;
  fpga::FpgaDecoderCounters counters_;  // the decoder's, copied after each frame
  FrontEndOptions cpu_options_ = fpga::deviceResetOptions();
  bool cpu_options_dirty_ = true;

  // Failover (image callback), under failover_mutex_.
  std::mutex failover_mutex_;
  ros::Subscriber image_sub_;
  std::unique_ptr<FrontEnd> cpu_front_end_;
  FrontEndFrame cpu_frame_;
  std::mutex publish_mutex_;  // one publisher at a time on the two outputs
};

}  // namespace ravven_tag

PLUGINLIB_EXPORT_CLASS(ravven_tag::FpgaFrontendNodelet, nodelet::Nodelet)
