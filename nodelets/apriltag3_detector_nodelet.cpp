// ravven_tag/AprilTag3Detector: the reference (docs/design.md "Measuring"), libapriltag's AprilTag 3
// detector (apriltag3_reference.h) behind the same outputs as ours, with our pose stage
// (estimateTagPose) on its corners, so that only the detector differs in a comparison.
//   image, camera_info (latest) -> tag_detections, tf, tag_detections_image, stage_timings
//   (stages "apriltag3" = libapriltag's whole detector, then "pose")
// Static parameters (no reconfigure): ~max_hamming (2), ~quad_decimate (1), ~quad_sigma (0),
// ~nthreads (1), ~refine_edges (true), ~decode_sharpening (0.25), ~gray_mode (shift_add | bt601,
// default shift_add: the same gray as our front end, so both see the same pixels), plus the tag
// parameters of common/detection_output.h.
#include <boost/make_shared.hpp>
#include <pluginlib/class_list_macros.hpp>

#include "common/detection_output.h"
#include "common/ros_conversions.h"
#include "common/stage_nodelet.h"
#include "ravven_tag/apriltag3_reference.h"
#include "ravven_tag/stage_names.h"

namespace ravven_tag {

class AprilTag3DetectorNodelet : public StageNodelet {
 private:
  void onInit() override {
    initStage("apriltag3_detector");
    ros::NodeHandle& pnh = getPrivateNodeHandle();
    Status st = readTagParams(pnh, &tag_params_);
    AprilTag3Options o;
    o.families = tag_params_.families;
    double decimate = o.quad_decimate, sigma = o.quad_sigma;
    pnh.param("max_hamming", o.max_hamming, o.max_hamming);
    pnh.param("quad_decimate", decimate, decimate);
    pnh.param("quad_sigma", sigma, sigma);
    pnh.param("nthreads", o.nthreads, o.nthreads);
    pnh.param("refine_edges", o.refine_edges, o.refine_edges);
    pnh.param("decode_sharpening", o.decode_sharpening, o.decode_sharpening);
    o.quad_decimate = static_cast<float>(decimate);
    o.quad_sigma = static_cast<float>(sigma);
    std::string gray_mode = "shift_add";
    pnh.param("gray_mode", gray_mode, gray_mode);
    if (gray_mode == "bt601") {
      gray_mode_ = GrayMode::kBt601;
    } else if (gray_mode != "shift_add" && st.ok()) {
      st = Status::Error(StatusCode::kInvalidArgument, "~gray_mode must be shift_add or bt601");
    }
    if (st.ok()) st = AprilTag3Detector::create(o, &detector_);
    if (!st.ok()) setConfigError("parameters: " + st.message);
    output_.init(this, tag_params_);
    startLazy();
  }

  bool alwaysSubscribed() const override { return tag_params_.publish_tf; }
  void subscribe() override {
    image_sub_ =
        cameraNodeHandle().subscribe("image", queueSize(), &AprilTag3DetectorNodelet::imageCb, this);
    info_sub_ = cameraNodeHandle().subscribe<sensor_msgs::CameraInfo>(
        "camera_info", 2,
        [this](const sensor_msgs::CameraInfoConstPtr& m) { camera_info_.set(m); });
  }
  void unsubscribe() override {
    image_sub_.shutdown();
    info_sub_.shutdown();
  }

  void imageCb(const sensor_msgs::ImageConstPtr& msg) {
    noteInput("image", bufferOf(*msg));
    if (!detector_) return dropFrame("no detector (see the configuration error)");
    PixelFormat format;
    ImageView<const uint8_t> in;
    Status st = imageView(*msg, &format, &in, false);
    if (!st.ok()) return dropFrame("image: " + st.message);
    CameraIntrinsics storage;
    const CameraIntrinsics* camera = output_.camera(camera_info_, in.width, in.height, &storage);

    result_ = DetectionResult();
    StageClock clock(&result_.timings);
    ImageView<const uint8_t> gray = in;
    if (format != PixelFormat::kMono8) {
      gray_.resize(in.width, in.height);
      st = toGray(in, format, gray_mode_, gray_.view());
      if (!st.ok()) return dropFrame("gray: " + st.message);
      gray = gray_.cview();
    }
    st = detector_->detect(gray, &result_.detections);
    if (!st.ok()) return dropFrame("apriltag3: " + st.message);
    clock.stamp("apriltag3");
    if (camera != nullptr) {
      result_.poses.resize(result_.detections.size());
      result_.pose_status.resize(result_.detections.size());
      for (std::size_t i = 0; i < result_.detections.size(); ++i) {
        const double size = tag_params_.sizeOf(result_.detections[i].id);
        result_.pose_status[i] =
            size > 0 ? estimateTagPose(result_.detections[i], *camera, size, PoseOptions(),
                                       &result_.poses[i])
                     : Status::Error(StatusCode::kInvalidArgument, "unknown tag size");
      }
    }
    clock.stamp(kStagePose);
    output_.publish(result_, msg->header, gray);
    publishTimings(result_.timings, msg->header);
    frameDone(msg->header);
  }

  ros::Subscriber image_sub_, info_sub_;
  CameraInfoCache camera_info_;
  TagParams tag_params_;
  DetectionOutput output_;
  GrayMode gray_mode_ = GrayMode::kShiftAdd;
  std::unique_ptr<AprilTag3Detector> detector_;
  Image<uint8_t> gray_;
  DetectionResult result_;
};

}  // namespace ravven_tag

PLUGINLIB_EXPORT_CLASS(ravven_tag::AprilTag3DetectorNodelet, nodelet::Nodelet)
