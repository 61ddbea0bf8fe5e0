// The base of every ravven_tag nodelet: lazy subscription and diagnostics (see stage_nodelet.h).
#include "common/stage_nodelet.h"

#include "ravven_tag/parallel.h"

#include <boost/make_shared.hpp>

#include <algorithm>
#include <cinttypes>
#include <cstdio>
#include <thread>

#include "common/ros_conversions.h"

namespace ravven_tag {

std::string hexAddress(const void* p) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "0x%" PRIxPTR, reinterpret_cast<std::uintptr_t>(p));
  return buf;
}

sensor_msgs::Image::Ptr ImagePool::acquire(std::size_t bytes) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (sensor_msgs::Image::Ptr& m : images_) {
    // use_count() == 1: only this pool holds it (nobody can get a new reference but through us).
    if (m.use_count() != 1) continue;
    if (m->data.size() != bytes) m->data.assign(bytes, 0);
    return m;
  }
  sensor_msgs::Image::Ptr m = boost::make_shared<sensor_msgs::Image>();
  m->data.resize(bytes);
  if (images_.size() < kMaxImages) images_.push_back(m);
  return m;
}

void InlineCallbackQueue::addCallback(const ros::CallbackInterfacePtr& callback, uint64_t) {
  // TryAgain: the same subscription's callback is running on another thread (never in a chain,
  // whose first stage runs its frames one after the other); wait for it rather than lose the
  // message, which stays queued in the subscription until it is called.
  // An exception is stopped here, as the manager's queue would stop it, not passed to the
  // upstream stage's publish call.
  try {
    while (callback->call() == ros::CallbackInterface::TryAgain) std::this_thread::yield();
  } catch (const std::exception& e) {
    ROS_ERROR_THROTTLE(1.0, "ravven_tag: exception in an inline callback: %s", e.what());
  }
}

StageNodelet::~StageNodelet() { diagnostic_timer_.stop(); }

void StageNodelet::initStage(const std::string& task_name) {
  ros::NodeHandle& nh = getNodeHandle();
  ros::NodeHandle& pnh = getPrivateNodeHandle();
  pnh.param("queue_size", queue_size_, 5);
  if (queue_size_ < 1) queue_size_ = 1;
  pnh.param("threads", threads_, 1);
  threads_ = std::clamp(threads_, 1, kMaxThreads);
  inline_input_ = pnh.param("inline_input", false);
  inline_camera_ = pnh.param("inline_camera", false);
  if (inline_input_ || inline_camera_) {
    inline_nh_.reset(new ros::NodeHandle(nh));  // same namespace and remappings
    inline_nh_->setCallbackQueue(&inline_queue_);
  }
  updater_.reset(new diagnostic_updater::Updater(nh, pnh, getName()));
  updater_->setHardwareID("ravven_tag");
  updater_->add(task_name, this, &StageNodelet::diagnose);
  report_time_ = ros::WallTime::now();
  // A timer on the nodelet's own queue: Updater::update() publishes once its period
  // (~diagnostic_period, 1 s) has passed. Polled at half the period (a report is at most half a
  // period late): each tick wakes two of the manager's threads, and a chain has five nodelets.
  const double poll_s = std::max(0.05, 0.5 * updater_->getPeriod());
  diagnostic_timer_ =
      nh.createTimer(ros::Duration(poll_s), [this](const ros::TimerEvent&) { updater_->update(); });
  timings_pub_ = advertiseLazy<StageTimings>("stage_timings", 10);
}

void StageNodelet::startLazy() { connectCb(); }

void StageNodelet::connectCb() {
  std::lock_guard<std::mutex> lock(connect_mutex_);
  bool listened = alwaysSubscribed();
  for (const ros::Publisher& p : outputs_) listened = listened || p.getNumSubscribers() > 0;
  if (listened && !subscribed_) {
    subscribe();
    subscribed_ = true;
  } else if (!listened && subscribed_) {
    unsubscribe();
    subscribed_ = false;
  }
}

std::string StageNodelet::relativeTopic(const ros::Publisher& pub) const {
  // Diagnostic keys use the topic names of the interface (preprocess/gray), not the resolved ones.
  const std::string full = pub.getTopic();
  const std::string ns = getNodeHandle().getNamespace();
  const std::string prefix = ns == "/" ? "/" : ns + "/";
  return full.compare(0, prefix.size(), prefix) == 0 ? full.substr(prefix.size()) : full;
}

void StageNodelet::noteInput(const std::string& topic, const void* buffer) {
  std::lock_guard<std::mutex> lock(stats_mutex_);
  in_buffers_[topic] = buffer;
}

void StageNodelet::noteOutput(const std::string& topic, const void* buffer) {
  std::lock_guard<std::mutex> lock(stats_mutex_);
  out_buffers_[topic] = buffer;
}

void StageNodelet::frameDone(const std_msgs::Header& header) {
  std::lock_guard<std::mutex> lock(stats_mutex_);
  ++frames_;
  if (!header.stamp.isZero()) last_latency_ms_ = (ros::Time::now() - header.stamp).toSec() * 1e3;
}

