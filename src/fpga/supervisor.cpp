// The supervisor of the FPGA front end (include/ravven_tag/fpga/supervisor.h).
#include "ravven_tag/fpga/supervisor.h"

#include <sys/stat.h>

#include <algorithm>
#include <chrono>
#include <thread>

namespace ravven_tag {
namespace fpga {

namespace {

// The slice a step waits for a frame at most, ms: the stall deadline is checked between slices.
constexpr double kMaxSliceMs = 20.0;
// While the device is closed and not due to be opened again.
constexpr int kClosedSleepMs = 20;

uint64_t inodeOf(const std::string& path) {
  struct stat sb;
  return ::stat(path.c_str(), &sb) == 0 ? static_cast<uint64_t>(sb.st_ino) : 0;
}

}  // namespace

const char* supervisorStateName(SupervisorState s) {
  switch (s) {
    case SupervisorState::kNoDevice: return "no device";
    case SupervisorState::kFpga: return "fpga";
    case SupervisorState::kStalled: return "stalled";
    default: return "failover";
  }
}

double SystemSupervisorClock::nowS() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

uint64_t SystemSupervisorClock::stampNs() {
  return static_cast<uint64_t>(
      std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch())
          .count());
}

void SystemSupervisorClock::sleepMs(int ms) { std::this_thread::sleep_for(std::chrono::milliseconds(ms)); }

FpgaSupervisor::FpgaSupervisor(const SupervisorOptions& options, SupervisorListener* listener,
                               SupervisorClock* clock, SourceOpener opener)
    : options_(options), listener_(listener), clock_(clock), opener_(std::move(opener)) {
  options_.source.poll_interval_ms = std::max(1, options_.source.poll_interval_ms);
  options_.reopen_interval_s = std::max(0.05, options_.reopen_interval_s);
  auto_stall_timeout_ = !(options_.stall_timeout_s > 0.0);
  stall_timeout_s_ = auto_stall_timeout_ ? kStartupStallTimeoutS : std::max(0.001, options_.stall_timeout_s);
  if (clock_ == nullptr) {
    own_clock_.reset(new SystemSupervisorClock());
    clock_ = own_clock_.get();
  }
  if (!opener_) opener_ = openFrameSource;
  last_frame_s_ = clock_->nowS();  // the stall deadline runs from the start
}

FpgaSupervisor::~FpgaSupervisor() = default;

void FpgaSupervisor::step() {
  if (!source_) {
    if (clock_->nowS() < next_open_s_) {
      clock_->sleepMs(kClosedSleepMs);
      return;
    }
    next_open_s_ = clock_->nowS() + options_.reopen_interval_s;
    openDevice();
    if (!source_) {
      checkStall();
      return;
    }
  }
  applyConfigIfChanged();
  const double left_s = stall_timeout_s_ - (clock_->nowS() - last_frame_s_);
  const int slice_ms = static_cast<int>(std::clamp(left_s * 1000.0 + 1.0, 1.0, kMaxSliceMs));
  FrameRef ref;
  const Status st = source_->waitFrame(std::chrono::milliseconds(slice_ms), &ref);
  if (st.code == StatusCode::kTimeout) {
    checkStall();
    if (state() == SupervisorState::kStalled || state() == SupervisorState::kFailover) maybeReopenReplacedFile();
    return;
  }
  if (!st.ok()) {
    listener_->onSourceError("fpga source: " + st.message);
    checkStall();
    clock_->sleepMs(options_.source.poll_interval_ms);
    return;
  }
  handleFrame(ref);
}

void FpgaSupervisor::openDevice() {
  std::unique_ptr<FrameSource> src;
  const Status st = opener_(options_.source, &src);
  if (st.ok() && !src) {
    std::lock_guard<std::mutex> lock(mutex_);
    open_error_ = "the source opener gave no source";
    return;
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    open_error_ = st.ok() ? "" : st.message;
  }
  if (!st.ok()) return;
  FpgaDecoderOptions dopt;
  dopt.stall_timeout_ms = static_cast<int>(stall_timeout_s_ * 1000.0);
  decoder_.reset(new FpgaFrameDecoder(src.get(), dopt));
  source_ = std::move(src);
  opened_inode_ = inodeOf(options_.source.path);
  skipped_since_open_ = 0;
  have_held_ = false;
  last_frame_s_ = clock_->nowS();  // the stall clock starts at open
  resetFramePeriod();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    config_dirty_ = has_request_;  // the requested configuration wins over what the registers held
  }
  listener_->onNote("fpga source " + options_.source.path + " open", false);
}

