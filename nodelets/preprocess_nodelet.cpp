// ravven_tag/Preprocess: stage 1 `preprocess` (thesis 4.3.1, 4.3.2, 5.1, 5.2): grayscale and the
// normalized Gaussian, as FrontEnd::process runs them (src/front_end.cpp).
//   image -> preprocess/gray (mono8), preprocess/smoothed (16SC1, 1 plane, Q13), preprocess/debug
#include <dynamic_reconfigure/server.h>

#include <boost/make_shared.hpp>
#include <pluginlib/class_list_macros.hpp>

#include "common/config_options.h"
#include "common/debug_images.h"
#include "common/ros_conversions.h"
#include "common/stage_nodelet.h"
#include "ravven_tag/parallel.h"
#include "ravven_tag/PreprocessConfig.h"
#include "ravven_tag/stage_names.h"

namespace ravven_tag {

class PreprocessNodelet : public StageNodelet {
 private:
  void onInit() override {
    initStage("preprocess");
    reconfigure_.reset(new ReconfigureServer(config_mutex_, getPrivateNodeHandle()));
    reconfigure_->setCallback([this](PreprocessConfig& c, uint32_t) { config_ = c; });
    gray_pub_ = advertiseLazy<sensor_msgs::Image>("preprocess/gray", 5);
    smoothed_pub_ = advertiseLazy<sensor_msgs::Image>("preprocess/smoothed", 5);
    debug_.init(this, {DebugPicture::kPreprocess});
    startLazy();
  }

  void subscribe() override {
    image_sub_ = cameraNodeHandle().subscribe("image", queueSize(), &PreprocessNodelet::imageCb, this);
  }
  void unsubscribe() override { image_sub_.shutdown(); }

  void imageCb(const sensor_msgs::ImageConstPtr& msg) {
    // The inline chain's stages 2..5 run inside this callback's publish calls: one warm scope for
    // the whole frame, so that the helper threads of every stage's bands stay awake between the
    // stages (parallel.h). It cost the chain 1.18x the fused nodelet's CPU while the pool ran two
    // spinning workers; with one (af41412) 1.02-1.04x (bag_bench, 3 runs).
    const WarmHelpers warm(threads());
    noteInput("image", bufferOf(*msg));
    PreprocessConfig config;
    {
      std::lock_guard<boost::recursive_mutex> lock(config_mutex_);
      config = config_;
    }
    const PreprocessOptions options = preprocessFromConfig(config);
    PixelFormat format;
    ImageView<const uint8_t> in;
    Status st = imageView(*msg, &format, &in);
    if (!st.ok()) return dropFrame("image: " + st.message);

    std::vector<StageTiming> timings;
    StageClock clock(&timings);
    // mono8 without row padding is already the gray plane: forward the same message, no copy.
    sensor_msgs::ImageConstPtr gray_msg;
    ImageView<const uint8_t> gray;
    if (format == PixelFormat::kMono8 && msg->step == msg->width) {
      gray_msg = msg;
      gray = in;
    } else {
      sensor_msgs::Image::Ptr out = gray_pool_.acquire(static_cast<std::size_t>(in.width) * in.height);
      allocatePlanes<uint8_t>(msg->header, in.width, in.height, 1, out.get());
      ImageView<uint8_t> g;
      st = planeView(*out, 1, 0, &g);
      if (st.ok()) st = toGray(in, format, options.gray_mode, g);
      if (!st.ok()) return dropFrame("preprocess: " + st.message);
      gray_msg = out;
      gray = g;
    }
    sensor_msgs::Image::Ptr smoothed =
        smoothed_pool_.acquire(static_cast<std::size_t>(in.width) * in.height * sizeof(int16_t));
    allocatePlanes<int16_t>(msg->header, in.width, in.height, 1, smoothed.get());
    ImageView<int16_t> s;
    st = planeView(*smoothed, 1, 0, &s);
    if (st.ok()) st = gaussianSmooth(gray, s, threads());
    if (!st.ok()) return dropFrame("preprocess: " + st.message);
    clock.stamp(kStagePreprocess);

    publishShared(gray_pub_, gray_msg);
    publishShared(smoothed_pub_, smoothed);
    publishTimings(timings, msg->header);
    if (debug_.anyWanted()) {
      resetFrame(in.width, in.height, &debug_frame_);
      copyPlane(gray, &debug_frame_.gray);
      copyPlane(ImageView<const int16_t>(s), &debug_frame_.smoothed_q13);
      debug_.publish(debug_frame_, msg->header);
    }
    frameDone(msg->header);
  }

  using ReconfigureServer = dynamic_reconfigure::Server<PreprocessConfig>;
  boost::recursive_mutex config_mutex_;
  PreprocessConfig config_ = PreprocessConfig::__getDefault__();
  std::unique_ptr<ReconfigureServer> reconfigure_;
  ros::Subscriber image_sub_;
  ros::Publisher gray_pub_, smoothed_pub_;
  ImagePool gray_pool_, smoothed_pool_;
  DebugOutputs debug_;
  FrontEndFrame debug_frame_;
};

}  // namespace ravven_tag

PLUGINLIB_EXPORT_CLASS(ravven_tag::PreprocessNodelet, nodelet::Nodelet)