void StageNodelet::logError(const std::string& what) {
  // Throttled per nodelet (NODELET_ERROR_THROTTLE throttles per call site, i.e. across every
  // nodelet of the manager at once); a new message is always logged.
  const ros::WallTime now = ros::WallTime::now();
  bool log = false;
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    log = what != last_error_ || (now - last_log_).toSec() >= 1.0;
    if (log) last_log_ = now;
    last_error_ = what;
    last_error_time_ = ros::Time::now();
    ++errors_;
  }
  if (log) NODELET_ERROR("%s: %s", getName().c_str(), what.c_str());
}

void StageNodelet::forceDiagnostics() {
  // An error is published at once (at most 5 times a second) so that it is seen even when the
  // next good frame follows within the diagnostic period.
  const ros::WallTime now = ros::WallTime::now();
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    if ((now - last_forced_).toSec() < 0.2) return;
    last_forced_ = now;
  }
  if (updater_) updater_->force_update();
}

void StageNodelet::dropFrame(const std::string& what) {
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    ++dropped_;
  }
  logError("frame dropped: " + what);
  forceDiagnostics();
}

void StageNodelet::reportError(const std::string& what) {
  logError(what);
  forceDiagnostics();
}

void StageNodelet::countReceived(const std::string& topic) {
  std::lock_guard<std::mutex> lock(stats_mutex_);
  ++received_[topic];
}

void StageNodelet::setWarning(const std::string& key, const std::string& text) {
  std::lock_guard<std::mutex> lock(stats_mutex_);
  if (text.empty())
    warnings_.erase(key);
  else
    warnings_[key] = text;
}

void StageNodelet::setConfigError(const std::string& text) {
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    config_error_ = text;
  }
  if (!text.empty()) reportError(text);
}

void StageNodelet::setSegmentCounters(uint64_t segment_overflow, uint64_t dropped_pixels) {
  std::lock_guard<std::mutex> lock(stats_mutex_);
  segment_overflow_ = segment_overflow;
  dropped_pixels_ = dropped_pixels;
}

void StageNodelet::setQuadsDropped(uint64_t quads_dropped) {
  std::lock_guard<std::mutex> lock(stats_mutex_);
  quads_dropped_ = quads_dropped;
}

void StageNodelet::publishTimings(const std::vector<StageTiming>& timings,
                                  const std_msgs::Header& header) {
  if (!wanted(timings_pub_)) return;
  StageTimings::Ptr msg = boost::make_shared<StageTimings>();
  timingsToMsg(timings, header, msg.get());
  publishShared(timings_pub_, msg);
}

void StageNodelet::diagnose(diagnostic_updater::DiagnosticStatusWrapper& stat) {
  addDiagnostics(stat);
  std::lock_guard<std::mutex> lock(stats_mutex_);
  const ros::WallTime now = ros::WallTime::now();
  const double dt = (now - report_time_).toSec();
  const double rate = dt > 0 ? static_cast<double>(frames_ - frames_at_report_) / dt : 0.0;
  const bool new_errors = errors_ != errors_at_report_;
  report_time_ = now;
  frames_at_report_ = frames_;
  errors_at_report_ = errors_;

  std::string warnings;
  for (const auto& w : warnings_) warnings += (warnings.empty() ? "" : "; ") + w.second;
  if (segment_overflow_ > 0 || dropped_pixels_ > 0) {
    warnings += std::string(warnings.empty() ? "" : "; ") + "segment capacity exceeded";
  }
  if (quads_dropped_ > 0) warnings += std::string(warnings.empty() ? "" : "; ") + "max_quads reached";
  if (!config_error_.empty()) {
    stat.summary(diagnostic_msgs::DiagnosticStatus::ERROR, config_error_);
  } else if (new_errors) {
    stat.summary(diagnostic_msgs::DiagnosticStatus::ERROR, last_error_);
  } else if (!warnings.empty()) {
    stat.summary(diagnostic_msgs::DiagnosticStatus::WARN, warnings);
  } else {
    stat.summary(diagnostic_msgs::DiagnosticStatus::OK,
                 frames_ > 0 ? "running" : "waiting for input");
  }
  stat.add("rate (Hz)", rate);
  stat.add("latency (ms)", last_latency_ms_);
  stat.add("frames", frames_);
  stat.add("frames dropped", dropped_);
  uint64_t most = 0;
  for (const auto& r : received_) most = std::max(most, r.second);
  stat.add("frames skipped", most > frames_ + dropped_ ? most - frames_ - dropped_ : 0);
  stat.add("errors", errors_);
  stat.add("last error", last_error_);
  stat.add("last error stamp", last_error_time_.toSec());
  stat.add("warnings", warnings);
  stat.add("segment overflow", segment_overflow_);
  stat.add("dropped pixels", dropped_pixels_);
  stat.add("quads dropped (max_quads)", quads_dropped_);
  for (const auto& b : in_buffers_) stat.add("in " + b.first + " buffer", hexAddress(b.second));
  for (const auto& b : out_buffers_) stat.add("out " + b.first + " buffer", hexAddress(b.second));
}

}  // namespace ravven_tag
