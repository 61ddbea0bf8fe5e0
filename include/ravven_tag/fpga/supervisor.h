// The supervisor of the FPGA front end (docs/design.md "FPGA backend"): what the FpgaFrontend
// nodelet does with the device besides ROS. One pass of its loop (step()) opens the FrameSource
// when it is due (again after a failure, every reopen_interval_s), applies a requested
// configuration, waits one short slice for a frame, decodes it and pairs it with the frame before:
// the segment list of frame N rides in frame N+1 (the results BRAM is read out during the next
// frame), so frame N is held for one frame and handed on with the list frame N+1 brought, when the
// two are consecutive (frame counters, nothing skipped); a device with the lists after the pixel
// words (LIST_LAYOUT 1) brings each frame's own list, and that frame is handed on at once. It also
//  * detects stalls: no frame within the stall timeout. A timeout > 0 is fixed; <= 0 follows the
//    camera: kStallPeriods times the longest of the last kStallIntervals frame intervals, within
//    [kMinAutoStallTimeoutS, kMaxAutoStallTimeoutS], and kStartupStallTimeoutS until two frames
//    have come, so a camera at 1-120 Hz, or one that changes its rate in flight, is never taken for
//    a stalled stream. A stall keeps the frame held for its list (the frame after the stall still
//    carries it) unless the CPU failover takes over, whose frames make it stale;
//  * restarts: the emulator replaces its file (rename) when it restarts; a stalled mapping of the
//    old inode is reopened on the new one;
//  * counts the faults: corrupt and overwritten frames (the decoder's), unpaired frames, stalls,
//    failovers and the frames the failover front end produced;
//  * follows configuration commits: CONFIG_APPLIED against the commit written, and whether the
//    device refused it (ERROR_FLAGS.bad_config, then cleared);
//  * runs the CPU front end on camera images while failed over (runFailover).
// What happens is reported to a SupervisorListener on the thread that calls step(). Time comes from
// a SupervisorClock (tests give their own).
//
// Threads: step() from one thread (it owns the FrameSource, which is not thread-safe, and does every
// register access). requestOptions(), state(), status() from any thread; runFailover() and
// noteFailoverFrame() from one thread at a time (any).
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>

#include "ravven_tag/fpga/fpga_decoder.h"
#include "ravven_tag/fpga/frame_source.h"
#include "ravven_tag/fpga/register_map.h"
#include "ravven_tag/front_end.h"
#include "ravven_tag/image.h"
#include "ravven_tag/segmenter.h"
#include "ravven_tag/status.h"

namespace ravven_tag {
namespace fpga {

enum class SupervisorState : int {
  kNoDevice = 0,  // not opened yet, or no frame since the open
  kFpga = 1,      // streaming
  kStalled = 2,   // no frame within the stall timeout
  kFailover = 3,  // stalled, and the CPU front end runs on the camera images
};
// "no device", "fpga", "stalled", "failover".
const char* supervisorStateName(SupervisorState s);

struct SupervisorOptions {
  FrameSourceConfig source;
  // > 0: a fixed stall timeout, seconds (at least 0.001). <= 0: automatic (see the top).
  double stall_timeout_s = 0;
  // On a stall, state kFailover (the caller feeds camera images to runFailover) instead of kStalled.
  bool failover = false;
  // Seconds between attempts to open the device (at least 0.05).
  double reopen_interval_s = 0.5;
};

// The automatic stall timeout: kStallPeriods x the longest of the last kStallIntervals intervals.
constexpr double kStartupStallTimeoutS = 2.5;  // before two frames: a 1 Hz camera's first
constexpr double kMinAutoStallTimeoutS = 0.1;
constexpr double kMaxAutoStallTimeoutS = 5.0;
constexpr double kStallPeriods = 3.0;
constexpr std::size_t kStallIntervals = 16;

// A snapshot for diagnostics.
struct SupervisorStatus {
  SupervisorState state = SupervisorState::kNoDevice;
  std::string open_error = "not opened yet";  // the last open's error, empty once open
  FpgaDecoderCounters counters;  // the decoder's since the last open, after the last frame
  uint64_t unpaired = 0;         // held frames whose list never came (the next was not consecutive)
  uint64_t stalls = 0;
  uint64_t failovers = 0;
  uint64_t failover_frames = 0;  // noteFailoverFrame() calls
  double stall_timeout_s = kStartupStallTimeoutS;
  bool auto_stall_timeout = true;
  double stall_detected_after_s = 0;  // the time without a frame when the last stall was declared
  uint32_t config_applied = 0;        // CONFIG_APPLIED of the last commit the device took
  bool config_refused = false;        // ... and it refused that configuration
};

class SupervisorListener {
 public:
  virtual ~SupervisorListener() = default;
  // Frame `held` (gray, Kirsch) with its segment lists, which came with the frame after it.
  // stamp_ns: the device's BUFFER_STAMP of the held frame, else the clock's stampNs() at its arrival.
  virtual void onPair(const FpgaFrame& held, const std::array<SegmentList, kNumDirections>& lists,
                      uint64_t stamp_ns) = 0;
  // The state changed. `error`: why, for a stall (empty otherwise).
  virtual void onStateChange(SupervisorState from, SupervisorState to, const std::string& error) = 0;
  // A frame was dropped (corrupt or overwritten): the reason.
  virtual void onFrameDropped(const std::string& why) {}
  // The source failed (other than a timeout): the reason.
  virtual void onSourceError(const std::string& why) {}
  // A requested configuration could not be written ("reconfigure: ..."); empty: the last one was.
  virtual void onConfigError(const std::string& why) {}
  // For the log: the source opened (warning false), a replaced file is reopened (true).
  virtual void onNote(const std::string& what, bool warning) {}
};

class SupervisorClock {
 public:
  virtual ~SupervisorClock() = default;
  // Monotonic-enough seconds for the stall logic.
  virtual double nowS() = 0;
  // The stamp of a frame the device gave none (nanoseconds).
  virtual uint64_t stampNs() = 0;
  virtual void sleepMs(int ms) = 0;
};

// std::chrono: steady_clock for nowS, system_clock for stampNs, this_thread::sleep_for.
class SystemSupervisorClock : public SupervisorClock {
 public:
  double nowS() override;
  uint64_t stampNs() override;
  void sleepMs(int ms) override;
};

class FpgaSupervisor {
 public:
  using SourceOpener = std::function<Status(const FrameSourceConfig&, std::unique_ptr<FrameSource>*)>;

