// Playing a flight bag through running nodelets and collecting the outputs (flight_bench.h).
#include "common/flight_bench.h"

#include <algorithm>
#include <cmath>
#include <ctime>

#include <boost/make_shared.hpp>

#include "common/stage_nodelet.h"

namespace ravven_tag {
namespace flight {

double threadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

FramePublisher::FramePublisher(ros::NodeHandle nh, const std::string& image_topic,
                               const std::string& info_topic) {
  image_pub_ = nh.advertise<sensor_msgs::Image>(image_topic, 5);
  info_pub_ = nh.advertise<sensor_msgs::CameraInfo>(info_topic, 5);
}

bool FramePublisher::publish(const FlightBag& bag, int frame, const ros::Time& stamp) {
  if (frame < 0 || frame >= static_cast<int>(bag.images.size()) || !bag.images[frame]) return false;
  // New messages every time: the subscribers of the last one may still hold it (in one process
  // they get the very object, so it must not change once published).
  auto image = boost::make_shared<sensor_msgs::Image>(*bag.images[frame]);
  image->header.stamp = stamp;
  if (bag.infos[frame]) {
    auto info = boost::make_shared<sensor_msgs::CameraInfo>(*bag.infos[frame]);
    info->header.stamp = stamp;
    timedPublish(info_pub_, info);
  }
  timedPublish(image_pub_, image);
  return true;
}

bool FramePublisher::publishInfo(const FlightBag& bag, int frame, const ros::Time& stamp) {
  if (frame < 0 || frame >= static_cast<int>(bag.infos.size()) || !bag.infos[frame]) return false;
  auto info = boost::make_shared<sensor_msgs::CameraInfo>(*bag.infos[frame]);
  info->header.stamp = stamp;
  timedPublish(info_pub_, info);
  return true;
}

OutputMonitor::OutputMonitor(ros::NodeHandle nh, const std::string& ns, const std::string& camera_frame,
                             const std::string& tag_prefix, int frames, bool inline_outputs)
    : camera_frame_(camera_frame), tag_prefix_(tag_prefix), base_(ns.empty() || ns.back() == '/' ? ns : ns + "/"), nh_(nh) {
  reset(frames);
  ros::NodeHandle out_nh(nh);
  if (inline_outputs) {
    inline_queue_.reset(new InlineCallbackQueue());
    out_nh.setCallbackQueue(inline_queue_.get());
  }
  detections_sub_ = out_nh.subscribe(base_ + "tag_detections", 100, &OutputMonitor::detectionsCb, this);
  listenToStageTimings(true, 0.0);
  tf_sub_ = out_nh.subscribe("/tf", 200, &OutputMonitor::tfCb, this);
}

uint32_t OutputMonitor::listenToStageTimings(bool on, double timeout_s) {
  if (!on) {
    timings_sub_.shutdown();
    return 0;
  }
  if (!timings_sub_) timings_sub_ = nh_.subscribe(base_ + "stage_timings", 100, &OutputMonitor::timingsCb, this);
  const ros::WallTime until = ros::WallTime::now() + ros::WallDuration(timeout_s);
  while (timings_sub_.getNumPublishers() == 0 && ros::WallTime::now() < until && ros::ok())
    ros::WallDuration(0.01).sleep();
  return timings_sub_.getNumPublishers();
}

void OutputMonitor::reset(int frames) {
  std::lock_guard<std::mutex> lock(mutex_);
  outputs_.assign(frames, FrameOutput());
  frame_of_stamp_.clear();
  stage_ms_.clear();
  expected_ = 0;
  arrived_ = 0;
  last_arrival_ = ros::WallTime::now();
}

void OutputMonitor::expect(int frame, const ros::Time& stamp, const ros::Time& sent) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (frame < 0 || frame >= static_cast<int>(outputs_.size())) return;
  outputs_[frame].published = true;
  outputs_[frame].stamp = stamp;
  outputs_[frame].sent = sent.isZero() ? stamp : sent;
  frame_of_stamp_[stamp.toNSec()] = frame;
  ++expected_;
}

int OutputMonitor::frameOf(const ros::Time& stamp) const {
  auto it = frame_of_stamp_.find(stamp.toNSec());
  return it == frame_of_stamp_.end() ? -1 : it->second;
}

void OutputMonitor::detectionsCb(const TagDetectionArray::ConstPtr& msg) {
  const ros::Time now = ros::Time::now();
  std::lock_guard<std::mutex> lock(mutex_);
  const int f = frameOf(msg->header.stamp);
  if (f < 0 || outputs_[f].detected) return;
  FrameOutput& o = outputs_[f];
  o.detected = true;
  o.detection_latency_s = (now - o.sent).toSec();
  o.detections = msg;
  ++arrived_;
  last_arrival_ = ros::WallTime::now();
  cv_.notify_all();
}

void OutputMonitor::timingsCb(const StageTimings::ConstPtr& msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (frameOf(msg->header.stamp) < 0) return;  // not this pass's
  for (size_t i = 0; i < msg->stage.size() && i < msg->ms.size(); ++i) {
    stage_ms_[msg->stage[i]].push_back(msg->ms[i]);
  }
}

void OutputMonitor::tfCb(const tf2_msgs::TFMessage::ConstPtr& msg) {
  const ros::Time now = ros::Time::now();
  std::lock_guard<std::mutex> lock(mutex_);
  for (const geometry_msgs::TransformStamped& t : msg->transforms) {
    if (t.header.frame_id != camera_frame_ ||
        t.child_frame_id.compare(0, tag_prefix_.size(), tag_prefix_) != 0) {
      continue;
    }
    const std::string id_text = t.child_frame_id.substr(tag_prefix_.size());
    if (id_text.empty() || id_text.find_first_not_of("0123456789") != std::string::npos ||
        id_text.size() > 9) {
      continue;
    }
    const int f = frameOf(t.header.stamp);
    if (f < 0) continue;
    FrameOutput& o = outputs_[f];
    if (!o.tf_seen) {
      o.tf_seen = true;
      o.tf_latency_s = (now - o.sent).toSec();
    }
    Eigen::Isometry3d p = Eigen::Isometry3d::Identity();
    const auto& q = t.transform.rotation;
    p.linear() = Eigen::Quaterniond(q.w, q.x, q.y, q.z).normalized().toRotationMatrix();
    p.translation() = Eigen::Vector3d(t.transform.translation.x, t.transform.translation.y,
                                      t.transform.translation.z);
    o.tf_camera_from_tag[std::stoi(id_text)] = p;
  }
}

bool OutputMonitor::waitFor(int frame, double timeout_s) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (frame < 0 || frame >= static_cast<int>(outputs_.size())) return false;
  return cv_.wait_for(lock, std::chrono::duration<double>(timeout_s),
                      [&] { return outputs_[frame].detected || !ros::ok(); }) &&
         outputs_[frame].detected;
}

