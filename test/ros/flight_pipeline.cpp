// rostest flight_pipeline (flight_pipeline.test): a short synthetic flight (common/flight_scenario.h),
// rendered into a bag at test time and read back, through the chain and the fused backends
// started by pipeline.launch. Frame by frame, in lockstep (the next frame only once both
// answered, so neither drops one and the hardware-mode binarize sees the same frame sequence):
//  * chain and fused report identical detections: the same ids, corners exactly equal;
//  * the tf each publishes (camera -> tag_<id>) matches the bag's ground truth, for tags nearer
//    than 3 m: position within 2 cm (tags whose corners are at least 5 px inside the image; a
//    clipped border shifts the corner fit), rotation within 5 degrees each, 0.5 degree on
//    average and 1.5 degrees at the 95th percentile. Why the rotation bound is loose for single
//    tags: the flight starts face-on at 1.2 m, where a 0.16 m tag is ~60 px wide and its tilt is
//    poorly observable (0.3 px of corner error tilts it by ~1-2 degrees; pose.h on the near-face-on
//    ambiguity). Measured on this flight (120 frames, 2 s from 2 s in, both backends, 1728 tf):
//    position mean 0.8 mm, p95 2.6 mm, max 6.6 mm; rotation mean 0.23, p95 0.78, max 3.5 degrees.
//    Everything here is deterministic (seeded rendering, lockstep playback), so the figures
//    repeat run to run; the margins are for changes of the pipeline, not for noise.
// And two pieces of bag_bench and pipeline.launch: the host-stall monitor, and the CpuHold
// nodelet's spinners while it is loaded.
#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nodelet/loader.h>
#include <ros/ros.h>

#include "ros_tools/flight_bag.h"
#include "ros_tools/flight_bench.h"
#include "support/thread_policy.h"

