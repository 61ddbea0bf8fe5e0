// ravven_tag/Localizer: stage 9 `localize` (docs/design.md "Localize"; the thesis's ch. 1 goal,
// absolute positioning of the UAV from fiducials). One instance per camera: the core Localizer
// (include/ravven_tag/localizer.h) on the tag_detections of any backend, then the camera pose is
// carried to base_link through the tf extrinsic and published for a flight controller.
//   tag_detections (TagDetectionArray) + camera_info (latest) + tf (camera -> base_link
//   [, odom -> base_link]) -> tf map -> base_link (or map -> odom, REP-105), ~pose
//   (PoseWithCovarianceStamped), ~odometry (optional), ~markers (the map, on connection),
//   diagnostics. Parameters and frames: docs/localization.md.
#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <geometry_msgs/TransformStamped.h>
#include <nav_msgs/Odometry.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_broadcaster.h>
#include <tf2_ros/transform_listener.h>

#include <boost/make_shared.hpp>
#include <pluginlib/class_list_macros.hpp>

#include <cmath>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <vector>

#include "common/detection_output.h"
#include "common/localize_frames.h"
#include "common/ros_conversions.h"
#include "common/stage_nodelet.h"
#include "ravven_tag/TagDetectionArray.h"
#include "ravven_tag/localizer.h"
#include "ravven_tag/tag_map.h"

namespace ravven_tag {
namespace {

std::string joinIds(const std::vector<int>& ids) {
  std::string s;
  for (int id : ids) s += (s.empty() ? "" : " ") + std::to_string(id);
  return s.empty() ? "-" : s;
}

// TagDetection -> the core's Detection. Corners: same order and pixel convention on both sides
// (TagDetection.msg, detection.h).
Detection detectionFromMsg(const TagDetection& m) {
  Detection d;
  d.family = m.family;
  d.id = m.id.empty() ? -1 : m.id[0];
  d.hamming = m.hamming;
  d.decision_margin = m.decision_margin;
  for (size_t k = 0; k < 4; ++k) d.p[k] = {m.corners[2 * k], m.corners[2 * k + 1]};
  d.c = {m.centre[0], m.centre[1]};
  for (size_t k = 0; k < 9; ++k) d.H[k] = m.homography[k];
  return d;
}

bool finiteCorners(const TagDetection& m) {
  for (double v : m.corners)
    if (!std::isfinite(v)) return false;
  return true;
}

}  // namespace

class LocalizerNodelet : public StageNodelet {
 private:
  void onInit() override {
    initStage("localizer");
    ros::NodeHandle& pnh = getPrivateNodeHandle();
    pnh.param<std::string>("map_file", map_file_, "");
    pnh.param<std::string>("base_frame", base_frame_, "base_link");
    pnh.param<std::string>("odom_frame", odom_frame_, "");
    pnh.param("publish_tf", publish_tf_, true);
    pnh.param("publish_odometry", publish_odometry_, false);
    pnh.param("assume_camera_is_base", assume_camera_is_base_, false);
    pnh.param("tf_timeout", tf_timeout_s_, 0.05);
    LocalizerOptions o;
    pnh.param("corner_sigma_px", o.corner_sigma_px, o.corner_sigma_px);
    pnh.param("sigma_from_residual", o.sigma_from_residual, o.sigma_from_residual);
    pnh.param("sigma_prior_dof", o.sigma_prior_dof, o.sigma_prior_dof);
    pnh.param("max_tag_rms_px", o.max_tag_rms_px, o.max_tag_rms_px);
    pnh.param("init_gate_px", o.init_gate_px, o.init_gate_px);
    pnh.param("branch_switch_evidence", o.branch_switch_evidence, o.branch_switch_evidence);
    pnh.param("branch_evidence_decay", o.branch_evidence_decay, o.branch_evidence_decay);
    pnh.param("prior_max_age_s", o.prior_max_age_s, o.prior_max_age_s);
    pnh.param("max_iterations", o.max_iterations, o.max_iterations);

    // A broken map refuses the nodelet's work, never the manager: the error (file:line: key:
    // problem, from the loader) goes to the log and stays in the diagnostics; nothing subscribes.
    TagMap map;
    Status st = map_file_.empty()
                    ? Status::Error(StatusCode::kInvalidArgument, "~map_file is not set")
                    : loadTagMap(map_file_, &map);
    if (st.ok()) st = Localizer::create(map, o, &localizer_);
    if (!st.ok()) {
      localizer_.reset();
      NODELET_FATAL("ravven_tag/Localizer: map refused, not localizing: %s", st.message.c_str());
      setConfigError("map: " + st.message);
    } else {
      pnh.param<std::string>("map_frame", map_frame_, map.frame_id);
      NODELET_INFO("ravven_tag/Localizer: %d placed tags from %s (frame %s)", map.localizableCount(),
                   map_file_.c_str(), map_frame_.c_str());
      markers_ = boost::make_shared<visualization_msgs::MarkerArray>(
          mapMarkers(map, map_frame_, ros::Time(0)));
    }

    tf_buffer_.reset(new tf2_ros::Buffer());
    tf_listener_.reset(new tf2_ros::TransformListener(*tf_buffer_, getNodeHandle(), true));
    tf_broadcaster_.reset(new tf2_ros::TransformBroadcaster());
    pose_pub_ = pnh.advertise<geometry_msgs::PoseWithCovarianceStamped>("pose", 10);
    if (publish_odometry_) odom_pub_ = pnh.advertise<nav_msgs::Odometry>("odometry", 10);
    // Lazy markers: the map is static, so each new subscriber gets the array once on connection.
    ros::SubscriberStatusCallback send_markers = [this](const ros::SingleSubscriberPublisher& p) {
      if (markers_) p.publish(*markers_);
    };
    markers_pub_ = pnh.advertise<visualization_msgs::MarkerArray>("markers", 1, send_markers);
    startLazy();
  }

