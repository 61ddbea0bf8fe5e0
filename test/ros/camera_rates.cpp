// rostest camera_rates (camera_rates.test): the fused, chain and fpga backends of pipeline.launch,
// with their default parameters, answer every frame of a camera at 1 Hz, at 120 Hz (nearly every
// frame: a loaded test machine may drop a few at the input queues) and at an irregular rate, in
// that order in one run (the rate changes in flight). A backend answers a frame with a
// tag_detections message of its stamp that holds the scene's tags. The fpga backend answers frame
// N when frame N+1 arrives, so each phase is followed by the next one's first frame (and the last
// by a few more) before it is counted.
#include <map>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <ros/ros.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>

#include <opencv2/core.hpp>

#include "ros_test_util.h"
#include "ravven_tag/TagDetectionArray.h"
#include "ravven_tag/sim/scene.h"

namespace {

using ravven_tag::TagDetectionArray;
using ravven_tag::rostest_util::waitFor;

const char* const kBackends[] = {"fused", "chain", "fpga"};

class CameraRatesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    // Two frames of 320x240 with two tags each (small: three backends and the emulator share
    // the test machine at 120 Hz).
    for (int f = 0; f < 2; ++f) {
      ravven_tag::sim::SceneSpec spec;
      spec.camera.width = 320;
      spec.camera.height = 240;
      spec.camera.fx = spec.camera.fy = 300;
      spec.camera.cx = 160;
      spec.camera.cy = 120;
      spec.noise_sigma = 1.5;
      spec.seed = 11 + f;
      for (int i = 0; i < 2; ++i) {
        ravven_tag::sim::TagPlacement t;
        t.id = 1 + i + 2 * f;
        t.size_m = 0.16;
        t.rvec = ravven_tag::sim::rvecFromRollPitchYaw(0.1 * i, 0.2 * f, 0.0);
        t.tvec = cv::Vec3d(i == 0 ? -0.17 : 0.17, 0.02 * f, 0.75);
        spec.tags.push_back(t);
      }
      ravven_tag::sim::RenderedScene scene;
      ASSERT_TRUE(ravven_tag::sim::renderScene(spec, &scene).ok());
      frames_.push_back(scene.image.clone());
      camera_ = spec.camera;
    }
    image_pub_ = nh_.advertise<sensor_msgs::Image>("/camera/image", 200);
    info_pub_ = nh_.advertise<sensor_msgs::CameraInfo>("/camera/camera_info", 200);
    for (const char* b : kBackends) {
      const std::string name = b;
      subs_.push_back(nh_.subscribe<TagDetectionArray>(
          "/" + name + "/tag_detections", 500,
          [this, name](const TagDetectionArray::ConstPtr& m) { answers_[name][m->header.stamp] = m->detections.size(); }));
    }
    stamp_ = ros::Time::now();
  }

  ros::Time publishFrame() {
    stamp_ += ros::Duration(0.001);
    const cv::Mat& f = frames_[sent_++ % frames_.size()];
    sensor_msgs::CameraInfo info;
    info.header.stamp = stamp_;
    info.header.frame_id = "camera";
    info.width = f.cols;
    info.height = f.rows;
    info.distortion_model = "plumb_bob";
    info.D.assign(5, 0.0);
    info.K = {camera_.fx, 0, camera_.cx, 0, camera_.fy, camera_.cy, 0, 0, 1};
    info_pub_.publish(info);
    sensor_msgs::Image img;
    img.header = info.header;
    img.width = f.cols;
    img.height = f.rows;
    img.encoding = "mono8";
    img.step = img.width;
    img.data.assign(f.data, f.data + img.step * img.height);
    image_pub_.publish(img);
    return stamp_;
  }

  // Frames at the given intervals (s); returns their stamps.
  std::vector<ros::Time> play(const std::vector<double>& intervals) {
    std::vector<ros::Time> stamps;
    ros::WallTime next = ros::WallTime::now();
    for (double dt : intervals) {
      stamps.push_back(publishFrame());
      next += ros::WallDuration(dt);
      while (ros::WallTime::now() < next) {
        ros::spinOnce();
        const ros::WallDuration left = next - ros::WallTime::now();
        if (left > ros::WallDuration(0.0005)) ros::WallDuration(std::min(left.toSec(), 0.002)).sleep();
      }
    }
    return stamps;
  }

  // Frames of `stamps` that `backend` answered with both tags.
  int answered(const std::string& backend, const std::vector<ros::Time>& stamps) {
    int n = 0;
    for (const ros::Time& s : stamps) {
      const auto it = answers_[backend].find(s);
      if (it != answers_[backend].end() && it->second >= 2) ++n;
    }
    return n;
  }

  ros::NodeHandle nh_;
  ros::Publisher image_pub_, info_pub_;
  std::vector<ros::Subscriber> subs_;
  std::vector<cv::Mat> frames_;
  ravven_tag::sim::CameraModel camera_;
  ros::Time stamp_;
  int sent_ = 0;
  std::map<std::string, std::map<ros::Time, std::size_t>> answers_;
};

TEST_F(CameraRatesTest, EveryBackendServesSlowFastAndIrregularRates) {
  // Every backend connected and answering (the emulator's device file appears first).
  ASSERT_TRUE(waitFor([&] { return image_pub_.getNumSubscribers() >= 3; }, 120)) << "fused, chain, emulator";
  bool all = false;
  for (int k = 0; k < 600 && !all; ++k) {
    const std::vector<ros::Time> s = play({0.1});
    waitFor([] { return false; }, 0.05);
    all = true;
    for (const char* b : kBackends) all = all && !answers_[b].empty();
  }
  ASSERT_TRUE(all) << "fused " << answers_["fused"].size() << ", chain " << answers_["chain"].size() << ", fpga "
                   << answers_["fpga"].size();

  const std::vector<ros::Time> slow = play(std::vector<double>(4, 1.0));  // 1 Hz
  const std::vector<ros::Time> fast = play(std::vector<double>(240, 1.0 / 120));  // 120 Hz, 2 s
  // Irregular: from 8 ms to 1.2 s between frames, in no order.
  const std::vector<double> gaps = {0.008, 0.4, 0.03, 1.2, 0.008, 0.008, 0.25, 0.6, 0.016, 0.9, 0.05, 0.1, 0.7, 0.02};
  const std::vector<ros::Time> irregular = play(gaps);
  play(std::vector<double>(5, 0.05));  // the fpga backend answers the last frame with the next one
  waitFor([&] { return answered("fpga", irregular) == static_cast<int>(irregular.size()); }, 10);
  waitFor([] { return false; }, 1.0);

  for (const char* b : kBackends) {
    SCOPED_TRACE(b);
    EXPECT_EQ(answered(b, slow), static_cast<int>(slow.size())) << "1 Hz";
    EXPECT_GE(answered(b, fast), static_cast<int>(fast.size() * 0.9)) << "120 Hz";
    EXPECT_EQ(answered(b, irregular), static_cast<int>(irregular.size())) << "irregular";
    std::printf("[camera_rates] %s: 1 Hz %d/%zu, 120 Hz %d/%zu, irregular %d/%zu\n", b, answered(b, slow), slow.size(),
                answered(b, fast), fast.size(), answered(b, irregular), irregular.size());
  }
}

}  // namespace

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "camera_rates_test");
  ros::NodeHandle nh;
  return RUN_ALL_TESTS();
}
