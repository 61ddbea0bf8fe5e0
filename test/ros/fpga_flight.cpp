// rostest fpga_flight (fpga_flight.test): on the flight bag, the fpga backend (emulated device)
// gives the CPU chain's detections, frame for frame (issue 5). The fpga answer to frame N comes
// when frame N+1 has been written (its segment list rides in frame N+1), so the test waits for
// the chain's frame N and the fpga's frame N-1 before it sends frame N+1, and sends one more
// frame at the end to flush the last list.
#include <unistd.h>

#include <cstdio>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <ros/ros.h>

#include "ros_tools/flight_bag.h"
#include "ros_tools/flight_bench.h"
#include "ravven_tag/TagDetectionArray.h"

namespace {

using namespace ravven_tag;
using namespace ravven_tag::flight;

TEST(FpgaFlight, FpgaEqualsChainFrameForFrame) {
  ros::NodeHandle nh, pnh("~");
  FlightSpec spec;
  pnh.param("start_s", spec.start_s, 2.0);
  pnh.param("seconds", spec.seconds, 1.5);
  const std::string path = "/tmp/ravven_tag_fpga_flight_" + std::to_string(getpid()) + ".bag";
  ASSERT_TRUE(writeFlightBag(spec, path, true, nullptr).ok());
  FlightBag bag;
  const Status st = readFlightBag(path, "", true, &bag);
  std::remove(path.c_str());
  ASSERT_TRUE(st.ok()) << st.toString();
  const int frames = static_cast<int>(bag.images.size());
  ASSERT_GT(frames, 10);

  ros::AsyncSpinner spinner(2);
  spinner.start();
  FramePublisher pub(nh, "/flight/image", "/flight/camera_info");
  OutputMonitor chain(nh, "/chain", "camera", "chain/tag_", frames + 1);
  OutputMonitor fpga(nh, "/fpga", "camera", "fpga/tag_", frames + 1);
  // The chain's Preprocess and the emulator subscribe to the image; both publish detections.
  const ros::WallTime start = ros::WallTime::now();
  while (ros::ok() && (pub.imageSubscribers() < 2 || chain.detectionPublishers() < 1 ||
                       fpga.detectionPublishers() < 1)) {
    ASSERT_LT((ros::WallTime::now() - start).toSec(), 60.0) << "pipelines did not come up";
    ros::WallDuration(0.05).sleep();
  }
  ros::WallDuration(1.0).sleep();  // inner connections; FpgaFrontend has opened the device
  // Warm-up: the first frames after the device file appears do not reach the back end (the
  // device is reset, the configuration is latched, the first list has no frame before it), so
  // frames of the first image are sent until the fpga side answers; only then the flight.
  int warm_answers = 0;
  ros::Subscriber warm = nh.subscribe<ravven_tag::TagDetectionArray>(
      "/fpga/tag_detections", 10, [&](const ravven_tag::TagDetectionArray::ConstPtr&) { ++warm_answers; });
  for (int i = 0; i < 200 && warm_answers == 0 && ros::ok(); ++i) {
    ASSERT_TRUE(pub.publish(bag, 0, ros::Time::now()));
    ros::WallDuration(0.1).sleep();
  }
  ASSERT_GT(warm_answers, 0) << "the fpga backend never answered";
  warm.shutdown();
  ros::WallDuration(0.5).sleep();

  int lost = 0;
  for (int f = 0; f <= frames && ros::ok(); ++f) {
    const ros::Time stamp = ros::Time::now();
    const int image = f < frames ? f : frames - 1;  // the flush frame repeats the last image
    chain.expect(f, stamp);
    fpga.expect(f, stamp);
    ASSERT_TRUE(pub.publish(bag, image, stamp));
    const bool got_chain = chain.waitFor(f, 5.0);
    const bool got_fpga = f == 0 || fpga.waitFor(f - 1, 5.0);
    if (!got_chain || !got_fpga) {
      ++lost;
      std::printf("[fpga_flight] frame %d: %s\n", f, !got_chain ? "no chain answer" : "no fpga answer for the frame before");
    }
  }
  const std::vector<FrameOutput> co = chain.outputs(), fo = fpga.outputs();
  EXPECT_LE(lost, frames / 10) << "too many frames without an answer";
  int compared = 0, detections = 0;
  for (int f = 0; f < frames; ++f) {
    if (!co[f].detected || !fo[f].detected) continue;
    const auto& a = co[f].detections->detections;
    const auto& b = fo[f].detections->detections;
    ++compared;
    ASSERT_EQ(a.size(), b.size()) << "frame " << f;
    for (std::size_t k = 0; k < a.size(); ++k) {
      EXPECT_EQ(a[k].id, b[k].id) << "frame " << f << " detection " << k;
      for (int c = 0; c < 8; ++c) EXPECT_EQ(a[k].corners[c], b[k].corners[c]) << "frame " << f;
      EXPECT_EQ(a[k].pose.pose.pose.position.x, b[k].pose.pose.pose.position.x) << "frame " << f;
    }
    detections += static_cast<int>(a.size());
  }
  std::printf("[fpga_flight] %d frames, %d compared, %d detections identical, %d lost\n", frames, compared,
              detections, lost);
  EXPECT_GE(compared, frames - frames / 10);
  EXPECT_GT(detections, 5 * compared);
  spinner.stop();
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "fpga_flight_test");
  return RUN_ALL_TESTS();
}