  // `listener` and `clock` must outlive the supervisor (not owned); a null clock: a
  // SystemSupervisorClock of its own. `opener`: how to open the source (empty: openFrameSource).
  // The stall clock starts now.
  FpgaSupervisor(const SupervisorOptions& options, SupervisorListener* listener,
                 SupervisorClock* clock = nullptr, SourceOpener opener = SourceOpener());
  FpgaSupervisor(const FpgaSupervisor&) = delete;
  FpgaSupervisor& operator=(const FpgaSupervisor&) = delete;
  ~FpgaSupervisor();

  // One pass of the device loop (at most about 20 ms, or poll_interval_ms after a source error).
  void step();

  // The configuration the device should run: its preprocess, kirsch, binarize and
  // segmenter.min_pixels go to the control registers (the capacities stay the device's) at the
  // next step, and again after each (re)open. Also the failover front end's options.
  void requestOptions(const FrontEndOptions& wanted);

  SupervisorState state() const { return static_cast<SupervisorState>(state_.load()); }
  SupervisorStatus status() const;
  const SupervisorOptions& options() const { return options_; }

  // The CPU front end on one camera image (the failover path; any state). `out` as FrontEnd::process.
  Status runFailover(ImageView<const uint8_t> in, PixelFormat format, FrontEndFrame* out);
  // One failover frame was published.
  void noteFailoverFrame();

 private:
  void openDevice();
  void maybeReopenReplacedFile();
  void applyConfigIfChanged();
  void checkCommit();
  void checkStall();
  void handleFrame(const FrameRef& ref);
  void noteFrameArrived();
  void resetFramePeriod();
  void notePeriod(double now);
  void setStallTimeout(double s);
  void setState(SupervisorState s, const std::string& error = std::string());

  SupervisorOptions options_;
  SupervisorListener* listener_;
  std::unique_ptr<SupervisorClock> own_clock_;
  SupervisorClock* clock_;
  SourceOpener opener_;
  bool auto_stall_timeout_ = true;

  // step() thread only.
  std::unique_ptr<FrameSource> source_;
  std::unique_ptr<FpgaFrameDecoder> decoder_;
  uint64_t opened_inode_ = 0;
  uint64_t skipped_since_open_ = 0;  // frames published but never returned by waitFrame
  double next_open_s_ = 0;
  FpgaFrame frames_[2];  // the held frame and the one being decoded
  int current_ = 0;
  bool have_held_ = false;
  uint32_t held_counter_ = 0;
  uint64_t held_stamp_ns_ = 0;
  double last_frame_s_ = 0;
  std::array<double, kStallIntervals> intervals_{};
  std::size_t intervals_seen_ = 0;
  double prev_arrival_s_ = 0;
  bool have_prev_arrival_ = false;
  std::atomic<int> state_{static_cast<int>(SupervisorState::kNoDevice)};

  // Under mutex_: the requested configuration, the commit, the counters. stall_timeout_s_ is
  // written by the step() thread under it and read there without it.
  mutable std::mutex mutex_;
  double stall_timeout_s_ = kStartupStallTimeoutS;
  bool has_request_ = false;
  FrontEndOptions wanted_;
  bool config_dirty_ = false;
  bool commit_pending_ = false;
  uint32_t pending_commit_ = 0;
  uint32_t config_applied_ = 0;
  bool config_refused_ = false;
  std::string open_error_ = "not opened yet";
  uint64_t stalls_ = 0, failovers_ = 0, failover_frames_ = 0, unpaired_ = 0;
  double stall_detected_after_s_ = 0;
  FpgaDecoderCounters counters_;
  FrontEndOptions cpu_options_ = deviceResetOptions();
  bool cpu_options_dirty_ = true;

  // runFailover's.
  std::unique_ptr<FrontEnd> cpu_front_end_;
};

}  // namespace fpga
}  // namespace ravven_tag