void OutputMonitor::drain(double quiet_s, double max_s) {
  const ros::WallTime start = ros::WallTime::now();
  std::unique_lock<std::mutex> lock(mutex_);
  while (arrived_ < expected_ && ros::ok()) {
    const ros::WallTime now = ros::WallTime::now();
    if ((now - last_arrival_).toSec() > quiet_s || (now - start).toSec() > max_s) break;
    cv_.wait_for(lock, std::chrono::milliseconds(20));
  }
}

std::vector<FrameOutput> OutputMonitor::outputs() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return outputs_;
}

std::map<std::string, std::vector<double>> OutputMonitor::stageMs() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stage_ms_;
}

ros::WallTime OutputMonitor::lastArrival() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return last_arrival_;
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double rank = std::ceil(p / 100.0 * v.size());
  const size_t i = static_cast<size_t>(std::clamp(rank - 1.0, 0.0, static_cast<double>(v.size() - 1)));
  return v[i];
}

double mean(const std::vector<double>& v) {
  if (v.empty()) return 0.0;
  double s = 0.0;
  for (double x : v) s += x;
  return s / v.size();
}

std::vector<NodeletSpec> backendNodelets(const std::string& backend) {
  if (backend == "chain") {
    return {{"preprocess", "ravven_tag/Preprocess"},
            {"gradient", "ravven_tag/Gradient", true},
            {"kirsch_binarize", "ravven_tag/KirschBinarize", true},
            {"segmenter", "ravven_tag/Segmenter", true},
            {"quad_decode_pose", "ravven_tag/QuadDecodePose", true}};
  }
  if (backend == "fused") return {{"detector", "ravven_tag/Detector"}};
  if (backend == "apriltag3") return {{"apriltag3_detector", "ravven_tag/AprilTag3Detector"}};
  if (backend == "fpga") {
    return {{"fpga_frontend", "ravven_tag/FpgaFrontend"}, {"quad_decode_pose", "ravven_tag/QuadDecodePose"}};
  }
  return {};
}

}  // namespace flight
}  // namespace ravven_tag
