// The base of every ravven_tag nodelet (docs/design.md "ROS layer"): lazy subscription, the
// diagnostics every nodelet reports, and error handling that drops a frame and keeps running.
//
// Lazy subscription (image_pipeline's pattern): every output is advertised with a connect
// callback; on the first subscriber of any output the nodelet subscribes upstream, at zero it
// shuts its subscriptions down, both under one mutex. A subclass may ask to stay subscribed
// (alwaysSubscribed(): the detecting nodelets when they publish tf, which has no subscriber count).
//
// Diagnostics (diagnostic_updater, one status per nodelet, "<nodelet name>: <task>"): rate,
// latency (now - image stamp), frames processed / dropped / skipped, segment overflow and dropped
// pixels, the last error, warnings, and the data-buffer address of the last message received per
// input topic and published per output topic ("in <topic> buffer", "out <topic> buffer"): for a
// sensor_msgs/Image the address of its data, for any other message the address of the message.
// Equal addresses at both ends of a link prove that the message was neither copied nor
// serialized inside the manager (test/ros/zero_copy.cpp). Level: ERROR when a frame was refused
// (or another error happened) since the previous report or a configuration error persists, WARN
// while a warning is set, else OK.
#pragma once

#include <diagnostic_updater/diagnostic_updater.h>
#include <nodelet/nodelet.h>
#include <ros/callback_queue_interface.h>
#include <ros/ros.h>
#include <sensor_msgs/Image.h>
#include <std_msgs/Header.h>

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "ravven_tag/StageTimings.h"
#include "ravven_tag/stage_timing.h"

namespace ravven_tag {

// "0x7f..." of a pointer: the value the buffer keys of the diagnostics hold.
std::string hexAddress(const void* p);
// The buffer of a message as the diagnostics report it (see the top of this file).
inline const void* bufferOf(const sensor_msgs::Image& m) { return m.data.data(); }
template <typename M>
const void* bufferOf(const M& m) {
  return &m;
}

// Output images of one publisher, recycled once nobody holds them. A stage that allocated a
// fresh message per frame paid, per frame, the allocation, the value-initialization that
// std::vector::resize does (zeros the stage then overwrites) and, for buffers of a megabyte and
// more, the page faults of memory glibc had given back (bag_bench: ~3.6 MB a frame in the chain).
// A message is handed out again only when the pool holds its only reference: every subscriber,
// synchronizer queue and in-flight callback has let go, so no published message is ever
// rewritten while anybody can see it. When all are still held, a new one is allocated.
class ImagePool {
 public:
  // A message whose data has `bytes` bytes of unspecified contents (the caller writes all of
  // them; allocatePlanes() sets the other fields).
  sensor_msgs::Image::Ptr acquire(std::size_t bytes);

 private:
  static constexpr std::size_t kMaxImages = 8;  // > queue sizes in flight at 60 Hz
  std::mutex mutex_;
  std::vector<sensor_msgs::Image::Ptr> images_;
};

// A callback queue that runs each callback at once, on the thread that queued it. For a
// subscription inside one manager that thread is the publisher's: roscpp hands an intraprocess
// message to the subscription queue from Publisher::publish(), so the downstream stage runs inside
// the upstream stage's publish call, with no hand-over to the manager's threads. Why: each
// hand-over through the nodelet manager wakes two threads (its dispatcher, then a worker), and on
// a small machine (or a VM) those wake-ups were most of what the five-nodelet chain cost over
// the fused nodelet. Only for inputs published by nodelets of the same manager: a message from
// another process arrives on roscpp's network thread, which must not run a stage.
class InlineCallbackQueue : public ros::CallbackQueueInterface {
 public:
  void addCallback(const ros::CallbackInterfacePtr& callback, uint64_t owner_id) override;
  void removeByID(uint64_t owner_id) override {}
};

class StageNodelet : public nodelet::Nodelet {
 public:
  ~StageNodelet() override;

  // Advertises `topic` (relative to getNodeHandle()) as a lazy output: its subscribers count for
  // the connect logic. Call from onInit() after initStage().
  template <typename M>
  ros::Publisher advertiseLazy(const std::string& topic, uint32_t queue_size) {
    std::lock_guard<std::mutex> lock(connect_mutex_);
    ros::SubscriberStatusCallback cb = [this](const ros::SingleSubscriberPublisher&) {
      connectCb();
    };
    ros::Publisher pub = getNodeHandle().advertise<M>(topic, queue_size, cb, cb);
    outputs_.push_back(pub);
    return pub;
  }

  // Records the buffer of a message received on / published to `topic` (diagnostics).
  void noteInput(const std::string& topic, const void* buffer);
  void noteOutput(const std::string& topic, const void* buffer);
  // Publishes `msg` (a shared pointer, never a copy) and records its buffer.
  template <typename M>
  void publishShared(const ros::Publisher& pub, const boost::shared_ptr<M>& msg) {
    noteOutput(relativeTopic(pub), bufferOf(*msg));
    pub.publish(boost::shared_ptr<const M>(msg));
  }
  template <typename M>
  void publishShared(const ros::Publisher& pub, const boost::shared_ptr<const M>& msg) {
    noteOutput(relativeTopic(pub), bufferOf(*msg));
    pub.publish(msg);
  }

