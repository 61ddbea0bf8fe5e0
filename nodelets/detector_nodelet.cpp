// ravven_tag/Detector: stages 1-8 fused in one callback (Detector::detect), the same code as the
// chain Preprocess .. QuadDecodePose, so both give the same detections bit for bit. The debug
// topics of the chain come from Detector::lastFrame().
//   image, camera_info (latest) -> tag_detections, tf, tag_detections_image, stage_timings,
//   preprocess/debug .. segmenter/debug

#include <boost/make_shared.hpp>
#include <pluginlib/class_list_macros.hpp>

#include "common/debug_images.h"
#include "common/detection_output.h"
#include "common/reconfigurable_detector.h"
#include "common/ros_conversions.h"
#include "common/stage_nodelet.h"
#include "ravven_tag/DetectorConfig.h"

namespace ravven_tag {

class DetectorNodelet : public StageNodelet {
 private:
  void onInit() override {
    initStage("detector");
    const Status st = readTagParams(getPrivateNodeHandle(), &tag_params_);
    if (!st.ok()) setConfigError("parameters: " + st.message);
    detector_.init(getPrivateNodeHandle(), &tag_params_);
    output_.init(this, tag_params_);
    debug_.init(this, {DebugPicture::kPreprocess, DebugPicture::kGradient, DebugPicture::kKirsch,
                       DebugPicture::kBinarize, DebugPicture::kSegmenter});
    startLazy();
  }

  bool alwaysSubscribed() const override { return tag_params_.publish_tf; }
  void subscribe() override {
    image_sub_ = cameraNodeHandle().subscribe("image", queueSize(), &DetectorNodelet::imageCb, this);
    info_sub_ = cameraNodeHandle().subscribe<sensor_msgs::CameraInfo>(
        "camera_info", 2,
        [this](const sensor_msgs::CameraInfoConstPtr& m) { camera_info_.set(m); });
  }
  void unsubscribe() override {
    image_sub_.shutdown();
    info_sub_.shutdown();
  }

  // Applies a changed configuration (common/reconfigurable_detector.h).
  bool updateDetector() {
    return detector_.update(threads(), [this](const std::string& e) { setConfigError(e); });
  }

  void imageCb(const sensor_msgs::ImageConstPtr& msg) {
    noteInput("image", bufferOf(*msg));
    if (!updateDetector()) return dropFrame("no detector (see the configuration error)");
    PixelFormat format;
    ImageView<const uint8_t> in;
    Status st = imageView(*msg, &format, &in, false);
    if (!st.ok()) return dropFrame("image: " + st.message);
    CameraIntrinsics storage;
    const CameraIntrinsics* camera = output_.camera(camera_info_, in.width, in.height, &storage);
    // The Kirsch planes only while a debug topic shows them (FrontEndOptions::keep_kirsch).
    const bool keep_kirsch = debug_.anyWanted();
    if (detector_->options().front_end.keep_kirsch != keep_kirsch) {
      FrontEndOptions fe = detector_->options().front_end;
      fe.keep_kirsch = keep_kirsch;
      st = detector_->setFrontEndOptions(fe);
      if (!st.ok()) return dropFrame("detector: " + st.message);
    }
    st = detector_->detect(in, format, camera, &result_);
    if (!st.ok()) return dropFrame("detector: " + st.message);
    uint64_t overflow = 0, dropped = 0;
    for (int d = 0; d < kNumDirections; ++d) {
      overflow += result_.counters.segment_overflow[d];
      dropped += result_.counters.dropped_pixels[d];
    }
    setSegmentCounters(overflow, dropped);
    setQuadsDropped(result_.counters.quads.dropped);
    const FrontEndFrame& frame = detector_->lastFrame();
    output_.publish(result_, msg->header, detector_->lastGray());  // the input's size
    publishTimings(result_.timings, msg->header);
    debug_.publish(frame, msg->header);
    frameDone(msg->header);
  }

  ros::Subscriber image_sub_, info_sub_;
  CameraInfoCache camera_info_;
  TagParams tag_params_;
  DetectionOutput output_;
  DebugOutputs debug_;

  ReconfigurableDetector<DetectorConfig, true> detector_;
  DetectionResult result_;
};

}  // namespace ravven_tag

PLUGINLIB_EXPORT_CLASS(ravven_tag::DetectorNodelet, nodelet::Nodelet)
