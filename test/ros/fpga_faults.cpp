// rostest fpga_faults (fpga_faults.test): what FpgaFrontend does with a damaged or stalled
// stream from the emulated device (fpga_emulator's ~fault commands):
//   bit flips in a segment list    -> the frame fails its check word: dropped, counted
//   a truncated segment list       -> rejected (missing end record / check), counted
//   a stall                        -> an ERROR diagnostic at the deadline (the nodelet's measured
//                                     detection delay within 100 ms of ~stall_timeout), the CPU
//                                     front end takes over from `image` (detections continue),
//                                     and the FPGA source takes back over when frames resume.
#include <cstdlib>
#include <map>
#include <string>
#include <vector>

#include <diagnostic_msgs/DiagnosticArray.h>
#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <ros/ros.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <std_msgs/String.h>

#include "ros_test_util.h"
#include "ravven_tag/SegmentArray.h"
#include "ravven_tag/TagDetectionArray.h"
#include "ravven_tag/sim/scene.h"

namespace {

using ravven_tag::rostest_util::waitFor;
using ravven_tag::rostest_util::diagnosticValue;

using ravven_tag::SegmentArray;
using ravven_tag::TagDetectionArray;

constexpr double kStallTimeout = 0.3;  // fpga_faults.test

class FpgaFaultsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(ravven_tag::sim::renderScene(ravven_tag::sim::defaultDemoScene(), &scene_).ok());
    image_pub_ = nh_.advertise<sensor_msgs::Image>("/camera/image", 5);
    info_pub_ = nh_.advertise<sensor_msgs::CameraInfo>("/camera/camera_info", 5, true);
    fault_pub_ = nh_.advertise<std_msgs::String>("/fpga/fpga_emulator/fault", 5, true);
    detections_sub_ = nh_.subscribe<TagDetectionArray>(
        "/fpga/tag_detections", 100, [this](const TagDetectionArray::ConstPtr& m) { detections_[m->header.stamp] = m; });
    diag_sub_ = nh_.subscribe<diagnostic_msgs::DiagnosticArray>(
        "/diagnostics", 100, [this](const diagnostic_msgs::DiagnosticArray::ConstPtr& m) {
          for (const auto& s : m->status) {
            if (s.name.find("fpga device") == std::string::npos) continue;
            device_ = s;
            ++device_reports_;
            if (s.level == diagnostic_msgs::DiagnosticStatus::ERROR && first_error_wall_.isZero())
              first_error_wall_ = ros::WallTime::now();
          }
        });
    const ravven_tag::sim::CameraModel cam = ravven_tag::sim::defaultDemoScene().camera;
    sensor_msgs::CameraInfo info;
    info.header.frame_id = "camera";
    info.width = cam.width;
    info.height = cam.height;
    info.distortion_model = "plumb_bob";
    info.D.assign(5, 0.0);
    info.K = {cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1};
    info_pub_.publish(info);
  }

  ros::Time publishFrame() {
    sensor_msgs::Image img;
    img.header.stamp = ros::Time::now();
    img.header.frame_id = "camera";
    img.width = scene_.image.cols;
    img.height = scene_.image.rows;
    img.encoding = "mono8";
    img.step = img.width;
    img.data.assign(scene_.image.data, scene_.image.data + img.step * img.height);
    image_pub_.publish(img);
    return img.header.stamp;
  }

  // Publishes frames at ~20 Hz until done() or the timeout.
  template <typename F>
  bool streamUntil(F done, double timeout_s) {
    const ros::WallTime end = ros::WallTime::now() + ros::WallDuration(timeout_s);
    while (ros::ok() && ros::WallTime::now() < end) {
      publishFrame();
      if (waitFor(done, 0.05)) return true;
    }
    return done();
  }

  void fault(const std::string& f) {
    std_msgs::String m;
    m.data = f;
    fault_pub_.publish(m);
    waitFor([] { return false; }, 0.2);  // the emulator receives it before the next frames
  }

  long counter(const std::string& key) { return std::atol(diagnosticValue(device_, key).c_str()); }
  std::string frameCounters() {
    return "corrupt frames " + std::to_string(counter("corrupt frames")) + ", overwritten " +
           std::to_string(counter("overwritten frames"));
  }

  // Injects `f` into the next frame and streams until `key` has grown, up to `tries` times. Why
  // more than once: the fault is one frame's, and a frame the nodelet does not read before the
  // device's ring overwrites it (a loaded machine) is counted as overwritten, not as corrupt.
  // That a corrupt list is always caught is test_emulated_device's (every seed).
  bool faultUntilCounted(const std::string& f, const std::string& key, int tries = 5) {
    const long before = counter(key);
    for (int i = 0; i < tries; ++i) {
      fault(f);
      if (streamUntil([&] { return counter(key) >= before + 1; }, 4)) return true;
    }
    return false;
  }

  // Non-empty detection arrays with a stamp after t.
  int detectionsAfter(const ros::Time& t) {
    int n = 0;
    for (const auto& d : detections_)
      if (d.first > t && !d.second->detections.empty()) ++n;
    return n;
  }

  ros::NodeHandle nh_;
  ravven_tag::sim::RenderedScene scene_;
  ros::Publisher image_pub_, info_pub_, fault_pub_;
  ros::Subscriber detections_sub_, diag_sub_;
  std::map<ros::Time, TagDetectionArray::ConstPtr> detections_;
  diagnostic_msgs::DiagnosticStatus device_;
  int device_reports_ = 0;
  ros::WallTime first_error_wall_;
};

