// Playing a flight bag (flight_bag.h) through running detector nodelets and collecting what comes
// out: the pieces of bag_bench, demo_flight.sh's monitor and the flight rostests (docs/design.md
// "Measuring": end-to-end latency image stamp -> tag_detections and -> tf, frames dropped,
// per-stage timings, pose error against the ground truth).
//
// FramePublisher publishes frame i of a bag, restamped with the current time (so the latency
// is the stamp's age when an output arrives). OutputMonitor listens to one pipeline's
// tag_detections and stage_timings, and to /tf for the transforms camera -> <prefix><id> it
// publishes, and matches each to the frame by stamp. Both are thread-safe; callbacks run on the
// global callback queue (spin it: ros::AsyncSpinner), or inline (inline_outputs).
#pragma once

#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include <Eigen/Geometry>
#include <ros/callback_queue_interface.h>
#include <ros/ros.h>
#include <tf2_msgs/TFMessage.h>

#include "ros_tools/flight_bag.h"
#include "ravven_tag/StageTimings.h"
#include "ravven_tag/TagDetectionArray.h"

namespace ravven_tag {
namespace flight {

// CPU seconds of the calling thread (CLOCK_THREAD_CPUTIME_ID).
double threadCpuSeconds();

class FramePublisher {
 public:
  // Advertises image_topic and info_topic (names resolved against `nh`).
  FramePublisher(ros::NodeHandle nh, const std::string& image_topic, const std::string& info_topic);
  // Publishes camera_info then the image of `frame`, both stamped `stamp`. False when the bag has
  // no image loaded for it.
  bool publish(const FlightBag& bag, int frame, const ros::Time& stamp);
  // Publishes only the camera_info of `frame` (the fpga backend's images go to the device).
  bool publishInfo(const FlightBag& bag, int frame, const ros::Time& stamp);
  // Subscribers of the image topic (a pipeline that has not subscribed yet would miss frames).
  uint32_t imageSubscribers() const { return image_pub_.getNumSubscribers(); }
  // CPU seconds this thread spent inside the publish calls so far: with subscribers that take
  // the messages inline (~inline_camera) that is the pipeline's own work, done on this thread.
  double publishCpuSeconds() const { return publish_cpu_s_; }

 private:
  template <typename M>
  void timedPublish(const ros::Publisher& pub, const M& msg) {
    const double c0 = threadCpuSeconds();
    pub.publish(msg);
    publish_cpu_s_ += threadCpuSeconds() - c0;
  }
  ros::Publisher image_pub_, info_pub_;
  double publish_cpu_s_ = 0.0;
};

struct FrameOutput {
  bool published = false;
  ros::Time stamp;                      // as published
  ros::Time sent;                       // what latencies count from
  bool detected = false;                // a tag_detections message arrived for it
  double detection_latency_s = 0.0;     // arrival - stamp
  TagDetectionArray::ConstPtr detections;
  bool tf_seen = false;                 // a tf message for it arrived (only if it had tags)
  double tf_latency_s = 0.0;
  std::map<int, Eigen::Isometry3d, std::less<int>,
           Eigen::aligned_allocator<std::pair<const int, Eigen::Isometry3d>>> tf_camera_from_tag;
};

class OutputMonitor {
 public:
  // ns: the pipeline's namespace (tag_detections and stage_timings under it); camera_frame: the
  // parent frame of the tags' tf; tag_prefix: their frame prefix (tag_ -> tag_<id>).
  // inline_outputs: tag_detections and /tf are taken inline, in the thread that publishes them
  // (InlineCallbackQueue, stage_nodelet.h), so that a latency is the stamp's age at the publish
  // call (for a publisher in this process) instead of after a hand-over to a spinner thread;
  // stage_timings always go through nh's queue.
  OutputMonitor(ros::NodeHandle nh, const std::string& ns, const std::string& camera_frame,
                const std::string& tag_prefix, int frames, bool inline_outputs = false);
  // Starts a new pass: forgets outputs and stage timings.
  void reset(int frames);
  // Registers frame `frame` as published with `stamp` (call before publishing it). Latencies
  // count from `sent` (default: the stamp itself, for frames restamped as they are published).
  void expect(int frame, const ros::Time& stamp, const ros::Time& sent = ros::Time());
  // Waits until tag_detections for `frame` arrived; false on timeout.
  bool waitFor(int frame, double timeout_s);
  // Waits until every expected frame has arrived or nothing arrived for quiet_s.
  void drain(double quiet_s, double max_s);
  // Copies of the results so far.
  std::vector<FrameOutput> outputs() const;
  std::map<std::string, std::vector<double>> stageMs() const;
  ros::WallTime lastArrival() const;
  uint32_t detectionPublishers() const { return detections_sub_.getNumPublishers(); }
  // Subscribes to (true) or drops (false) the pipeline's stage_timings; subscribed from the start.
  // Every ravven nodelet publishes it, lazily: a chain of five pays five messages a frame while
  // someone listens, the fused nodelet one; a deployment listens to none. Returns the
  // publishers now connected (after up to timeout_s for the first one, when subscribing).
  uint32_t listenToStageTimings(bool on, double timeout_s = 2.0);