void FpgaSupervisor::maybeReopenReplacedFile() {
  if (options_.source.kind != FrameSourceKind::kFile) return;
  const uint64_t inode = inodeOf(options_.source.path);
  if (inode == 0 || inode == opened_inode_) return;
  listener_->onNote("fpga source " + options_.source.path + " was replaced: reopening", true);
  decoder_.reset();
  source_.reset();
  openDevice();
}

void FpgaSupervisor::requestOptions(const FrontEndOptions& wanted) {
  std::lock_guard<std::mutex> lock(mutex_);
  wanted_ = wanted;
  has_request_ = true;
  config_dirty_ = true;
}

void FpgaSupervisor::applyConfigIfChanged() {
  FrontEndOptions wanted;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!config_dirty_) return;
    config_dirty_ = false;
    wanted = wanted_;
  }
  FrontEndOptions options;
  Status st = readFrontEndOptions(*source_, &options);
  if (!st.ok()) options = deviceResetOptions();
  // What the registers hold; the capacities are the device's.
  options.preprocess = wanted.preprocess;
  options.kirsch = wanted.kirsch;
  options.binarize = wanted.binarize;
  options.segmenter.min_pixels = wanted.segmenter.min_pixels;
  uint32_t commit = 0;
  st = writeFrontEndOptions(source_.get(), options, &commit);
  if (!st.ok()) {
    listener_->onConfigError("reconfigure: " + st.message);
    return;
  }
  listener_->onConfigError("");
  std::lock_guard<std::mutex> lock(mutex_);
  pending_commit_ = commit;
  commit_pending_ = true;
  cpu_options_ = options;
  cpu_options_dirty_ = true;
}

// After each frame: did the device take the last commit, or refuse it?
void FpgaSupervisor::checkCommit() {
  uint32_t applied = 0, errors = 0;
  bool pending;
  uint32_t commit;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    pending = commit_pending_;
    commit = pending_commit_;
  }
  if (!pending || !source_->readRegister(kRegConfigApplied, &applied).ok() || applied != commit) return;
  source_->readRegister(kRegErrorFlags, &errors);
  std::lock_guard<std::mutex> lock(mutex_);
  commit_pending_ = false;
  config_applied_ = commit;
  if ((errors & kErrorBadConfig) != 0) {
    config_refused_ = true;
    source_->writeRegister(kRegErrorClear, kErrorBadConfig);
  } else {
    config_refused_ = false;
  }
}

void FpgaSupervisor::checkStall() {
  const double since = clock_->nowS() - last_frame_s_;
  const SupervisorState s = state();
  if (since < stall_timeout_s_ || s == SupervisorState::kStalled || s == SupervisorState::kFailover) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++stalls_;
    stall_detected_after_s_ = since;
    if (options_.failover) ++failovers_;
  }
  // The held frame's list comes with the next frame, late or not (handleFrame pairs by frame
  // counter); only frames the failover publishes meanwhile would make it stale.
  if (options_.failover) have_held_ = false;
  setState(options_.failover ? SupervisorState::kFailover : SupervisorState::kStalled,
           "fpga stream stalled: no frame within " + std::to_string(stall_timeout_s_) + " s" +
               (options_.failover ? " (CPU front end takes over from `image`)" : ""));
}

