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
// The device side (open and reopen, pairing, stall detection and its automatic timeout, fault
// counters, configuration commits, the failover's CPU front end) is fpga::FpgaSupervisor
// (include/ravven_tag/fpga/supervisor.h, ROS-free); this nodelet gives it its parameters, runs its
// loop, and turns what it reports into messages, log lines and diagnostics. Stall timeout:
// ~stall_timeout > 0 is a fixed time in seconds, <= 0 (the default) follows the camera's frame
// period (a fixed 0.2 s declared a 5 Hz camera stalled at every frame).
//
// Threads: one device thread runs the supervisor's step() (it owns the FrameSource, which is not
// thread-safe, and does every register access) while `running_` is set, and is joined in the
// destructor (never a thread that only checks ros::ok(): unloading the nodelet must not hang). The
// image callback (failover) runs on the manager's threads and only uses the supervisor's CPU front
// end, under `failover_mutex_`.
//
// Diagnostics: the StageNodelet status ("<name>: fpga_frontend") and a device status
// ("<name>: fpga device"): source, state (fpga / stalled / failover / no device), frames decoded,
// corrupt frames (check word or structure failed: dropped and counted), overwritten frames,
// stalls, frames skipped, the stall detection delay, the configuration the device applied. A
// stalled stream (no frame within ~stall_timeout) is an ERROR, published at once.
#include <algorithm>
#include <array>
#include <atomic>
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
#include "ravven_tag/fpga/frame_source.h"
#include "ravven_tag/fpga/register_map.h"
#include "ravven_tag/fpga/supervisor.h"
#include "ravven_tag/front_end.h"
#include "ravven_tag/stage_names.h"

namespace ravven_tag {

namespace {

using fpga::SupervisorState;

// Config -> the front-end options the registers hold (the supervisor keeps the device's capacities).
FrontEndOptions optionsFromConfig(const FpgaFrontendConfig& c) {
  FrontEndOptions o = fpga::deviceResetOptions();
  o.preprocess = preprocessFromConfig(c);
  o.kirsch = kirschFromConfig(c);
  o.binarize = binarizeFromConfig(c);
  o.segmenter.min_pixels = c.min_pixels;
  return o;
}

// ROS's clocks for the supervisor: wall time for the stall logic, ros::Time for stamps.
class RosSupervisorClock : public fpga::SupervisorClock {
 public:
  double nowS() override { return ros::WallTime::now().toSec(); }
  uint64_t stampNs() override { return ros::Time::now().toNSec(); }
  void sleepMs(int ms) override { std::this_thread::sleep_for(std::chrono::milliseconds(ms)); }
};

uint64_t parseAddress(const std::string& s) {
  try {
    return std::stoull(s, nullptr, 0);
  } catch (...) {
    return 0;
  }
}

}  // namespace

class FpgaFrontendNodelet : public StageNodelet, private fpga::SupervisorListener {
 public:
  ~FpgaFrontendNodelet() override {
    running_ = false;
    if (device_thread_.joinable()) device_thread_.join();
  }

 private:
  void onInit() override {
    initStage("fpga_frontend");
    ros::NodeHandle& pnh = getPrivateNodeHandle();
    fpga::SupervisorOptions so = readOptions(pnh);
    frame_id_ = pnh.param<std::string>("frame_id", "camera");
    supervisor_.reset(new fpga::FpgaSupervisor(so, this, &clock_));

    device_updater_.reset(new diagnostic_updater::Updater(getNodeHandle(), pnh, getName()));
    device_updater_->setHardwareID("ravven_tag fpga " + so.source.path);
    device_updater_->add("fpga device", this, &FpgaFrontendNodelet::diagnoseDevice);
    device_timer_ = getNodeHandle().createTimer(ros::Duration(0.1), [this](const ros::TimerEvent&) {
      device_updater_->update();
    });

    reconfigure_.reset(new ReconfigureServer(reconfigure_mutex_, pnh));
    reconfigure_->setCallback(
        [this](FpgaFrontendConfig& c, uint32_t) { supervisor_->requestOptions(optionsFromConfig(c)); });
    gray_pub_ = advertiseLazy<sensor_msgs::Image>("preprocess/gray", 5);
    segments_pub_ = advertiseLazy<SegmentArray>("segmenter/segments", 5);
    startLazy();
    running_ = true;
    device_thread_ = std::thread([this] {
      while (running_) supervisor_->step();
    });
  }

