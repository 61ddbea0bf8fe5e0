// ravven_tag/KirschBinarize: stages 3 `kirsch` and 4 `binarize` (thesis 4.3.4.1, 4.3.4.2, 5.4.1,
// 5.4.2) through KirschBinarizeStages (front_end.h), the order of work FrontEnd::process runs:
// Kirsch on the gray image, this frame's statistics, thresholds from this frame's or the previous
// frame's statistics (the mode), then the hysteresis binarization gated by the gradient's
// magnitude and theta. The stages object holds the previous frame's statistics.
//   preprocess/gray + gradient/planes (exact time) -> binarize/planes (mono8, 4 planes N NW W SW),
//   kirsch/debug, binarize/debug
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
#include "ravven_tag/KirschBinarizeConfig.h"
#include "ravven_tag/front_end.h"
#include "ravven_tag/stage_names.h"

namespace ravven_tag {

class KirschBinarizeNodelet : public StageNodelet {
 private:
  using Policy = message_filters::sync_policies::ExactTime<sensor_msgs::Image, sensor_msgs::Image>;

  void onInit() override {
    initStage("kirsch_binarize");
    reconfigure_.reset(new ReconfigureServer(config_mutex_, getPrivateNodeHandle()));
    reconfigure_->setCallback([this](KirschBinarizeConfig& c, uint32_t) { config_ = c; });
    planes_pub_ = advertiseLazy<sensor_msgs::Image>("binarize/planes", 5);
    debug_.init(this, {DebugPicture::kKirsch, DebugPicture::kBinarize});
    sync_.reset(
        new message_filters::Synchronizer<Policy>(Policy(queueSize()), gray_sub_, gradient_sub_));
    sync_->registerCallback(boost::bind(&KirschBinarizeNodelet::framesCb, this,
                                        boost::placeholders::_1, boost::placeholders::_2));
    gray_sub_.registerCallback(
        [this](const sensor_msgs::ImageConstPtr&) { countReceived("preprocess/gray"); });
    gradient_sub_.registerCallback(
        [this](const sensor_msgs::ImageConstPtr&) { countReceived("gradient/planes"); });
    startLazy();
  }

  void subscribe() override {
    gray_sub_.subscribe(chainInputNodeHandle(), "preprocess/gray", queueSize());
    gradient_sub_.subscribe(chainInputNodeHandle(), "gradient/planes", queueSize());
  }
  void unsubscribe() override {
    gray_sub_.unsubscribe();
    gradient_sub_.unsubscribe();
  }

  void framesCb(const sensor_msgs::ImageConstPtr& gray_msg,
                const sensor_msgs::ImageConstPtr& gradient_msg) {
    noteInput("preprocess/gray", bufferOf(*gray_msg));
    noteInput("gradient/planes", bufferOf(*gradient_msg));
    KirschBinarizeConfig config;
    {
      std::lock_guard<boost::recursive_mutex> lock(config_mutex_);
      config = config_;
    }
    const BinarizeOptions options = binarizeFromConfig(config);
    Status st = checkBinarizeOptions(options);
    if (!st.ok()) {
      setConfigError("reconfigure: " + st.message);
      return dropFrame(st.message);
    }
    setConfigError("");

    PixelFormat format;
    ImageView<const uint8_t> gray;
    st = imageView(*gray_msg, &format, &gray);
    if (st.ok() && format != PixelFormat::kMono8)
      st = Status::Error(StatusCode::kUnsupportedEncoding,
                         "encoding '" + gray_msg->encoding + "', expected mono8");
    if (!st.ok()) return dropFrame("preprocess/gray: " + st.message);
    ImageView<const int16_t> magnitude, theta;
    st = planeView<int16_t>(*gradient_msg, 2, 0, &magnitude);
    if (st.ok()) st = planeView<int16_t>(*gradient_msg, 2, 1, &theta);
    if (!st.ok()) return dropFrame("gradient/planes: " + st.message);
    if (magnitude.width != gray.width || magnitude.height != gray.height)
      return dropFrame("gradient/planes are " + std::to_string(magnitude.width) + "x" +
                       std::to_string(magnitude.height) + ", preprocess/gray " +
                       std::to_string(gray.width) + "x" + std::to_string(gray.height));

    std::vector<StageTiming> timings;
    StageClock clock(&timings);
    // The Kirsch planes are kept only while a debug topic shows them; otherwise only their sums
    // are taken here and binarize computes each row again as it needs it (KirschBinarizeStages,
    // front_end.h: the order of work of FrontEnd::process, in two steps).
    const bool keep_kirsch = debug_.anyWanted();
    const KirschOptions kirsch_options = kirschFromConfig(config);
    std::array<ImageView<uint16_t>, kNumDirections> kirsch;
    if (keep_kirsch) {
      for (int d = 0; d < kNumDirections; ++d) {
        kirsch_[d].resize(gray.width, gray.height);
        kirsch[d] = kirsch_[d].view();
      }
    }
    st = stages_.runKirsch(gray, kirsch_options, threads(), keep_kirsch ? &kirsch : nullptr);
    if (!st.ok()) return dropFrame("kirsch: " + st.message);
    clock.stamp(kStageKirsch);

    sensor_msgs::Image::Ptr out =
        pool_.acquire(static_cast<std::size_t>(gray.width) * gray.height * kNumDirections);
    allocatePlanes<uint8_t>(gray_msg->header, gray.width, gray.height, kNumDirections, out.get());
    std::array<ImageView<uint8_t>, kNumDirections> bw;
    for (int d = 0; d < kNumDirections && st.ok(); ++d)
      st = planeView(*out, kNumDirections, d, &bw[d]);
    if (st.ok()) st = stages_.runBinarize(gray, kirsch_options, magnitude, theta, options, bw, threads());
    if (!st.ok()) return dropFrame("binarize: " + st.message);
    clock.stamp(kStageBinarize);

    publishShared(planes_pub_, out);
    publishTimings(timings, gray_msg->header);
    if (keep_kirsch) {
      resetFrame(gray.width, gray.height, &debug_frame_);
      copyPlane(gray, &debug_frame_.gray);
      copyPlane(magnitude, &debug_frame_.magnitude_q13);
      copyPlane(theta, &debug_frame_.theta_q13);
      for (int d = 0; d < kNumDirections; ++d) {
        copyPlane(kirsch_[d].cview(), &debug_frame_.kirsch[d]);
        copyPlane(ImageView<const uint8_t>(bw[d]), &debug_frame_.binary[d]);
      }
      debug_frame_.statistics = stages_.statistics();
      debug_frame_.thresholds_from = stages_.thresholdsFrom();
      debug_.publish(debug_frame_, gray_msg->header);
    }
    frameDone(gray_msg->header);
  }

  using ReconfigureServer = dynamic_reconfigure::Server<KirschBinarizeConfig>;
  boost::recursive_mutex config_mutex_;
  KirschBinarizeConfig config_ = KirschBinarizeConfig::__getDefault__();
  std::unique_ptr<ReconfigureServer> reconfigure_;
  message_filters::Subscriber<sensor_msgs::Image> gray_sub_, gradient_sub_;
  std::unique_ptr<message_filters::Synchronizer<Policy>> sync_;
  ros::Publisher planes_pub_;
  ImagePool pool_;
  DebugOutputs debug_;
  FrontEndFrame debug_frame_;

  std::array<Image<uint16_t>, kNumDirections> kirsch_;
  KirschBinarizeStages stages_;  // and with it the previous frame's statistics
};

}  // namespace ravven_tag

PLUGINLIB_EXPORT_CLASS(ravven_tag::KirschBinarizeNodelet, nodelet::Nodelet)