void FpgaSupervisor::handleFrame(const FrameRef& ref) {
  FpgaFrame& frame = frames_[current_];
  const Status st = decoder_->decodeFrame(ref, &frame);
  // The decoder counts skipped frames only in its own nextFrame(); the frames this loop takes
  // from waitFrame() are counted here.
  skipped_since_open_ += ref.frames_skipped;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    counters_ = decoder_->counters();
    counters_.frames_skipped += skipped_since_open_;
  }
  if (!st.ok()) {
    // A corrupt or overwritten frame is dropped; the frame held before it has lost its list.
    have_held_ = false;
    listener_->onFrameDropped("fpga frame " + std::to_string(ref.frame_counter) + ": " + st.message);
    noteFrameArrived();
    return;
  }
  // The stamp pair of the buffer, read before the check that the device did not reuse it.
  uint32_t lo = 0, hi = 0;
  const bool have_stamp = source_->readRegister(regBufferStampLo(ref.index), &lo).ok() &&
                          source_->readRegister(regBufferStampHi(ref.index), &hi).ok() && source_->isCurrent(ref);
  uint64_t stamp_ns = have_stamp ? (static_cast<uint64_t>(hi) << 32) | lo : 0;
  if (stamp_ns == 0) stamp_ns = clock_->stampNs();
  noteFrameArrived();
  checkCommit();

  // Layout 1: the frame brings its own list, nothing to hold.
  if (frame.decoded.list_of_this_frame) {
    listener_->onPair(frame, frame.decoded.segments, stamp_ns);
    have_held_ = false;
    return;
  }
  // Pair: this frame carries the list of the frame before it, which must be the held one.
  const bool consecutive =
      have_held_ && ref.frames_skipped == 0 && nextFrameCounter(held_counter_) == ref.frame_counter;
  if (consecutive) listener_->onPair(frames_[1 - current_], frame.decoded.segments, held_stamp_ns_);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!consecutive && have_held_) ++unpaired_;
  }
  have_held_ = true;
  held_counter_ = ref.frame_counter;
  held_stamp_ns_ = stamp_ns;
  current_ = 1 - current_;
}

void FpgaSupervisor::noteFrameArrived() {
  const double now = clock_->nowS();
  notePeriod(now);
  last_frame_s_ = now;
  if (state() != SupervisorState::kFpga) setState(SupervisorState::kFpga);
}

void FpgaSupervisor::resetFramePeriod() {
  have_prev_arrival_ = false;
  intervals_seen_ = 0;
  if (auto_stall_timeout_) setStallTimeout(kStartupStallTimeoutS);
}

void FpgaSupervisor::notePeriod(double now) {
  if (have_prev_arrival_) {
    intervals_[intervals_seen_ % kStallIntervals] = now - prev_arrival_s_;
    ++intervals_seen_;
  }
  prev_arrival_s_ = now;
  have_prev_arrival_ = true;
  if (!auto_stall_timeout_ || intervals_seen_ == 0) return;
  const std::size_t n = std::min<std::size_t>(intervals_seen_, kStallIntervals);
  const double longest = *std::max_element(intervals_.begin(), intervals_.begin() + n);
  setStallTimeout(std::clamp(kStallPeriods * longest, kMinAutoStallTimeoutS, kMaxAutoStallTimeoutS));
}

void FpgaSupervisor::setStallTimeout(double s) {
  std::lock_guard<std::mutex> lock(mutex_);
  stall_timeout_s_ = s;
}

void FpgaSupervisor::setState(SupervisorState s, const std::string& error) {
  const SupervisorState from = state();
  state_ = static_cast<int>(s);
  listener_->onStateChange(from, s, error);
}

SupervisorStatus FpgaSupervisor::status() const {
  SupervisorStatus out;
  out.state = state();
  std::lock_guard<std::mutex> lock(mutex_);
  out.open_error = open_error_;
  out.counters = counters_;
  out.unpaired = unpaired_;
  out.stalls = stalls_;
  out.failovers = failovers_;
  out.failover_frames = failover_frames_;
  out.stall_timeout_s = stall_timeout_s_;
  out.auto_stall_timeout = auto_stall_timeout_;
  out.stall_detected_after_s = stall_detected_after_s_;
  out.config_applied = config_applied_;
  out.config_refused = config_refused_;
  return out;
}

Status FpgaSupervisor::runFailover(ImageView<const uint8_t> in, PixelFormat format, FrontEndFrame* out) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (cpu_options_dirty_ || !cpu_front_end_) {
      if (!cpu_front_end_) cpu_front_end_.reset(new FrontEnd(cpu_options_));
      cpu_front_end_->setOptions(cpu_options_);
      cpu_options_dirty_ = false;
    }
  }
  return cpu_front_end_->process(in, format, out);
}

void FpgaSupervisor::noteFailoverFrame() {
  std::lock_guard<std::mutex> lock(mutex_);
  ++failover_frames_;
}

}  // namespace fpga
}  // namespace ravven_tag
