// Stage 9 `localize` on the flight bag: playing, collecting and scoring (localize_bench.h).
#include "ros_tools/localize_bench.h"

#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <limits>
#include <mutex>
#include <set>
#include <unordered_map>

#include <Eigen/Dense>
#include <boost/make_shared.hpp>
#include <ros/ros.h>

#include "ros_tools/flight_bench.h"
#include "ros_tools/flight_plot.h"

namespace ravven_tag {
namespace flight {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;
constexpr double kChi2_6_95 = 12.5916;  // 95% point of chi-square with 6 degrees of freedom
constexpr std::size_t kNeesBatchFrames = 30;  // batch-means band: frames per batch

// The detecting backends the Localizer is benchmarked on (fpga needs its emulated device).
std::vector<NodeletSpec> detectorNodelets(const std::string& backend) {
  return backend == "fpga" ? std::vector<NodeletSpec>() : backendNodelets(backend);
}

// Collects one backend's detections and the Localizer's poses, matched to frames by stamp.
class Collector {
 public:
  Collector(ros::NodeHandle nh, const std::string& ns, const FlightBag& bag, const std::set<int>& map_ids)
      : map_ids_(map_ids) {
    for (size_t i = 0; i < bag.stamps.size(); ++i) frame_of_[bag.stamps[i].toNSec()] = static_cast<int>(i);
    frames_.assign(bag.stamps.size(), LocalizeFrame());
    det_sub_ = nh.subscribe(ns + "/tag_detections", 50, &Collector::detectionsCb, this);
    pose_sub_ = nh.subscribe(ns + "/localizer/pose", 50, &Collector::poseCb, this);
  }
  uint32_t publishers() const { return std::min(det_sub_.getNumPublishers(), pose_sub_.getNumPublishers()); }

  // Waits for frame f's detections, then (when it had map tags) for its pose, briefly: a frame the
  // Localizer cannot solve publishes no pose.
  void waitFor(int f, double timeout_s) {
    std::unique_lock<std::mutex> lock(mutex_);
    cv_.wait_for(lock, std::chrono::duration<double>(timeout_s), [&] { return frames_[f].detected || !ros::ok(); });
    if (frames_[f].map_tags > 0) {
      cv_.wait_for(lock, std::chrono::duration<double>(std::min(timeout_s, 0.5)),
                   [&] { return frames_[f].has_pose || !ros::ok(); });
    }
  }
  std::vector<LocalizeFrame> frames() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return frames_;
  }

 private:
  int frameOf(const ros::Time& stamp) const {
    auto it = frame_of_.find(stamp.toNSec());
    return it == frame_of_.end() ? -1 : it->second;
  }
  void detectionsCb(const TagDetectionArray::ConstPtr& msg) {
    std::lock_guard<std::mutex> lock(mutex_);
    const int f = frameOf(msg->header.stamp);
    if (f < 0 || frames_[f].detected) return;
    frames_[f].detected = true;
    frames_[f].detections = msg;
    for (const TagDetection& d : msg->detections) {
      if (!d.id.empty() && map_ids_.count(d.id[0])) ++frames_[f].map_tags;
    }
    cv_.notify_all();
  }
  void poseCb(const geometry_msgs::PoseWithCovarianceStamped::ConstPtr& msg) {
    std::lock_guard<std::mutex> lock(mutex_);
    const int f = frameOf(msg->header.stamp);
    if (f < 0 || frames_[f].has_pose) return;
    frames_[f].has_pose = true;
    frames_[f].pose = *msg;
    cv_.notify_all();
  }

