// ravven_tag/Detector: stages 1-8 fused in one callback (Detector::detect), the same code as the
// chain Preprocess .. QuadDecodePose, so both give the same detections bit for bit. The debug
// topics of the chain come from Detector::lastFrame().
//   image, camera_info (latest) -> tag_detections, tf, tag_detections_image, stage_timings,
//   preprocess/debug .. segmenter/debug
#include <dynamic_reconfigure/server.h>

#include <boost/make_shared.hpp>
#include <pluginlib/class_list_macros.hpp>

#include "common/config_options.h"
#include "common/debug_images.h"
#include "common/detection_output.h"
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
    reconfigure_.reset(new ReconfigureServer(config_mutex_, getPrivateNodeHandle()));
    reconfigure_->setCallback([this](DetectorConfig& c, uint32_t) {
      config_ = c;
      ++config_generation_;
    });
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

  // As QuadDecodePose: front-end and quad options in place, decode / pose through a new Detector.
  bool updateDetector() {
    DetectorConfig config;
    uint64_t generation;
    {
      std::lock_guard<boost::recursive_mutex> lock(config_mutex_);
      config = config_;
      generation = config_generation_;
    }
    if (detector_ && generation == applied_generation_) return true;
    DetectorOptions o;
    o.families = tag_params_.families;
    o.default_tag_size_m = tag_params_.default_size_m;
    o.tag_sizes_m = tag_params_.sizes_m;
    o.front_end.preprocess = preprocessFromConfig(config);
    o.front_end.kirsch = kirschFromConfig(config);
    o.front_end.binarize = binarizeFromConfig(config);
    o.front_end.segmenter = segmenterFromConfig(config);
    o.quads = quadsFromConfig(config);
    o.front_end.threads = o.quads.threads = threads();
    o.decode = decodeFromConfig(config);
    o.pose = poseFromConfig(config);
    const Status st = applyDetectorOptions(o, true, &detector_);
    applied_generation_ = generation;
    if (!st.ok()) {
      setConfigError("detector options: " + st.message);
      return detector_ != nullptr;
    }
    setConfigError("");
    return true;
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
    const FrontEndFrame& frame = detector_->lastFrame();
    output_.publish(result_, msg->header, detector_->lastGray());  // the input's size
    publishTimings(result_.timings, msg->header);
    debug_.publish(frame, msg->header);
    frameDone(msg->header);
  }

  using ReconfigureServer = dynamic_reconfigure::Server<DetectorConfig>;
  boost::recursive_mutex config_mutex_;
  DetectorConfig config_ = DetectorConfig::__getDefault__();
  uint64_t config_generation_ = 0, applied_generation_ = 0;
  std::unique_ptr<ReconfigureServer> reconfigure_;
  ros::Subscriber image_sub_, info_sub_;
  CameraInfoCache camera_info_;
  TagParams tag_params_;
  DetectionOutput output_;
  DebugOutputs debug_;

  std::unique_ptr<Detector> detector_;
  DetectionResult result_;
};

}  // namespace ravven_tag

PLUGINLIB_EXPORT_CLASS(ravven_tag::DetectorNodelet, nodelet::Nodelet)