  // A frame was processed (rate, latency).
  void frameDone(const std_msgs::Header& header);
  // A frame was refused: throttled NODELET_ERROR, ERROR diagnostic, frame dropped.
  void dropFrame(const std::string& what);
  // An error that does not drop the frame (e.g. a broken camera_info: detections without pose).
  void reportError(const std::string& what);
  // A message arrived on synchronized input `topic`: frames skipped = the most messages of one
  // input minus the frames that were handled (processed or dropped), i.e. sets never completed.
  void countReceived(const std::string& topic);
  // A persistent warning / configuration error under `key`; an empty text clears it.
  void setWarning(const std::string& key, const std::string& text);
  void setConfigError(const std::string& text);
  // Segment capacity counters of the last frame.
  void setSegmentCounters(uint64_t segment_overflow, uint64_t dropped_pixels);
  // Quads of the last frame beyond QuadOptions::max_quads (QuadCounters::dropped).
  void setQuadsDropped(uint64_t quads_dropped);

  // Publishes this nodelet's stage timings on `stage_timings` when somebody listens.
  void publishTimings(const std::vector<StageTiming>& timings, const std_msgs::Header& header);

  // Whether anybody listens to `pub` (lazy debug outputs).
  static bool wanted(const ros::Publisher& pub) { return pub.getNumSubscribers() > 0; }

 protected:
  // Call first in onInit(): diagnostics, the stage_timings output.
  void initStage(const std::string& task_name);
  // Call last in onInit(): subscribes at once when alwaysSubscribed().
  void startLazy();
  // Called with the connect mutex held.
  virtual void subscribe() = 0;
  virtual void unsubscribe() = 0;
  virtual bool alwaysSubscribed() const { return false; }
  // Extra key/values for the diagnostic status (called with no lock of this class held).
  virtual void addDiagnostics(diagnostic_updater::DiagnosticStatusWrapper& stat) {}

  // The node handle for the inputs that come from upstream stages of the same chain: with
  // `~inline_input` true (pipeline.launch sets it for the chain's stages 2..5) a node handle on an
  // InlineCallbackQueue, so that the stage runs on its upstream's thread inside its publish call;
  // else (the default) getNodeHandle(). Inputs from outside the chain (camera_info, a camera's
  // images) use cameraNodeHandle().
  ros::NodeHandle& chainInputNodeHandle() { return inline_input_ ? *inline_nh_ : getNodeHandle(); }
  // The node handle for the camera's image and camera_info: with `~inline_camera` true (for a
  // camera driver nodelet in the same manager: pipeline.launch inline_camera:=true) inline as
  // above, so that the frame is processed inside the driver's publish call, with no hand-over
  // through the manager's threads; else (the default) getNodeHandle(). Inline, a callback for a
  // publisher in another process would run on roscpp's network thread: only for one in-process.
  ros::NodeHandle& cameraNodeHandle() { return inline_camera_ ? *inline_nh_ : getNodeHandle(); }
  // The queue size of the input subscriptions (~queue_size, default 5).
  int queueSize() const { return queue_size_; }
  // `~threads` (default 1, 1..kMaxThreads): threads per frame for the core stage calls (row
  // bands, include/ravven_tag/parallel.h); the output does not depend on it.
  int threads() const { return threads_; }

 private:
  void connectCb();
  void diagnose(diagnostic_updater::DiagnosticStatusWrapper& stat);
  void logError(const std::string& what);
  std::string relativeTopic(const ros::Publisher& pub) const;
  void forceDiagnostics();

  std::mutex connect_mutex_;
  std::vector<ros::Publisher> outputs_;
  bool subscribed_ = false;
  int queue_size_ = 5;
  int threads_ = 1;
  InlineCallbackQueue inline_queue_;  // outlives the subclasses' subscriptions (a base member)
  std::unique_ptr<ros::NodeHandle> inline_nh_;  // with ~inline_input or ~inline_camera only
  bool inline_input_ = false, inline_camera_ = false;

  std::unique_ptr<diagnostic_updater::Updater> updater_;
  ros::Timer diagnostic_timer_;
  ros::Publisher timings_pub_;

  // Everything below under stats_mutex_.
  std::mutex stats_mutex_;
  uint64_t frames_ = 0, dropped_ = 0, errors_ = 0;
  std::map<std::string, uint64_t> received_;
  uint64_t frames_at_report_ = 0, errors_at_report_ = 0;
  ros::WallTime report_time_;
  double last_latency_ms_ = 0;
  uint64_t segment_overflow_ = 0, dropped_pixels_ = 0, quads_dropped_ = 0;
  std::string last_error_;
  ros::Time last_error_time_;
  std::string config_error_;
  std::map<std::string, std::string> warnings_;
  // Formatted only when the diagnostic is published, not per frame.
  std::map<std::string, const void*> in_buffers_, out_buffers_;
  ros::WallTime last_log_, last_forced_;
};

}  // namespace ravven_tag