  // tf has no subscriber count, and a flight controller's ~pose may be remapped anywhere: always on.
  bool alwaysSubscribed() const override { return true; }
  void subscribe() override {
    if (!localizer_) return;
    detections_sub_ = getNodeHandle().subscribe<TagDetectionArray>(
        "tag_detections", queueSize(), &LocalizerNodelet::detectionsCb, this);
    info_sub_ = getNodeHandle().subscribe<sensor_msgs::CameraInfo>(
        "camera_info", 2, [this](const sensor_msgs::CameraInfoConstPtr& m) { camera_info_.set(m); });
  }
  void unsubscribe() override {
    detections_sub_.shutdown();
    info_sub_.shutdown();
  }

  // T_camera_base (base_link in the camera frame). False (with a WARN set) when it cannot be had.
  bool extrinsic(const std::string& camera_frame, const ros::Time& stamp, RigidTransform* T_camera_base) {
    std::string problem;
    if (camera_frame.empty()) {
      problem = "tag_detections carry no frame_id";
    } else if (camera_frame == base_frame_) {
      problem = "the camera frame '" + camera_frame + "' is the base frame";
    } else {
      geometry_msgs::TransformStamped t;
      // At the frame's stamp (a moving gimbal), else the latest (a static extrinsic published late).
      try {
        t = tf_buffer_->lookupTransform(camera_frame, base_frame_, stamp);
        setWarning("extrinsic", "");
        setExtrinsicSource("tf " + camera_frame + " -> " + base_frame_);
        *T_camera_base = transformFromMsg(t.transform);
        return true;
      } catch (const tf2::TransformException&) {
      }
      try {
        t = tf_buffer_->lookupTransform(camera_frame, base_frame_, ros::Time(0));
        setWarning("extrinsic", "");
        setExtrinsicSource("tf " + camera_frame + " -> " + base_frame_ + " (latest)");
        *T_camera_base = transformFromMsg(t.transform);
        return true;
      } catch (const tf2::TransformException& e) {
        problem = "no tf " + camera_frame + " -> " + base_frame_ + " (" + e.what() + ")";
      }
    }
    if (assume_camera_is_base_) {
      setWarning("extrinsic", problem +
                                  ": base_link = camera frame (~assume_camera_is_base); its axes are "
                                  "the optical frame's (z forward), not REP-103's body axes");
      setExtrinsicSource("identity (~assume_camera_is_base)");
      *T_camera_base = RigidTransform();
      return true;
    }
    setWarning("extrinsic", problem + ": not localizing (publish the extrinsic on tf, or set "
                                      "~assume_camera_is_base to use identity)");
    setExtrinsicSource("none");
    return false;
  }

