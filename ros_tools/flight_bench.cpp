// Playing a flight bag through running nodelets and collecting the outputs (flight_bench.h).
#include "ros_tools/flight_bench.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <ctime>

#include <pthread.h>
#include <sched.h>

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

struct HostStallMonitor::Shared {
  std::atomic<bool> stop{false};
  std::mutex mutex;
  std::vector<Stall> stalls;
  std::vector<double> cpu_s;      // per thread, written as it leaves
  std::atomic<long> wakeups{0};
  std::vector<std::atomic<bool>> started;
  std::vector<int> start_error;   // per thread: 0, or the errno of pthread_setschedparam
  explicit Shared(std::size_t n) : cpu_s(n, 0.0), started(n), start_error(n, 0) {}
};

bool HostStallMonitor::start(int priority, double period_ms, double threshold_ms, std::string* error) {
  stop();
  cpu_set_t allowed;
  CPU_ZERO(&allowed);
  std::vector<int> cpus;
  if (sched_getaffinity(0, sizeof(allowed), &allowed) == 0) {
    for (int c = 0; c < CPU_SETSIZE; ++c)
      if (CPU_ISSET(c, &allowed)) cpus.push_back(c);
  }
  if (cpus.empty()) cpus.push_back(-1);  // no affinity known: one unpinned thread
  shared_ = std::make_shared<Shared>(cpus.size());
  const long period_ns = std::max(100000L, static_cast<long>(period_ms * 1e6));
  const double threshold_s = threshold_ms * 1e-3;
  for (std::size_t i = 0; i < cpus.size(); ++i) {
    threads_.emplace_back([shared = shared_, i, cpu = cpus[i], priority, period_ns, threshold_s] {
      if (cpu >= 0) {
        cpu_set_t one;
        CPU_ZERO(&one);
        CPU_SET(cpu, &one);
        pthread_setaffinity_np(pthread_self(), sizeof(one), &one);
      }
      sched_param sp{};
      sp.sched_priority = priority;
      shared->start_error[i] = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
      shared->started[i].store(true);
      if (shared->start_error[i] != 0) return;
      const double cpu0 = threadCpuSeconds();
      timespec due{};
      clock_gettime(CLOCK_MONOTONIC, &due);
      std::vector<Stall> mine;
      while (!shared->stop.load(std::memory_order_relaxed)) {
        due.tv_nsec += period_ns;
        while (due.tv_nsec >= 1000000000L) due.tv_nsec -= 1000000000L, ++due.tv_sec;
        clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &due, nullptr);
        timespec now{};
        clock_gettime(CLOCK_MONOTONIC, &now);
        shared->wakeups.fetch_add(1, std::memory_order_relaxed);
        const double late_s = (now.tv_sec - due.tv_sec) + 1e-9 * (now.tv_nsec - due.tv_nsec);
        if (late_s > threshold_s) {
          const ros::WallTime wall_now = ros::WallTime::now();  // the frames' clock, only when needed
          mine.push_back({wall_now - ros::WallDuration(late_s), wall_now});
          due = now;  // the next deadline a period after this wake-up, not a burst of missed ones
        }
      }
      std::lock_guard<std::mutex> lock(shared->mutex);
      shared->stalls.insert(shared->stalls.end(), mine.begin(), mine.end());
      shared->cpu_s[i] = threadCpuSeconds() - cpu0;
    });
  }
  for (std::size_t i = 0; i < cpus.size(); ++i)
    while (!shared_->started[i].load()) std::this_thread::yield();
  for (std::size_t i = 0; i < cpus.size(); ++i) {
    if (shared_->start_error[i] != 0) {
      if (error) *error = "SCHED_FIFO priority " + std::to_string(priority) + " refused (" +
                          std::strerror(shared_->start_error[i]) + ")";
      stop();
      return false;
    }
  }
  return true;
}

std::vector<HostStallMonitor::Stall> HostStallMonitor::stop() {
  if (!shared_) return {};
  shared_->stop.store(true);
  for (std::thread& t : threads_) t.join();
  threads_.clear();
  std::lock_guard<std::mutex> lock(shared_->mutex);
  std::vector<Stall> stalls = shared_->stalls;
  std::sort(stalls.begin(), stalls.end(), [](const Stall& a, const Stall& b) { return a.from < b.from; });
  return stalls;
}

double HostStallMonitor::cpuSeconds() const {
  if (!shared_) return 0.0;
  std::lock_guard<std::mutex> lock(shared_->mutex);
  double s = 0.0;
  for (double c : shared_->cpu_s) s += c;
  return s;
}

long HostStallMonitor::wakeups() const { return shared_ ? shared_->wakeups.load() : 0; }

std::vector<bool> framesHitByStalls(const std::vector<FrameOutput>& outputs,
                                    const std::vector<HostStallMonitor::Stall>& stalls) {
  std::vector<bool> hit(outputs.size(), false);
  for (std::size_t k = 0; k < outputs.size(); ++k) {
    const FrameOutput& o = outputs[k];
    if (!o.published || !o.detected) continue;
    const ros::WallTime a(o.sent.toSec()), b(o.sent.toSec() + o.detection_latency_s);
    // Stalls are sorted by start: those starting before b, ending after a.
    for (const HostStallMonitor::Stall& s : stalls) {
      if (s.from > b) break;
      if (s.to > a) {
        hit[k] = true;
        break;
      }
    }
  }
  return hit;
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