  std::set<int> map_ids_;
  std::unordered_map<uint64_t, int> frame_of_;
  ros::Subscriber det_sub_, pose_sub_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::vector<LocalizeFrame> frames_;
};

double rotationAngleDeg(const Eigen::Matrix3d& R) {
  return Eigen::AngleAxisd(R).angle() * kRadToDeg;
}

// log of a rotation matrix as a rotation vector.
Eigen::Vector3d rotationVector(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

Eigen::Isometry3d poseOf(const geometry_msgs::PoseWithCovarianceStamped& m) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  const auto& q = m.pose.pose.orientation;
  T.linear() = Eigen::Quaterniond(q.w, q.x, q.y, q.z).normalized().toRotationMatrix();
  T.translation() = Eigen::Vector3d(m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z);
  return T;
}

double average(const std::vector<double>& v) {
  if (v.empty()) return 0.0;
  double s = 0.0;
  for (double x : v) s += x;
  return s / v.size();
}

double rms(const std::vector<double>& v) {
  if (v.empty()) return 0.0;
  double s = 0.0;
  for (double x : v) s += x * x;
  return std::sqrt(s / v.size());
}

std::string jsonNumbers(const std::vector<double>& v, const char* fmt) {
  std::string s = "[";
  char b[40];
  for (size_t i = 0; i < v.size(); ++i) {
    std::snprintf(b, sizeof(b), fmt, v[i]);
    s += (i ? "," : "") + std::string(std::isfinite(v[i]) ? b : "null");
  }
  return s + "]";
}

}  // namespace

Status runLocalizeBackend(const FlightBag& bag, const LocalizeBenchOptions& opt, const std::string& backend,
                          nodelet::Loader* loader, LocalizeRun* out) {
  const std::vector<NodeletSpec> nodelets = detectorNodelets(backend);
  if (nodelets.empty()) return Status::Error(StatusCode::kInvalidArgument, "unknown backend " + backend);
  if (bag.map_from_tag.empty()) {
    return Status::Error(StatusCode::kInvalidArgument, "the bag has no /tf_static map -> tag_<id> (no truth)");
  }
  out->backend = backend;
  ros::NodeHandle nh;
  const std::string ns = opt.ns_prefix + "/" + backend;
  const std::string det = ns + "/" + nodelets.back().name;
  nh.setParam(det + "/families", opt.families);
  nh.setParam(det + "/tag_size", opt.tag_size);
  nh.setParam(det + "/publish_tf", false);
  // Lockstep playback: no frame waits behind another, but keep the inputs deep enough anyway.
  for (const NodeletSpec& n : nodelets) {
    nh.setParam(ns + "/" + n.name + "/queue_size", 5);
    nh.setParam(ns + "/" + n.name + "/inline_input", n.inline_input);
  }
  const std::string loc = ns + "/localizer";
  nh.setParam(loc + "/map_file", opt.map_file);
  nh.setParam(loc + "/assume_camera_is_base", true);
  nh.setParam(loc + "/publish_tf", false);
  nh.setParam(loc + "/queue_size", 5);
  if (opt.corner_sigma_px > 0) nh.setParam(loc + "/corner_sigma_px", opt.corner_sigma_px);
  if (opt.max_tag_rms_px > 0) nh.setParam(loc + "/max_tag_rms_px", opt.max_tag_rms_px);
  if (opt.sigma_prior_dof >= 0) nh.setParam(loc + "/sigma_prior_dof", opt.sigma_prior_dof);
  nh.setParam(loc + "/sigma_from_residual", !opt.fixed_sigma);

  std::set<int> map_ids;
  for (const auto& kv : bag.map_from_tag) map_ids.insert(kv.first);
  ros::Publisher image_pub = nh.advertise<sensor_msgs::Image>(ns + "/image", 5);
  ros::Publisher info_pub = nh.advertise<sensor_msgs::CameraInfo>(ns + "/camera_info", 5);
  Collector col(nh, ns, bag, map_ids);

  std::vector<std::string> loaded;
  auto unloadAll = [&] {
    for (const std::string& l : loaded) loader->unload(l);
  };
  std::vector<NodeletSpec> all = nodelets;
  all.push_back({"localizer", "ravven_tag/Localizer"});
  for (const NodeletSpec& n : all) {
    const std::string name = ns + "/" + n.name;
    if (!loader->load(name, n.type, nodelet::M_string(), nodelet::V_string())) {
      unloadAll();
      return Status::Error(StatusCode::kInvalidArgument,
                           "cannot load " + std::string(n.type) + " (is the package built and sourced?)");
    }
    loaded.push_back(name);
  }
  const ros::WallTime connect_start = ros::WallTime::now();
  while (ros::ok() && (image_pub.getNumSubscribers() == 0 || info_pub.getNumSubscribers() == 0 ||
                       col.publishers() == 0)) {
    if ((ros::WallTime::now() - connect_start).toSec() > 10.0) {
      unloadAll();
      return Status::Error(StatusCode::kTimeout, "the nodelets of " + backend + " did not connect within 10 s");
    }
    ros::WallDuration(0.05).sleep();
  }
  // The chain subscribes stage by stage as the next one connects: give its inner topics a moment.
  ros::WallDuration(0.5).sleep();

  const int n = static_cast<int>(bag.images.size());
  const int first = std::clamp(opt.first_frame, 0, n);
  const int last = opt.frames > 0 ? std::min(n, first + opt.frames) : n;
  const ros::WallTime start = ros::WallTime::now();
  for (int f = first; f < last && ros::ok(); ++f) {
    if (!bag.images[f]) continue;
    // Bag stamps, not now(): the Localizer's previous-pose logic then sees the flight's 60 Hz.
    if (bag.infos[f]) {
      auto info = boost::make_shared<sensor_msgs::CameraInfo>(*bag.infos[f]);
      info->header.stamp = bag.stamps[f];
      info_pub.publish(info);
    }
    auto image = boost::make_shared<sensor_msgs::Image>(*bag.images[f]);
    image->header.stamp = bag.stamps[f];
    image_pub.publish(image);
    col.waitFor(f, opt.frame_timeout_s);
  }
  out->wall_s = (ros::WallTime::now() - start).toSec();
  out->frames = col.frames();
  unloadAll();
  return Status::Ok();
}