 private:
  void detectionsCb(const TagDetectionArray::ConstPtr& msg);
  void timingsCb(const StageTimings::ConstPtr& msg);
  void tfCb(const tf2_msgs::TFMessage::ConstPtr& msg);
  int frameOf(const ros::Time& stamp) const;  // -1 if unknown; mutex held

  std::string camera_frame_, tag_prefix_, base_;
  ros::NodeHandle nh_;
  std::unique_ptr<ros::CallbackQueueInterface> inline_queue_;  // with inline_outputs (before the subscribers)
  ros::Subscriber detections_sub_, timings_sub_, tf_sub_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::vector<FrameOutput> outputs_;
  std::unordered_map<uint64_t, int> frame_of_stamp_;
  std::map<std::string, std::vector<double>> stage_ms_;
  int expected_ = 0, arrived_ = 0;
  ros::WallTime last_arrival_;
};

// Stalls of the machine itself while a pass runs, as cyclictest measures them: one thread per CPU
// of this process, pinned there under SCHED_FIFO at a priority above the pipeline's, sleeps to
// absolute deadlines every period_ms and notes each wake-up later than threshold_ms. Nothing of
// this program can hold such a thread off its CPU (it outranks every other thread here), so a late
// wake-up is the kernel's or the hypervisor's doing: a vCPU taken away for milliseconds, which
// stops whatever frame was running on it. With SCHED_FIFO refused, start() fails and nothing runs.
// Its threads' CPU time is counted apart (cpuSeconds) so a pass can leave it out of its own.
class HostStallMonitor {
 public:
  struct Stall {
    ros::WallTime from, to;  // the deadline that was missed, the wake-up
    double ms() const { return (to - from).toSec() * 1e3; }
  };
  ~HostStallMonitor() { stop(); }
  // false (and *error) when a thread could not be given SCHED_FIFO at `priority` (1..99).
  bool start(int priority, double period_ms, double threshold_ms, std::string* error);
  // Joins the threads; the stalls since start(), in time order.
  std::vector<Stall> stop();
  bool running() const { return !threads_.empty(); }
  // CPU seconds of the monitor's threads since start() (up to stop()).
  double cpuSeconds() const;
  // Wake-ups so far (each thread's, summed).
  long wakeups() const;

 private:
  struct Shared;
  std::shared_ptr<Shared> shared_;
  std::vector<std::thread> threads_;
};

// Frame k's interval [sent_k, sent_k + latency_k] overlaps a stall: hit[k] true. Frames that did
// not arrive are not hit (false).
std::vector<bool> framesHitByStalls(const std::vector<FrameOutput>& outputs,
                                    const std::vector<HostStallMonitor::Stall>& stalls);

// Percentile (0..100) of `v` by nearest rank; 0 for an empty vector.
double percentile(std::vector<double> v, double p);
double mean(const std::vector<double>& v);

// One nodelet of a backend, named as pipeline.launch names it.
struct NodeletSpec {
  const char* name;
  const char* type;
  // Its inputs come from the nodelet before it in the same manager: pipeline.launch sets
  // ~inline_input for it (common/stage_nodelet.h, InlineCallbackQueue).
  bool inline_input = false;
};

// The nodelets of backend chain, fused, apriltag3 or fpga, in pipeline order (the last one
// detects); empty for an unknown name.
std::vector<NodeletSpec> backendNodelets(const std::string& backend);

}  // namespace flight
}  // namespace ravven_tag
