// rostest localize_flight (localize_flight.test): stage 9 `localize` (docs/design.md "Localize") on the
// synthetic flight (common/flight_scenario.h; the test file asks for all 15 s: the 3 s face-on
// hover at 1.2 m, the climb and the smeared pass), rendered into /tmp at test time with its tag
// map (flight_bag.h writeFlightMap), played through each backend's nodelets and the
// ravven_tag/Localizer nodelet (common/localize_bench.h: what is compared and how). Per backend:
//  * position RMS <= 1% of the mean camera-to-detected-tag distance, yaw RMS <= 1 degree;
//  * every frame with map tags localized;
//  * no flip (a > 5 degree jump of the estimate while the truth turns < 1 degree) on the face-on
//    segment;
//  * the mean NEES of the 6-dof pose within [kNeesLo, kNeesHi] (expected 6; see the constants).
// Playback is lockstep and the rendering seeded, so the figures repeat run to run.
#include <unistd.h>

#include <cstdio>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nodelet/loader.h>
#include <ros/ros.h>

#include "ros_tools/flight_bag.h"
#include "ros_tools/localize_bench.h"

namespace {

using namespace ravven_tag;
using namespace ravven_tag::flight;

constexpr double kFaceOnS = 3.0;
constexpr double kMaxPositionPct = 1.0;
constexpr double kMaxYawRmsDeg = 1.0;
// The nominal corner noise of the covariance (blended with the fit's residuals, localizer.h step
// 6). The band is wider than 6 +- 1.96 sqrt(12 / N) since consecutive frames see the same tags and
// their errors correlate.
constexpr double kCornerSigmaPx = 0.18;
constexpr double kNeesLo = 3.0;
constexpr double kNeesHi = 12.0;

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  size_t a = 0;
  while (a <= s.size()) {
    const size_t b = std::min(s.find(',', a), s.size());
    if (b > a) out.push_back(s.substr(a, b - a));
    a = b + 1;
  }
  return out;
}

TEST(LocalizeFlight, ErrorsFlipsAndNeesOnTheFlight) {
  ros::NodeHandle pnh("~");
  FlightSpec spec;
  pnh.param("seconds", spec.seconds, 15.0);
  std::string backends_text;
  pnh.param<std::string>("backends", backends_text, "fused,apriltag3");
  const std::string base = "/tmp/ravven_tag_localize_flight_" + std::to_string(getpid());
  const std::string bag_path = base + ".bag", map_path = base + "_map.yaml";
  ASSERT_TRUE(writeFlightBag(spec, bag_path, true, nullptr).ok());
  ASSERT_TRUE(writeFlightMap(spec, map_path).ok());
  FlightBag bag;
  const Status st = readFlightBag(bag_path, "", true, &bag);
  std::remove(bag_path.c_str());
  ASSERT_TRUE(st.ok()) << st.toString();
  ASSERT_EQ(static_cast<int>(bag.images.size()), frameCount(spec));

  ros::AsyncSpinner spinner(2);
  spinner.start();
  nodelet::Loader loader(false);
  LocalizeBenchOptions opt;
  opt.map_file = map_path;
  opt.corner_sigma_px = kCornerSigmaPx;
  for (const std::string& backend : split(backends_text)) {
    SCOPED_TRACE(backend);
    LocalizeRun run;
    const Status rs = runLocalizeBackend(bag, opt, backend, &loader, &run);
    ASSERT_TRUE(rs.ok()) << rs.toString();
    const LocalizeMetrics m = localizeMetrics(bag, run, kFaceOnS);
    std::printf("[localize_flight] %s: %d frames, %d with map tags, %d with a pose; distance %.3f m; position "
                "rms %.2f mm (%.3f%%), max %.2f mm; yaw rms %.3f deg, roll/pitch rms %.3f deg; flips %d on %d "
                "face-on frames; NEES mean %.2f median %.2f\n",
                backend.c_str(), m.frames, m.frames_with_map_tags, m.frames_with_pose, m.mean_distance_m,
                1e3 * m.position_rms_m, m.position_rms_pct, 1e3 * m.position_max_m, m.yaw_rms_deg, m.tilt_rms_deg,
                m.face_on_flips, m.face_on_frames, m.nees_mean, m.nees_median);
    EXPECT_EQ(m.frames, frameCount(spec));
    EXPECT_EQ(m.frames_with_pose, m.frames_with_map_tags);
    EXPECT_GT(m.face_on_frames, 0);
    EXPECT_LE(m.position_rms_pct, kMaxPositionPct);
    EXPECT_LE(m.yaw_rms_deg, kMaxYawRmsDeg);
    EXPECT_EQ(m.face_on_flips, 0);
    EXPECT_GE(m.nees_mean, kNeesLo);
    EXPECT_LE(m.nees_mean, kNeesHi);
  }
  std::remove(map_path.c_str());
  spinner.stop();
}

}  // namespace

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "localize_flight");
  ros::NodeHandle nh;
  return RUN_ALL_TESTS();
}
