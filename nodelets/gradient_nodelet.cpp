// ravven_tag/Gradient: stage 2 `gradient` (thesis 2.3, 4.3.3, 5.3): central differences and the
// fixed-point CORDIC on the smoothed image. The stage has no run-time options (no cfg).
//   preprocess/smoothed -> gradient/planes (16SC1, 2 planes: magnitude Q13, theta Q13),
//   gradient/debug
#include <boost/make_shared.hpp>
#include <pluginlib/class_list_macros.hpp>

#include "common/debug_images.h"
#include "common/ros_conversions.h"
#include "common/stage_nodelet.h"
#include "ravven_tag/gradient.h"
#include "ravven_tag/stage_names.h"

namespace ravven_tag {

class GradientNodelet : public StageNodelet {
 private:
  void onInit() override {
    initStage("gradient");
    planes_pub_ = advertiseLazy<sensor_msgs::Image>("gradient/planes", 5);
    debug_.init(this, {DebugPicture::kGradient});
    startLazy();
  }

  void subscribe() override {
    smoothed_sub_ = chainInputNodeHandle().subscribe("preprocess/smoothed", queueSize(),
                                              &GradientNodelet::smoothedCb, this);
  }
  void unsubscribe() override { smoothed_sub_.shutdown(); }

  void smoothedCb(const sensor_msgs::ImageConstPtr& msg) {
    noteInput("preprocess/smoothed", bufferOf(*msg));
    ImageView<const int16_t> smoothed;
    Status st = planeView<int16_t>(*msg, 1, 0, &smoothed);
    if (!st.ok()) return dropFrame("preprocess/smoothed: " + st.message);

    std::vector<StageTiming> timings;
    StageClock clock(&timings);
    sensor_msgs::Image::Ptr out =
        pool_.acquire(static_cast<std::size_t>(smoothed.width) * smoothed.height * 2 * sizeof(int16_t));
    allocatePlanes<int16_t>(msg->header, smoothed.width, smoothed.height, 2, out.get());
    ImageView<int16_t> magnitude, theta;
    st = planeView(*out, 2, 0, &magnitude);
    if (st.ok()) st = planeView(*out, 2, 1, &theta);
    // Ix and Iy are not published: empty views (computeGradient skips them).
    if (st.ok())
      st = computeGradient(smoothed, ImageView<int16_t>(), ImageView<int16_t>(), magnitude, theta, threads());
    if (!st.ok()) return dropFrame("gradient: " + st.message);
    clock.stamp(kStageGradient);

    publishShared(planes_pub_, out);
    publishTimings(timings, msg->header);
    if (debug_.anyWanted()) {
      resetFrame(smoothed.width, smoothed.height, &debug_frame_);
      copyPlane(smoothed, &debug_frame_.smoothed_q13);
      copyPlane(ImageView<const int16_t>(magnitude), &debug_frame_.magnitude_q13);
      copyPlane(ImageView<const int16_t>(theta), &debug_frame_.theta_q13);
      debug_.publish(debug_frame_, msg->header);
    }
    frameDone(msg->header);
  }

  ros::Subscriber smoothed_sub_;
  ros::Publisher planes_pub_;
  ImagePool pool_;
  DebugOutputs debug_;
  FrontEndFrame debug_frame_;
};

}  // namespace ravven_tag

PLUGINLIB_EXPORT_CLASS(ravven_tag::GradientNodelet, nodelet::Nodelet)