  void setExtrinsicSource(const std::string& text) {
    std::lock_guard<std::mutex> lock(diag_mutex_);
    extrinsic_source_ = text;
  }

  void detectionsCb(const TagDetectionArrayConstPtr& msg) {
    noteInput("tag_detections", bufferOf(*msg));
    const sensor_msgs::CameraInfoConstPtr info = camera_info_.get();
    if (!info) {
      setWarning("camera_info", "no camera_info received yet");
      return;
    }
    setWarning("camera_info", "");
    CameraIntrinsics camera;
    Status st = cameraFromInfo(*info, 0, 0, &camera);
    if (!st.ok()) return dropFrame("camera_info: " + st.message);

    detections_.clear();
    int placed = 0;
    for (const TagDetection& m : msg->detections) {
      if (m.id.empty() || !finiteCorners(m)) continue;
      detections_.push_back(detectionFromMsg(m));
      const MapTag* t = localizer_->map().find(detections_.back().id);
      if (t && t->has_pose) ++placed;
    }
    // No map tag in view is the normal state between tags, not an error.
    if (placed == 0) {
      std::lock_guard<std::mutex> lock(diag_mutex_);
      ++frames_without_map_tags_;
      return;
    }
    RigidTransform T_camera_base;
    if (!extrinsic(msg->header.frame_id, msg->header.stamp, &T_camera_base)) return;

    st = localizer_->localize(detections_, camera, msg->header.stamp.toSec(), &result_);
    if (!st.ok()) return dropFrame("localize: " + st.message);

    RigidTransform T_map_camera;
    T_map_camera.R = result_.R;
    T_map_camera.t = result_.t;
    const RigidTransform T_map_base = composeTransforms(T_map_camera, T_camera_base);
    const Covariance6 cov = baseCovariance(result_.covariance, T_map_camera, T_camera_base);

    auto pose = boost::make_shared<geometry_msgs::PoseWithCovarianceStamped>();
    pose->header.stamp = msg->header.stamp;
    pose->header.frame_id = map_frame_;
    pose->pose.pose = poseToMsg(T_map_base);
    for (size_t i = 0; i < 36; ++i) pose->pose.covariance[i] = cov[i];
    publishShared(pose_pub_, pose);

    if (publish_odometry_) {
      auto odom = boost::make_shared<nav_msgs::Odometry>();
      odom->header = pose->header;
      odom->child_frame_id = base_frame_;
      odom->pose = pose->pose;
      // A single-frame fix carries no velocity: twist zero with a huge variance ("unknown").
      for (size_t i = 0; i < 6; ++i) odom->twist.covariance[7 * i] = 1e6;
      publishShared(odom_pub_, odom);
    }
    if (publish_tf_) publishTf(T_map_base, msg->header.stamp);

    {
      std::lock_guard<std::mutex> lock(diag_mutex_);
      last_used_ = result_.tags_used;
      last_rejected_ = result_.tags_rejected;
      last_unknown_ = result_.tags_unknown;
      last_rms_px_ = result_.rms_residual_px;
      last_sigma_px_ = result_.sigma_px;
      last_ambiguity_ = result_.ambiguity;
      last_sigma_m_ = std::sqrt(std::max(0.0, cov[0] + cov[7] + cov[14]));
      ++localized_;
      rejected_total_ += result_.tags_rejected.size();
    }
    frameDone(msg->header);
  }