  fpga::SupervisorOptions readOptions(ros::NodeHandle& pnh) {
    fpga::SupervisorOptions so;
    fpga::FrameSourceConfig& config = so.source;
    std::string source = pnh.param<std::string>("source", "file");
    config.path = pnh.param<std::string>("device", "/tmp/ravven_fpga");
    if (source == "uio") {
      config.kind = fpga::FrameSourceKind::kUio;
    } else if (source == "devmem") {
      config.kind = fpga::FrameSourceKind::kDevMem;
    } else {
      if (source != "file") NODELET_ERROR("~source '%s' unknown (file, uio, devmem): using file", source.c_str());
      config.kind = fpga::FrameSourceKind::kFile;
    }
    // Physical windows as doubles would lose bits above 2^53; they are below 2^40 on a Zynq, but
    // read them as strings so "0x..." works.
    config.registers.base = parseAddress(pnh.param<std::string>("register_base", "0"));
    config.registers.size = parseAddress(pnh.param<std::string>("register_size", "0x1000"));
    config.buffers.base = parseAddress(pnh.param<std::string>("buffer_base", "0"));
    config.buffers.size = parseAddress(pnh.param<std::string>("buffer_size", "0"));
    config.register_map = pnh.param("register_map", 0);
    config.buffer_map = pnh.param("buffer_map", 1);
    config.use_interrupt = pnh.param("use_interrupt", true);
    config.poll_interval_ms = pnh.param("poll_interval_ms", 2);
    so.stall_timeout_s = pnh.param("stall_timeout", 0.0);
    so.failover = pnh.param("failover", false);
    so.reopen_interval_s = pnh.param("reopen_interval", 0.5);
    return so;
  }

  // Outputs are produced by the device thread whatever the subscribers (the ring must be drained
  // to see stalls); the lazy callbacks only record whether anybody listens.
  void subscribe() override { listened_ = true; }
  void unsubscribe() override { listened_ = false; }

  // ---- What the supervisor reports (device thread) ---------------------------------------------
  void onStateChange(SupervisorState from, SupervisorState to, const std::string& error) override {
    if (from == SupervisorState::kFailover && to != SupervisorState::kFailover) stopFailover();
    setWarning("fpga", to == SupervisorState::kFpga ? "" : std::string("fpga source ") + fpga::supervisorStateName(to));
    if (!error.empty()) reportError(error);
    device_updater_->force_update();
    if (to == SupervisorState::kFailover) startFailover();
  }
  void onFrameDropped(const std::string& why) override { dropFrame(why); }
  void onSourceError(const std::string& why) override { reportError(why); }
  void onConfigError(const std::string& why) override { setConfigError(why); }
  void onNote(const std::string& what, bool warning) override {
    if (warning) {
      NODELET_WARN("%s", what.c_str());
    } else {
      NODELET_INFO("%s", what.c_str());
    }
  }

  // Gray of the held frame + the list that just arrived for it, with the held frame's stamp.
  void onPair(const fpga::FpgaFrame& held, const std::array<SegmentList, kNumDirections>& lists,
              uint64_t stamp_ns) override {
    std_msgs::Header header;
    header.stamp.fromNSec(stamp_ns);
    header.frame_id = frame_id_;
    const Image<uint8_t>& g = held.decoded.gray;
    uint64_t overflow = 0, dropped = 0;
    for (const SegmentList& l : lists) overflow += l.segment_overflow, dropped += l.dropped_pixels;
    setSegmentCounters(overflow, dropped);
    if (listened_ || wanted(gray_pub_) || wanted(segments_pub_)) {
      // One message per frame, written once and published as a shared pointer (never copied
      // again inside the manager).
      publishFrame(header, g, lists);
    }
    frameDone(header);
  }