double headingDeg(const Eigen::Matrix3d& R) {
  return std::atan2(R(1, 0), R(0, 0)) * kRadToDeg;
}

LocalizeMetrics localizeMetrics(const FlightBag& bag, const LocalizeRun& run, double face_on_s) {
  LocalizeMetrics m;
  m.backend = run.backend;
  std::vector<double> pos, yaw, tilt, dist, nearest, nees;
  std::vector<std::pair<double, int>> by_error;
  const double t0 = bag.stamps_s.empty() ? 0.0 : bag.stamps_s.front();
  int prev = -1;
  for (size_t i = 0; i < run.frames.size() && i < bag.stamps_s.size(); ++i) {
    const LocalizeFrame& fr = run.frames[i];
    if (!fr.detected) continue;
    ++m.frames;
    const double t = bag.stamps_s[i] - t0;
    const bool face_on = t < face_on_s;
    if (face_on) ++m.face_on_frames;
    if (fr.map_tags > 0) ++m.frames_with_map_tags;
    if (!fr.has_pose || !bag.has_truth[i]) {
      prev = -1;
      continue;
    }
    ++m.frames_with_pose;
    const Eigen::Isometry3d est = poseOf(fr.pose);
    const Eigen::Isometry3d& truth = bag.map_from_camera[i];
    const Eigen::Vector3d dt = est.translation() - truth.translation();
    const Eigen::Vector3d dr = rotationVector(est.linear() * truth.linear().transpose());
    pos.push_back(dt.norm());
    yaw.push_back(dr.z() * kRadToDeg);
    tilt.push_back(std::hypot(dr.x(), dr.y()) * kRadToDeg);
    m.position_max_m = std::max(m.position_max_m, dt.norm());
    m.rotation_max_deg = std::max(m.rotation_max_deg, dr.norm() * kRadToDeg);
    by_error.push_back({dt.norm(), static_cast<int>(i)});

    double d_sum = 0.0, d_min = 1e300;
    int d_n = 0;
    if (fr.detections) {
      for (const TagDetection& d : fr.detections->detections) {
        if (d.id.empty()) continue;
        auto it = bag.map_from_tag.find(d.id[0]);
        if (it == bag.map_from_tag.end()) continue;
        const double r = (it->second.translation() - truth.translation()).norm();
        d_sum += r;
        d_min = std::min(d_min, r);
        ++d_n;
      }
    }
    if (d_n > 0) {
      dist.push_back(d_sum / d_n);
      nearest.push_back(d_min);
    }

    Eigen::Matrix<double, 6, 6> cov;
    for (int r = 0; r < 6; ++r) {
      for (int c = 0; c < 6; ++c) cov(r, c) = fr.pose.pose.covariance[6 * r + c];
    }
    Eigen::Matrix<double, 6, 1> e;
    e << dt, dr;
    double q = std::numeric_limits<double>::quiet_NaN();
    const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(cov);
    if (ldlt.info() == Eigen::Success && ldlt.isPositive() && cov.diagonal().minCoeff() > 0) {
      q = e.dot(ldlt.solve(e));
      if (std::isfinite(q)) nees.push_back(q);
    }

    // A flip: the estimate turns a lot between two consecutive frames while the truth hardly does.
    if (prev >= 0) {
      const Eigen::Isometry3d est_prev = poseOf(run.frames[prev].pose);
      const double est_turn = rotationAngleDeg(est.linear() * est_prev.linear().transpose());
      const double true_turn = rotationAngleDeg(truth.linear() * bag.map_from_camera[prev].linear().transpose());
      if (est_turn > kFlipDeg && true_turn < kFlipTruthDeg) {
        ++m.flips;
        if (face_on) ++m.face_on_flips;
      }
    }
    prev = static_cast<int>(i);

    m.frame.push_back(static_cast<int>(i));
    m.t_s.push_back(t);
    m.x.push_back(est.translation().x());
    m.y.push_back(est.translation().y());
    m.z.push_back(est.translation().z());
    m.yaw_deg.push_back(headingDeg(est.linear()));
    m.pos_err_m.push_back(dt.norm());
    m.yaw_err_deg.push_back(dr.z() * kRadToDeg);
    m.tilt_err_deg.push_back(std::hypot(dr.x(), dr.y()) * kRadToDeg);
    m.nees.push_back(q);
  }
  m.position_rms_m = rms(pos);
  m.yaw_rms_deg = rms(yaw);
  m.tilt_rms_deg = rms(tilt);
  m.mean_distance_m = average(dist);
  m.mean_nearest_m = average(nearest);
  m.position_rms_pct = m.mean_distance_m > 0 ? 100.0 * m.position_rms_m / m.mean_distance_m : 0.0;
  m.nees_frames = static_cast<int>(nees.size());
  if (!nees.empty()) {
    m.nees_mean = average(nees);
    std::vector<double> s = nees;
    std::sort(s.begin(), s.end());
    m.nees_median = s[s.size() / 2];
    // The mean of N independent chi2_6 values has mean 6 and variance 12 / N (normal for large N).
    // Consecutive frames share the scene, so their errors are correlated and the band is a
    // lower bound on the real spread.
    const double half = 1.96 * std::sqrt(12.0 / nees.size());
    m.nees_band_lo = 6.0 - half;
    m.nees_band_hi = 6.0 + half;
    // The band that takes the correlation in: batch means. The frames in order, cut into batches
    // of kNeesBatchFrames (half a second at 60 Hz: the drone moves on by a good part of a tag in
    // that time, so batch means are close to independent where single frames are not); the
    // spread of the batch means estimates that of the overall mean: 6 +- 1.96 sd(batch means) /
    // sqrt(batches), never narrower than the independent band. Needs at least 4 batches; else it
    // is the independent band.
    const std::size_t batches = nees.size() / kNeesBatchFrames;
    m.nees_batch_lo = m.nees_band_lo;
    m.nees_batch_hi = m.nees_band_hi;
    if (batches >= 4) {
      std::vector<double> means(batches, 0.0);
      for (std::size_t b = 0; b < batches; ++b) {
        for (std::size_t k = 0; k < kNeesBatchFrames; ++k) means[b] += nees[b * kNeesBatchFrames + k];
        means[b] /= static_cast<double>(kNeesBatchFrames);
      }
      const double mu = average(means);
      double ss = 0.0;
      for (double v : means) ss += (v - mu) * (v - mu);
      const double sd = std::sqrt(ss / static_cast<double>(batches - 1));
      const double batch_half = std::max(half, 1.96 * sd / std::sqrt(static_cast<double>(batches)));
      m.nees_batch_lo = 6.0 - batch_half;
      m.nees_batch_hi = 6.0 + batch_half;
    }
    m.nees_within_95 =
        static_cast<double>(std::count_if(nees.begin(), nees.end(), [](double v) { return v < kChi2_6_95; })) /
        nees.size();
  }
  std::sort(by_error.rbegin(), by_error.rend());
  for (size_t i = 0; i < by_error.size() && i < 10; ++i) m.worst_frames.push_back(by_error[i].second);
  return m;
}

