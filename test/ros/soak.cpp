// rostest soak (soak.test): the short version of the soak run (common/soak.h, the soak tool).
#include <gtest/gtest.h>
#include <ros/ros.h>

#include "ros_tools/flight_bag.h"
#include "ros_tools/flight_scenario.h"
#include "ros_tools/soak.h"

namespace {

using namespace ravven_tag;

TEST(Soak, ShortRunIsFlatAndRepeatsItself) {
  flight::FlightSpec spec;
  spec.start_s = 4.0;
  spec.seconds = 1.0;
  std::vector<sensor_msgs::ImageConstPtr> frames;
  for (int i = 0; i < 30; ++i) {
    cv::Mat image;
    flight::FrameTruth truth;
    ASSERT_TRUE(flight::renderFrame(spec, i, &image, &truth).ok());
    frames.push_back(flight::imageMsg(image, truth.stamp_s));
  }
  soak::SoakOptions opt;
  opt.frames = 1500;
  opt.report_every = 300;
  opt.fault_every = 37;
  // A short run has not reached the allocator's steady state everywhere: a looser bound than
  // the full run's 2 MB from frame 10,000 on.
  opt.max_rss_growth_mb = 4.0;
  const soak::SoakReport r = soak::runSoak(opt, frames, spec.camera.fx, spec.camera.fy, spec.camera.cx, spec.camera.cy);
  std::printf("%s", soak::formatReport(r).c_str());
  EXPECT_TRUE(r.ok()) << soak::formatReport(r);
  EXPECT_GT(r.bad_messages, 0);
  EXPECT_GT(r.list_faults, 0);
  EXPECT_GT(r.compared, 0);
}

}  // namespace

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "soak_test");
  ros::NodeHandle nh;
  return RUN_ALL_TESTS();
}