  void publishFrame(const std_msgs::Header& header, const Image<uint8_t>& g,
                    const std::array<SegmentList, kNumDirections>& lists) {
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

  // ---- Failover: the CPU front end on the camera topic ----------------------------------------
  void startFailover() {
    std::lock_guard<std::mutex> lock(failover_mutex_);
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
    // The FPGA is back: its frames win.
    if (supervisor_->state() != SupervisorState::kFailover || !image_sub_) return;
    PixelFormat format;
    ImageView<const uint8_t> in;
    Status st = imageView(*msg, &format, &in);
    if (!st.ok()) return dropFrame("image: " + st.message);
    st = supervisor_->runFailover(in, format, &cpu_frame_);
    if (!st.ok()) return dropFrame("failover front end: " + st.message);
    std_msgs::Header header = msg->header;
    if (header.frame_id.empty()) header.frame_id = frame_id_;
    publishFrame(header, cpu_frame_.gray, cpu_frame_.segments);
    supervisor_->noteFailoverFrame();
    frameDone(header);
  }

  void diagnoseDevice(diagnostic_updater::DiagnosticStatusWrapper& stat) {
    const fpga::SupervisorStatus st = supervisor_->status();
    const SupervisorState s = st.state;
    if (s == SupervisorState::kStalled || s == SupervisorState::kFailover) {
      stat.summary(diagnostic_msgs::DiagnosticStatus::ERROR,
                   std::string("stalled: no frame within ") + std::to_string(st.stall_timeout_s) + " s" +
                       (s == SupervisorState::kFailover ? "; CPU front end on `image`" : ""));
    } else if (s == SupervisorState::kNoDevice) {
      stat.summary(diagnostic_msgs::DiagnosticStatus::ERROR,
                   st.open_error.empty() ? "waiting for the first frame" : "no device: " + st.open_error);
    } else if (st.config_refused) {
      stat.summary(diagnostic_msgs::DiagnosticStatus::WARN, "the device refused the last configuration");
    } else {
      stat.summary(diagnostic_msgs::DiagnosticStatus::OK, "streaming");
    }
    const fpga::FpgaDecoderCounters& c = st.counters;
    stat.add("source", supervisor_->options().source.path);
    stat.add("state", fpga::supervisorStateName(s));
    stat.add("frames decoded", c.frames_decoded);
    stat.add("corrupt frames", c.corrupt_frames);
    stat.add("overwritten frames", c.overwritten_frames);
    stat.add("frames skipped", c.frames_skipped);
    stat.add("unpaired frames", st.unpaired);
    stat.add("stalls", st.stalls);
    stat.add("stall timeout (s)", st.stall_timeout_s);
    stat.add("stall timeout", st.auto_stall_timeout ? "auto (frame period)" : "fixed");
    stat.add("stall detected after (s)", st.stall_detected_after_s);
    stat.add("failover", supervisor_->options().failover);
    stat.add("failovers", st.failovers);
    stat.add("failover frames", st.failover_frames);
    stat.add("config applied", st.config_applied);
    stat.add("config refused", st.config_refused);
  }

  using ReconfigureServer = dynamic_reconfigure::Server<FpgaFrontendConfig>;
  boost::recursive_mutex reconfigure_mutex_;
  std::unique_ptr<ReconfigureServer> reconfigure_;
  std::unique_ptr<diagnostic_updater::Updater> device_updater_;
  ros::Timer device_timer_;
  ros::Publisher gray_pub_, segments_pub_;
  std::atomic<bool> listened_{false};
  std::string frame_id_;  // fixed after onInit

  RosSupervisorClock clock_;
  std::unique_ptr<fpga::FpgaSupervisor> supervisor_;
  std::atomic<bool> running_{false};
  std::thread device_thread_;

  // Failover (image callback), under failover_mutex_.
  std::mutex failover_mutex_;
  ros::Subscriber image_sub_;
  FrontEndFrame cpu_frame_;
  std::mutex publish_mutex_;  // one publisher at a time on the two outputs
};

}  // namespace ravven_tag

PLUGINLIB_EXPORT_CLASS(ravven_tag::FpgaFrontendNodelet, nodelet::Nodelet)
