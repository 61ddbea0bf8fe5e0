// ravven_tag/Segmenter: stage 5 `segmenter` (thesis 2.4, 4.3.4.3, 5.4.3, Fig. 7.2): the
// single-pass connected-component segmenter once per Kirsch direction, as FrontEnd::process.
//   binarize/planes + gradient/planes (exact time) -> segmenter/segments (SegmentArray,
//   header = the image's), segmenter/debug
#include <dynamic_reconfigure/server.h>
#include <message_filters/subscriber.h>
#include <message_filters/sync_policies/exact_time.h>
#include <message_filters/synchronizer.h>

#include <boost/bind/bind.hpp>
#include <boost/make_shared.hpp>
#include <pluginlib/class_list_macros.hpp>

#include "common/config_options.h"
#include "common/debug_images.h"
#include "common/ros_conversions.h"
#include "common/stage_nodelet.h"
#include "ravven_tag/SegmenterConfig.h"
#include "ravven_tag/stage_names.h"

namespace ravven_tag {

class SegmenterNodelet : public StageNodelet {
 private:
  using Policy = message_filters::sync_policies::ExactTime<sensor_msgs::Image, sensor_msgs::Image>;

  void onInit() override {
    initStage("segmenter");
    reconfigure_.reset(new ReconfigureServer(config_mutex_, getPrivateNodeHandle()));
    reconfigure_->setCallback([this](SegmenterConfig& c, uint32_t) { config_ = c; });
    segments_pub_ = advertiseLazy<SegmentArray>("segmenter/segments", 5);
    debug_.init(this, {DebugPicture::kSegmenter});
    sync_.reset(
        new message_filters::Synchronizer<Policy>(Policy(queueSize()), binary_sub_, gradient_sub_));
    sync_->registerCallback(boost::bind(&SegmenterNodelet::framesCb, this, boost::placeholders::_1,
                                        boost::placeholders::_2));
    binary_sub_.registerCallback(
        [this](const sensor_msgs::ImageConstPtr&) { countReceived("binarize/planes"); });
    gradient_sub_.registerCallback(
        [this](const sensor_msgs::ImageConstPtr&) { countReceived("gradient/planes"); });
    startLazy();
  }

  void subscribe() override {
    binary_sub_.subscribe(chainInputNodeHandle(), "binarize/planes", queueSize());
    gradient_sub_.subscribe(chainInputNodeHandle(), "gradient/planes", queueSize());
  }
  void unsubscribe() override {
    binary_sub_.unsubscribe();
    gradient_sub_.unsubscribe();
  }

  void framesCb(const sensor_msgs::ImageConstPtr& binary_msg,
                const sensor_msgs::ImageConstPtr& gradient_msg) {
    noteInput("binarize/planes", bufferOf(*binary_msg));
    noteInput("gradient/planes", bufferOf(*gradient_msg));
    SegmenterConfig config;
    {
      std::lock_guard<boost::recursive_mutex> lock(config_mutex_);
      config = config_;
    }
    const SegmenterOptions options = segmenterFromConfig(config);
    Status st = checkSegmenterOptions(options);
    if (!st.ok()) {
      setConfigError("reconfigure: " + st.message);
      return dropFrame(st.message);
    }
    setConfigError("");

    std::array<ImageView<const uint8_t>, kNumDirections> bw;
    for (int d = 0; d < kNumDirections && st.ok(); ++d)
      st = planeView<uint8_t>(*binary_msg, kNumDirections, d, &bw[d]);
    if (!st.ok()) return dropFrame("binarize/planes: " + st.message);
    ImageView<const int16_t> theta;
    st = planeView<int16_t>(*gradient_msg, 2, 1, &theta);
    if (!st.ok()) return dropFrame("gradient/planes: " + st.message);
    if (theta.width != bw[0].width || theta.height != bw[0].height)
      return dropFrame("gradient/planes and binarize/planes differ in size");

    std::vector<StageTiming> timings;
    StageClock clock(&timings);
    uint64_t overflow = 0, dropped = 0;
    st = segmentDirections(&segmenters_, bw, theta, options, threads(), &lists_);
    if (!st.ok()) return dropFrame("segmenter: " + st.message);
    for (int d = 0; d < kNumDirections; ++d) {
      overflow += lists_[d].segment_overflow;
      dropped += lists_[d].dropped_pixels;
    }
    clock.stamp(kStageSegmenter);
    setSegmentCounters(overflow, dropped);

    SegmentArray::Ptr out = boost::make_shared<SegmentArray>();
    out->header = binary_msg->header;
    segmentsToMsg(lists_, theta.width, theta.height, out.get());
    publishShared(segments_pub_, out);
    publishTimings(timings, binary_msg->header);
    if (debug_.anyWanted()) {
      resetFrame(theta.width, theta.height, &debug_frame_);
      copyPlane(theta, &debug_frame_.theta_q13);
      debug_frame_.segments = lists_;
      debug_.publish(debug_frame_, binary_msg->header);
    }
    frameDone(binary_msg->header);
  }

  using ReconfigureServer = dynamic_reconfigure::Server<SegmenterConfig>;
  boost::recursive_mutex config_mutex_;
  SegmenterConfig config_ = SegmenterConfig::__getDefault__();
  std::unique_ptr<ReconfigureServer> reconfigure_;
  message_filters::Subscriber<sensor_msgs::Image> binary_sub_, gradient_sub_;
  std::unique_ptr<message_filters::Synchronizer<Policy>> sync_;
  ros::Publisher segments_pub_;
  DebugOutputs debug_;
  FrontEndFrame debug_frame_;

  std::array<Segmenter, kNumDirections> segmenters_;  // one per direction: directions run on several threads
  std::array<SegmentList, kNumDirections> lists_;
};

}  // namespace ravven_tag

PLUGINLIB_EXPORT_CLASS(ravven_tag::SegmenterNodelet, nodelet::Nodelet)