TEST_F(FpgaFaultsTest, FlipsTruncationStallAndFailover) {
  ASSERT_TRUE(waitFor([&] { return detections_sub_.getNumPublishers() > 0 && image_pub_.getNumSubscribers() > 0; }, 60));
  // Streaming, with detections from the FPGA source.
  ASSERT_TRUE(streamUntil([&] { return detectionsAfter(ros::Time()) >= 3 && diagnosticValue(device_, "state") == "fpga"; }, 60))
      << "state '" << diagnosticValue(device_, "state") << "', " << detections_.size() << " detection arrays";

  // Bit flips in the payload of one list: the check word fails, the frame is dropped and counted.
  ASSERT_TRUE(faultUntilCounted("flip 3", "corrupt frames"))
      << frameCounters();
  // Any bit, check words included.
  ASSERT_TRUE(faultUntilCounted("flip_any 1", "corrupt frames"))
      << frameCounters();
  // A list cut short (the rest idle): rejected.
  ASSERT_TRUE(faultUntilCounted("truncate 40", "corrupt frames"))
      << frameCounters();
  EXPECT_EQ(diagnosticValue(device_, "state"), "fpga");
  // Detections go on after the faults.
  const ros::Time after_faults = ros::Time::now();
  ASSERT_TRUE(streamUntil([&] { return detectionsAfter(after_faults) >= 3; }, 20));

  // Stall: the emulator swallows frames while the camera goes on.
  const long stalls0 = counter("stalls");
  first_error_wall_ = ros::WallTime();
  fault("stall 1");
  const ros::Time stalled_at = ros::Time::now();
  ASSERT_TRUE(streamUntil([&] { return counter("stalls") >= stalls0 + 1 && !first_error_wall_.isZero(); }, 20));
  EXPECT_EQ(device_.level, diagnostic_msgs::DiagnosticStatus::ERROR) << device_.message;
  EXPECT_EQ(diagnosticValue(device_, "state"), "failover");
  // The nodelet's own measure: time from the last frame to the report, within 100 ms of the deadline.
  const double delay = std::atof(diagnosticValue(device_, "stall detected after (s)").c_str());
  EXPECT_GE(delay, kStallTimeout);
  EXPECT_LE(delay, kStallTimeout + 0.1);
  // Failover: the CPU front end on /camera/image keeps the detections coming.
  ASSERT_TRUE(streamUntil([&] { return detectionsAfter(stalled_at + ros::Duration(kStallTimeout + 0.2)) >= 5; }, 20))
      << "detections during the stall: " << detectionsAfter(stalled_at);
  ASSERT_TRUE(streamUntil([&] { return counter("failover frames") >= 5; }, 10));

  // Frames resume: the FPGA source takes over again.
  fault("stall 0");
  ASSERT_TRUE(streamUntil([&] { return diagnosticValue(device_, "state") == "fpga"; }, 20)) << diagnosticValue(device_, "state");
  EXPECT_NE(device_.level, diagnostic_msgs::DiagnosticStatus::ERROR) << device_.message;
  const long failover_frames = counter("failover frames");
  const long decoded = counter("frames decoded");
  const ros::Time resumed = ros::Time::now();
  ASSERT_TRUE(streamUntil([&] { return detectionsAfter(resumed) >= 5 && counter("frames decoded") >= decoded + 5; }, 20));
  EXPECT_EQ(counter("failover frames"), failover_frames) << "the CPU front end stopped";
}

}  // namespace

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "rostest_fpga_faults");
  ros::NodeHandle nh;
  return RUN_ALL_TESTS();
}