  // map -> base_link, or map -> odom when an odometry frame owns base_link (REP-105: base_link
  // has one parent; map -> odom = T_map_base * T_odom_base^-1 keeps odom's continuity).
  void publishTf(const RigidTransform& T_map_base, const ros::Time& stamp) {
    geometry_msgs::TransformStamped t;
    t.header.stamp = stamp;
    t.header.frame_id = map_frame_;
    if (odom_frame_.empty()) {
      t.child_frame_id = base_frame_;
      t.transform = transformToMsg(T_map_base);
    } else {
      geometry_msgs::TransformStamped odom_base;
      try {
        odom_base = tf_buffer_->lookupTransform(odom_frame_, base_frame_, stamp,
                                                ros::Duration(std::max(0.0, tf_timeout_s_)));
      } catch (const tf2::TransformException& e) {
        // Publishing map -> base_link instead would give base_link a second parent: no tf.
        setWarning("odom", "no tf " + odom_frame_ + " -> " + base_frame_ + " at the frame's stamp (" +
                               e.what() + "): map -> " + odom_frame_ + " not published");
        return;
      }
      setWarning("odom", "");
      t.child_frame_id = odom_frame_;
      t.transform = transformToMsg(
          composeTransforms(T_map_base, invertTransform(transformFromMsg(odom_base.transform))));
    }
    tf_broadcaster_->sendTransform(t);
  }

  void addDiagnostics(diagnostic_updater::DiagnosticStatusWrapper& stat) override {
    std::lock_guard<std::mutex> lock(diag_mutex_);
    stat.add("map file", map_file_);
    stat.add("map frame", map_frame_);
    stat.add("map tags placed", localizer_ ? localizer_->map().localizableCount() : 0);
    stat.add("extrinsic", extrinsic_source_);
    stat.add("frames localized", localized_);
    stat.add("frames without map tags", frames_without_map_tags_);
    stat.add("tags used", joinIds(last_used_));
    stat.add("tags used count", last_used_.size());
    stat.add("tags rejected", joinIds(last_rejected_));
    stat.add("tags rejected total", rejected_total_);
    stat.add("tags not in map", joinIds(last_unknown_));
    stat.add("rms residual (px)", last_rms_px_);
    stat.add("corner sigma of the covariance (px)", last_sigma_px_);
    stat.add("ambiguity", last_ambiguity_);
    stat.add("position sigma (m)", last_sigma_m_);
  }

  std::string map_file_, map_frame_ = "map", base_frame_, odom_frame_;
  bool publish_tf_ = true, publish_odometry_ = false, assume_camera_is_base_ = false;
  double tf_timeout_s_ = 0.05;

  std::unique_ptr<Localizer> localizer_;
  boost::shared_ptr<visualization_msgs::MarkerArray> markers_;
  std::unique_ptr<tf2_ros::Buffer> tf_buffer_;
  std::unique_ptr<tf2_ros::TransformListener> tf_listener_;
  std::unique_ptr<tf2_ros::TransformBroadcaster> tf_broadcaster_;
  ros::Publisher pose_pub_, odom_pub_, markers_pub_;
  ros::Subscriber detections_sub_, info_sub_;
  CameraInfoCache camera_info_;

  // Per-frame scratch (the detections callback is not run concurrently with itself).
  std::vector<Detection> detections_;
  LocalizerResult result_;

  // For the diagnostics, under diag_mutex_.
  std::mutex diag_mutex_;
  std::string extrinsic_source_ = "none yet";
  std::vector<int> last_used_, last_rejected_, last_unknown_;
  double last_rms_px_ = 0, last_ambiguity_ = 0, last_sigma_m_ = 0, last_sigma_px_ = 0;
  uint64_t localized_ = 0, frames_without_map_tags_ = 0, rejected_total_ = 0;
};

}  // namespace ravven_tag

PLUGINLIB_EXPORT_CLASS(ravven_tag::LocalizerNodelet, nodelet::Nodelet)
