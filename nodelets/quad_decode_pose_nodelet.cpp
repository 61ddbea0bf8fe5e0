// ravven_tag/QuadDecodePose: stages 6-8 `quads`, `decode`, `pose` (docs/design.md "Back end") on the
// chain's segments and gray image: Detector::detectFromSegments, the same code the fused
// Detector runs after its front end.
//   preprocess/gray + segmenter/segments (exact time), camera_info (latest) -> tag_detections,
//   tf, tag_detections_image (common/detection_output.h)
#include <message_filters/subscriber.h>
#include <message_filters/sync_policies/exact_time.h>
#include <message_filters/synchronizer.h>

#include <boost/bind/bind.hpp>
#include <boost/make_shared.hpp>
#include <pluginlib/class_list_macros.hpp>

#include "common/detection_output.h"
#include "common/reconfigurable_detector.h"
#include "common/ros_conversions.h"
#include "common/stage_nodelet.h"
#include "ravven_tag/QuadDecodePoseConfig.h"

namespace ravven_tag {

class QuadDecodePoseNodelet : public StageNodelet {
 private:
  using Policy = message_filters::sync_policies::ExactTime<sensor_msgs::Image, SegmentArray>;

  void onInit() override {
    initStage("quad_decode_pose");
    const Status st = readTagParams(getPrivateNodeHandle(), &tag_params_);
    if (!st.ok()) setConfigError("parameters: " + st.message);
    detector_.init(getPrivateNodeHandle(), &tag_params_);
    output_.init(this, tag_params_);
    sync_.reset(
        new message_filters::Synchronizer<Policy>(Policy(queueSize()), gray_sub_, segments_sub_));
    sync_->registerCallback(boost::bind(&QuadDecodePoseNodelet::framesCb, this,
                                        boost::placeholders::_1, boost::placeholders::_2));
    gray_sub_.registerCallback(
        [this](const sensor_msgs::ImageConstPtr&) { countReceived("preprocess/gray"); });
    segments_sub_.registerCallback(
        [this](const SegmentArrayConstPtr&) { countReceived("segmenter/segments"); });
    startLazy();
  }

  bool alwaysSubscribed() const override { return tag_params_.publish_tf; }
  void subscribe() override {
    gray_sub_.subscribe(chainInputNodeHandle(), "preprocess/gray", queueSize());
    segments_sub_.subscribe(chainInputNodeHandle(), "segmenter/segments", queueSize());
    info_sub_ = cameraNodeHandle().subscribe<sensor_msgs::CameraInfo>(
        "camera_info", 2,
        [this](const sensor_msgs::CameraInfoConstPtr& m) { camera_info_.set(m); });
  }
  void unsubscribe() override {
    gray_sub_.unsubscribe();
    segments_sub_.unsubscribe();
    info_sub_.shutdown();
  }

  // Applies a changed configuration (common/reconfigurable_detector.h).
  bool updateDetector() {
    return detector_.update(threads(), [this](const std::string& e) { setConfigError(e); });
  }

  void framesCb(const sensor_msgs::ImageConstPtr& gray_msg,
                const SegmentArrayConstPtr& segments_msg) {
    noteInput("preprocess/gray", bufferOf(*gray_msg));
    noteInput("segmenter/segments", bufferOf(*segments_msg));
    if (!updateDetector()) return dropFrame("no detector (see the configuration error)");
    PixelFormat format;
    ImageView<const uint8_t> gray;
    Status st = imageView(*gray_msg, &format, &gray);
    if (st.ok() && format != PixelFormat::kMono8)
      st = Status::Error(StatusCode::kUnsupportedEncoding,
                         "encoding '" + gray_msg->encoding + "', expected mono8");
    if (!st.ok()) return dropFrame("preprocess/gray: " + st.message);
    st = segmentsFromMsg(*segments_msg, &lists_);
    if (!st.ok()) return dropFrame("segmenter/segments: " + st.message);
    if (segments_msg->width != gray.width || segments_msg->height != gray.height)
      return dropFrame("segmenter/segments are for " + std::to_string(segments_msg->width) + "x" +
                       std::to_string(segments_msg->height) + ", preprocess/gray is " +
                       std::to_string(gray.width) + "x" + std::to_string(gray.height));
    uint64_t overflow = 0, dropped = 0;
    for (const auto& l : lists_) {
      overflow += l.segment_overflow;
      dropped += l.dropped_pixels;
    }
    setSegmentCounters(overflow, dropped);

    CameraIntrinsics storage;
    const CameraIntrinsics* camera =
        output_.camera(camera_info_, gray.width, gray.height, &storage);
    st = detector_->detectFromSegments(lists_, gray, camera, &result_);
    if (!st.ok()) return dropFrame("detector: " + st.message);
    setQuadsDropped(result_.counters.quads.dropped);
    output_.publish(result_, gray_msg->header, gray);
    publishTimings(result_.timings, gray_msg->header);
    frameDone(gray_msg->header);
  }

  message_filters::Subscriber<sensor_msgs::Image> gray_sub_;
  message_filters::Subscriber<SegmentArray> segments_sub_;
  std::unique_ptr<message_filters::Synchronizer<Policy>> sync_;
  ros::Subscriber info_sub_;
  CameraInfoCache camera_info_;
  TagParams tag_params_;
  DetectionOutput output_;

  ReconfigurableDetector<QuadDecodePoseConfig, false> detector_;
  std::array<SegmentList, kNumDirections> lists_;
  DetectionResult result_;
};

}  // namespace ravven_tag

PLUGINLIB_EXPORT_CLASS(ravven_tag::QuadDecodePoseNodelet, nodelet::Nodelet)