bool sameDetections(const LocalizeRun& a, const LocalizeRun& b, int* differing) {
  int diff = 0;
  for (size_t i = 0; i < a.frames.size() && i < b.frames.size(); ++i) {
    const auto& da = a.frames[i].detections;
    const auto& db = b.frames[i].detections;
    if (!da && !db) continue;
    bool same = da && db && da->detections.size() == db->detections.size();
    for (size_t k = 0; same && k < da->detections.size(); ++k) {
      same = da->detections[k].id == db->detections[k].id && da->detections[k].corners == db->detections[k].corners;
    }
    if (!same) ++diff;
  }
  if (differing) *differing = diff;
  return diff == 0;
}

Status writeLocalizeJson(const std::string& path, const std::string& bag_path, const std::string& map_path,
                         const std::vector<LocalizeMetrics>& metrics, const std::string& extra_json) {
  FILE* f = std::fopen(path.c_str(), "w");
  if (!f) return Status::Error(StatusCode::kIoError, "cannot write " + path);
  std::fprintf(f, "{\n  \"bag\": \"%s\",\n  \"map\": \"%s\",\n", bag_path.c_str(), map_path.c_str());
  std::fprintf(f,
               "  \"compared\": \"camera optical frame in map (Localizer ~pose with assume_camera_is_base) vs "
               "the bag's /tf map -> camera; rotation errors log(R_est R_true^T) in map axes; distance = mean "
               "true camera-to-detected-map-tag distance\",\n");
  if (!extra_json.empty()) std::fprintf(f, "%s,\n", extra_json.c_str());
  std::fprintf(f, "  \"backends\": {\n");
  for (size_t i = 0; i < metrics.size(); ++i) {
    const LocalizeMetrics& m = metrics[i];
    std::string worst = "[";
    for (size_t k = 0; k < m.worst_frames.size(); ++k) worst += (k ? "," : "") + std::to_string(m.worst_frames[k]);
    worst += "]";
    std::vector<double> frame(m.frame.begin(), m.frame.end());
    std::fprintf(f,
                 "    \"%s\": {\"frames\": %d, \"frames_with_map_tags\": %d, \"frames_with_pose\": %d,\n"
                 "      \"mean_distance_m\": %.4f, \"mean_nearest_m\": %.4f,\n"
                 "      \"position_rms_m\": %.5f, \"position_rms_pct_of_distance\": %.4f, \"position_max_m\": %.4f,\n"
                 "      \"yaw_rms_deg\": %.4f, \"roll_pitch_rms_deg\": %.4f, \"rotation_max_deg\": %.3f,\n"
                 "      \"face_on_frames\": %d, \"face_on_flips\": %d, \"flips\": %d,\n"
                 "      \"nees_frames\": %d, \"nees_mean\": %.3f, \"nees_median\": %.3f, \"nees_band95\": [%.3f, %.3f], \"nees_band95_batch_means\": [%.3f, %.3f],"
                 " \"nees_fraction_under_chi2_95\": %.4f,\n"
                 "      \"worst_frames\": %s,\n"
                 "      \"per_frame\": {\"frame\": %s, \"t_s\": %s, \"pos_err_m\": %s, \"yaw_err_deg\": %s,"
                 " \"roll_pitch_err_deg\": %s, \"nees\": %s}}%s\n",
                 m.backend.c_str(), m.frames, m.frames_with_map_tags, m.frames_with_pose, m.mean_distance_m,
                 m.mean_nearest_m, m.position_rms_m, m.position_rms_pct, m.position_max_m, m.yaw_rms_deg,
                 m.tilt_rms_deg, m.rotation_max_deg, m.face_on_frames, m.face_on_flips, m.flips, m.nees_frames,
                 m.nees_mean, m.nees_median, m.nees_band_lo, m.nees_band_hi, m.nees_batch_lo, m.nees_batch_hi,
                 m.nees_within_95, worst.c_str(),
                 jsonNumbers(frame, "%.0f").c_str(), jsonNumbers(m.t_s, "%.4f").c_str(),
                 jsonNumbers(m.pos_err_m, "%.5f").c_str(), jsonNumbers(m.yaw_err_deg, "%.4f").c_str(),
                 jsonNumbers(m.tilt_err_deg, "%.4f").c_str(), jsonNumbers(m.nees, "%.3f").c_str(),
                 i + 1 < metrics.size() ? "," : "");
  }
  std::fprintf(f, "  }\n}\n");
  if (std::fclose(f) != 0) return Status::Error(StatusCode::kIoError, "cannot write " + path);
  return Status::Ok();
}