namespace {

using namespace ravven_tag;
using namespace ravven_tag::flight;

constexpr double kNearM = 3.0;
constexpr double kMaxPositionM = 0.02;
constexpr double kMaxRotationDeg = 5.0;
constexpr double kMeanRotationDeg = 0.5;
constexpr double kP95RotationDeg = 1.5;
constexpr double kBorderPx = 5.0;  // corners this far inside the image for the position bound

std::string bagPath() {
  const char* home = std::getenv("ROS_HOME");
  const std::string dir = home && *home ? home : "/tmp";
  return dir + "/ravven_tag_flight_test_" + std::to_string(getpid()) + ".bag";
}

TEST(FlightPipeline, ChainEqualsFusedAndTfMatchesTruth) {
  ros::NodeHandle nh, pnh("~");
  FlightSpec spec;
  pnh.param("start_s", spec.start_s, 2.0);
  pnh.param("seconds", spec.seconds, 2.0);
  const std::string path = bagPath();
  ASSERT_TRUE(writeFlightBag(spec, path, true, nullptr).ok());
  FlightBag bag;
  const Status st = readFlightBag(path, "", true, &bag);
  std::remove(path.c_str());
  ASSERT_TRUE(st.ok()) << st.toString();
  const int frames = static_cast<int>(bag.images.size());
  ASSERT_EQ(frames, frameCount(spec));
  ASSERT_EQ(bag.map_from_tag.size(), flightTags(spec).size());

  ros::AsyncSpinner spinner(2);
  spinner.start();
  FramePublisher pub(nh, "/flight/image", "/flight/camera_info");
  OutputMonitor chain(nh, "/chain", kCameraFrame, "chain/tag_", frames);
  OutputMonitor fused(nh, "/fused", kCameraFrame, "tag_", frames);
  // Both pipelines up: each subscribes to the image and advertises tag_detections.
  const ros::WallTime start = ros::WallTime::now();
  while (ros::ok() && (pub.imageSubscribers() < 2 || chain.detectionPublishers() < 1 ||
                       fused.detectionPublishers() < 1)) {
    ASSERT_LT((ros::WallTime::now() - start).toSec(), 60.0) << "pipelines did not come up";
    ros::WallDuration(0.05).sleep();
  }
  ros::WallDuration(0.5).sleep();  // the chain's inner connections

  int compared = 0, tf_checked = 0, lost = 0;
  for (int f = 0; f < frames && ros::ok(); ++f) {
    const ros::Time stamp = ros::Time::now();
    chain.expect(f, stamp);
    fused.expect(f, stamp);
    ASSERT_TRUE(pub.publish(bag, f, stamp));
    const bool got_chain = chain.waitFor(f, 10.0), got_fused = fused.waitFor(f, 10.0);
    if (!got_chain || !got_fused) {
      // Lost on the way (a queue overflow on a very loaded machine): counted, not compared.
      ++lost;
      continue;
    }
  }
  ros::WallDuration(0.3).sleep();  // the last tf messages
  const std::vector<FrameOutput> co = chain.outputs(), fo = fused.outputs();
  EXPECT_LE(lost, frames / 20) << "too many frames without an answer";

  // tf arrives through its own connection, which may come up a few frames after the first
  // detections: the count check starts at each backend's first frame with tf.
  auto firstTf = [&](const std::vector<FrameOutput>& o) {
    for (int f = 0; f < frames; ++f)
      if (!o[f].tf_camera_from_tag.empty()) return f;
    return frames;
  };
  const int first_tf_chain = firstTf(co), first_tf_fused = firstTf(fo);
  EXPECT_LE(first_tf_chain, 10);
  EXPECT_LE(first_tf_fused, 10);
  std::vector<double> tilted_pos, tilted_rot, all_pos, all_rot;
  for (int f = 0; f < frames; ++f) {
    if (!co[f].detected || !fo[f].detected) continue;
    const auto& a = co[f].detections->detections;
    const auto& b = fo[f].detections->detections;
    ++compared;
    ASSERT_EQ(a.size(), b.size()) << "frame " << f;
    for (size_t k = 0; k < a.size(); ++k) {
      EXPECT_EQ(a[k].id, b[k].id) << "frame " << f << " detection " << k;
      for (int c = 0; c < 8; ++c) {
        EXPECT_EQ(a[k].corners[c], b[k].corners[c]) << "frame " << f << " id " << a[k].id[0];
      }
    }
    // The tf of both against the ground truth.
    for (const FrameOutput* o : {&co[f], &fo[f]}) {
      if (f >= (o == &co[f] ? first_tf_chain : first_tf_fused)) {
        EXPECT_EQ(o->tf_camera_from_tag.size(), o->detections->detections.size()) << "frame " << f;
      }
      for (const auto& kv : o->tf_camera_from_tag) {
        PoseError e;
        ASSERT_TRUE(poseError(bag, f, kv.first, kv.second, &e)) << "frame " << f << " tag " << kv.first;
        if (e.distance_m >= kNearM) continue;
        double border = 1e9;
        for (const TagDetection& d : o->detections->detections) {
          if (d.id.size() != 1 || d.id[0] != kv.first) continue;
          for (int c = 0; c < 4; ++c) {
            border = std::min({border, d.corners[2 * c], d.corners[2 * c + 1],
                               bag.images[f]->width - 1.0 - d.corners[2 * c],
                               bag.images[f]->height - 1.0 - d.corners[2 * c + 1]});
          }
        }
        ++tf_checked;
        if (border >= kBorderPx) {
          EXPECT_LT(e.position_m, kMaxPositionM) << "frame " << f << " tag " << kv.first;
        }
        EXPECT_LT(e.rotation_deg, kMaxRotationDeg) << "frame " << f << " tag " << kv.first;
        all_rot.push_back(e.rotation_deg);
        all_pos.push_back(e.position_m);
        // Past the face-on hover and the start of the climb (the tags tilted by > ~5 degrees).
        if (spec.start_s + f / spec.rate_hz > 3.5) {
          tilted_pos.push_back(e.position_m);
          tilted_rot.push_back(e.rotation_deg);
        }
      }
    }
  }
  std::printf("[flight_pipeline] %d frames compared, %d lost, %d tf checked: position mean %.2f mm p95 %.2f mm, "
              "rotation mean %.3f deg p95 %.3f deg max %.3f deg; tilted part: mean %.2f mm, %.3f deg\n",
              compared, lost, tf_checked, 1e3 * mean(all_pos), 1e3 * percentile(all_pos, 95), mean(all_rot),
              percentile(all_rot, 95), percentile(all_rot, 100), 1e3 * mean(tilted_pos), mean(tilted_rot));
  EXPECT_LT(mean(all_rot), kMeanRotationDeg);
  EXPECT_LT(percentile(all_rot, 95), kP95RotationDeg);
  EXPECT_GE(compared, frames - frames / 20);
  EXPECT_GT(tf_checked, 5 * compared);  // several tags a frame
  if (!tilted_pos.empty()) {
    EXPECT_LT(mean(tilted_pos), 0.01);
    EXPECT_LT(mean(tilted_rot), 0.5);
  }
  spinner.stop();
}

// bag_bench's host-stall figures: a frame is hit when its latency interval [sent, sent + latency]
// meets a stall's [from, to]; frames that never arrived are not.
TEST(HostStalls, FramesHitByOverlap) {
  std::vector<FrameOutput> out(5);
  const double t0 = 1000.0;
  for (int k = 0; k < 5; ++k) {
    out[k].published = true;
    out[k].detected = k != 3;
    out[k].sent = ros::Time(t0 + 0.1 * k);
    out[k].detection_latency_s = 0.004;
  }
  using Stall = HostStallMonitor::Stall;
  const std::vector<Stall> stalls = {
      {ros::WallTime(t0 + 0.002), ros::WallTime(t0 + 0.003)},  // inside frame 0
      {ros::WallTime(t0 + 0.095), ros::WallTime(t0 + 0.101)},  // over frame 1's start
      {ros::WallTime(t0 + 0.205), ros::WallTime(t0 + 0.206)},  // after frame 2 ended
      {ros::WallTime(t0 + 0.301), ros::WallTime(t0 + 0.302)},  // frame 3 never arrived
  };
  const std::vector<bool> hit = framesHitByStalls(out, stalls);
  ASSERT_EQ(hit.size(), 5u);
  EXPECT_TRUE(hit[0]);
  EXPECT_TRUE(hit[1]);
  EXPECT_FALSE(hit[2]);
  EXPECT_FALSE(hit[3]);
  EXPECT_FALSE(hit[4]);
  EXPECT_NEAR(stalls[1].ms(), 6.0, 1e-6);
}

// The monitor wakes on every CPU and stops cleanly; without SCHED_FIFO (no root, no CAP_SYS_NICE)
// start() fails with a reason and runs nothing.
TEST(HostStalls, MonitorStartsAndStops) {
  HostStallMonitor m;
  std::string error;
  if (!m.start(1, 1.0, 1.0, &error)) {
    EXPECT_FALSE(error.empty());
    EXPECT_FALSE(m.running());
    GTEST_SKIP() << "SCHED_FIFO refused here: " << error;
  }
  EXPECT_TRUE(m.running());
  usleep(100000);
  const std::vector<HostStallMonitor::Stall> stalls = m.stop();
  EXPECT_FALSE(m.running());
  EXPECT_GT(m.wakeups(), 20);  // 100 ms at 1 ms on each CPU, however late
  EXPECT_GE(m.cpuSeconds(), 0.0);
  for (std::size_t i = 1; i < stalls.size(); ++i) EXPECT_LE(stalls[i - 1].from, stalls[i].from);
  for (const HostStallMonitor::Stall& st : stalls) EXPECT_GT(st.ms(), 1.0);
}

// The ravven_tag/CpuHold nodelet, loaded as pipeline.launch hold_cpus:=true loads it, puts one
// SCHED_IDLE spinner on each CPU of the process while it is loaded and takes them away on unload.
TEST(CpuHoldNodelet, HoldsEveryCpuWhileLoaded) {
  cpu_set_t allowed;
  CPU_ZERO(&allowed);
  ASSERT_EQ(sched_getaffinity(0, sizeof(allowed), &allowed), 0);
  const int cpus = CPU_COUNT(&allowed);
  const int before = testing_support::threadsWithPolicy(SCHED_IDLE);
  ASSERT_GE(before, 0);
  nodelet::Loader loader(false);
  ros::NodeHandle("~cpu_hold_test").setParam("pm_qos", false);
  ASSERT_TRUE(loader.load(ros::this_node::getName() + "/cpu_hold_test", "ravven_tag/CpuHold", {}, {}));
  EXPECT_EQ(testing_support::threadsWithPolicy(SCHED_IDLE) - before, cpus);
  ASSERT_TRUE(loader.unload(ros::this_node::getName() + "/cpu_hold_test"));
  EXPECT_EQ(testing_support::threadsWithPolicy(SCHED_IDLE), before);
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "flight_pipeline_test");
  return RUN_ALL_TESTS();
}