Status writeLocalizeTrack(const std::string& path, const FlightBag& bag, const std::vector<LocalizeMetrics>& metrics) {
  const double t0 = bag.stamps_s.empty() ? 0.0 : bag.stamps_s.front();
  PlotSeries tx{"truth", cv::Scalar(0, 0, 0), true, {}, {}}, ty = tx, tz = tx, tyaw = tx;
  for (size_t i = 0; i < bag.stamps_s.size(); ++i) {
    if (!bag.has_truth[i]) continue;
    const double t = bag.stamps_s[i] - t0;
    const Eigen::Isometry3d& T = bag.map_from_camera[i];
    tx.t.push_back(t);
    tx.v.push_back(T.translation().x());
    ty.t.push_back(t);
    ty.v.push_back(T.translation().y());
    tz.t.push_back(t);
    tz.v.push_back(T.translation().z());
    tyaw.t.push_back(t);
    tyaw.v.push_back(headingDeg(T.linear()));
  }
  std::vector<PlotPanel> panels = {{"camera x in map (m)", {tx}},
                                   {"camera y in map (m)", {ty}},
                                   {"camera z in map (m)", {tz}},
                                   {"heading: camera x axis in the map's xy plane (deg)", {tyaw}},
                                   {"position error (cm)", {}}};
  std::string title = "Localizer on the flight bag:";
  char b[200];
  for (const LocalizeMetrics& m : metrics) {
    const cv::Scalar c = backendColor(m.backend);
    panels[0].series.push_back({m.backend, c, false, m.t_s, m.x});
    panels[1].series.push_back({m.backend, c, false, m.t_s, m.y});
    panels[2].series.push_back({m.backend, c, false, m.t_s, m.z});
    panels[3].series.push_back({m.backend, c, false, m.t_s, m.yaw_deg});
    std::vector<double> cm(m.pos_err_m.size());
    std::transform(m.pos_err_m.begin(), m.pos_err_m.end(), cm.begin(), [](double v) { return 100.0 * v; });
    panels[4].series.push_back({m.backend, c, false, m.t_s, cm});
    std::snprintf(b, sizeof(b), "  %s pos %.1f mm (%.2f%%) yaw %.2f deg NEES %.1f", m.backend.c_str(),
                  1e3 * m.position_rms_m, m.position_rms_pct, m.yaw_rms_deg, m.nees_mean);
    title += b;
  }
  return writePlot(path, title, panels);
}

}  // namespace flight
}  // namespace ravven_tag
