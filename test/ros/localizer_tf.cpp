// rostest localizer_tf (localizer_tf.test): the ravven_tag/Localizer nodelet, stage 9 `localize`
// (docs/design.md "Localize"). A known drone pose, a known camera mount (static tf base_link ->
// camera_optical) and a map of tags in front of the camera; the map corners are projected with
// distortion and 0.3 px Gaussian noise into TagDetectionArray messages. Checked:
//  * the tf map -> base_link and ~pose match the truth within 1 cm / 0.5 degrees;
//  * ~pose's covariance is the camera covariance of the core Localizer carried to base_link
//    (compared with a numerical Jacobian of the frame change, not the nodelet's formula);
//  * ~markers holds the map's tags;
//  * a broken map file gives an ERROR diagnostic with the loader's file:line message, no crash
//    (the manager keeps localizing with the good nodelet afterwards).
//  * without a camera -> base_link tf a WARN says so and nothing is published.
#include <diagnostic_msgs/DiagnosticArray.h>
#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <gtest/gtest.h>
#include <nodelet/NodeletLoad.h>
#include <ros/ros.h>
#include <sensor_msgs/CameraInfo.h>
#include <tf2_msgs/TFMessage.h>
#include <tf2_ros/static_transform_broadcaster.h>
#include <visualization_msgs/MarkerArray.h>

#include <Eigen/Dense>
#include <opencv2/calib3d.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "ros_test_util.h"
#include "ravven_tag/TagDetectionArray.h"
#include "ravven_tag/localizer.h"
#include "ravven_tag/tag_map.h"

namespace {

using ravven_tag::rostest_util::waitFor;

using namespace ravven_tag;
using Mat3 = Eigen::Matrix3d;
using Vec3 = Eigen::Vector3d;
using Mat6 = Eigen::Matrix<double, 6, 6>;

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
constexpr int kWidth = 752;  // MT9V034
constexpr int kHeight = 480;
constexpr double kNoisePx = 0.3;
constexpr double kTagSize = 0.2;

struct Pose {
  Mat3 R = Mat3::Identity();
  Vec3 t = Vec3::Zero();
  Pose operator*(const Pose& o) const { return Pose{R * o.R, R * o.t + t}; }
  Pose inverse() const { return Pose{R.transpose(), -R.transpose() * t}; }
};

Mat3 rotZYX(double yaw, double pitch, double roll) {
  return (Eigen::AngleAxisd(yaw, Vec3::UnitZ()) * Eigen::AngleAxisd(pitch, Vec3::UnitY()) *
          Eigen::AngleAxisd(roll, Vec3::UnitX()))
      .toRotationMatrix();
}
Vec3 so3Log(const Mat3& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}
Mat3 so3Exp(const Vec3& w) {
  const double a = w.norm();
  if (a < 1e-15) return Mat3::Identity();
  return Eigen::AngleAxisd(a, w / a).toRotationMatrix();
}

CameraIntrinsics testCamera() {
  CameraIntrinsics cam;
  cam.fx = 450.0;
  cam.fy = 452.0;
  cam.cx = 377.1;
  cam.cy = 238.4;
  cam.dist = {-0.25, 0.07, 4e-4, -3e-4, 0.0};
  return cam;
}

// The truth. base_link in map (REP-103 body axes: x forward, z up): 1.2 m up, yawed 30 degrees,
// slightly rolled and pitched. The camera is mounted 10 cm ahead of base_link, looking forward and
// 20 degrees down; optical axes: z forward = body x, x right = -body y, y down = -body z.
Pose truthMapBase() { return Pose{rotZYX(30 * kDeg, 3 * kDeg, -4 * kDeg), Vec3(0.3, -0.4, 1.2)}; }
Pose truthBaseCamera() {
  Mat3 optical;
  optical.col(0) = Vec3(0, -1, 0);
  optical.col(1) = Vec3(0, 0, -1);
  optical.col(2) = Vec3(1, 0, 0);
  return Pose{rotZYX(0, 20 * kDeg, 0) * optical, Vec3(0.10, 0.02, -0.05)};
}

// Tags 2.2-3.2 m in front of the camera, each facing it with its own tilt; placed in map through
// the true camera pose, so every one is in view. Ids 10..15 (ids 0..9 are not in the map).
std::vector<std::pair<int, Pose>> mapTags() {
  const Pose map_camera = truthMapBase() * truthBaseCamera();
  std::vector<std::pair<int, Pose>> tags;
  const double xs[3] = {-0.8, 0.0, 0.8};
  const double ys[2] = {-0.45, 0.45};
  int id = 10;
  for (int j = 0; j < 2; ++j) {
    for (int i = 0; i < 3; ++i) {
      // Facing the camera: tag z = -camera z, tag y = -camera y (upright in the image).
      Mat3 facing;
      facing.col(0) = Vec3(1, 0, 0);
      facing.col(1) = Vec3(0, -1, 0);
      facing.col(2) = Vec3(0, 0, -1);
      const Mat3 tilt = rotZYX(0.3 * (i - 1), 0.35 * (j - 0.5), 0.1 * i);
      const Pose camera_tag{facing * tilt, Vec3(xs[i], ys[j], 2.2 + 0.5 * i - 0.3 * j)};
      tags.emplace_back(id++, map_camera * camera_tag);
    }
  }
  return tags;
}

std::string writeFile(const std::string& dir, const std::string& name, const std::string& text) {
  const std::string path = dir + "/" + name;
  std::ofstream f(path);
  f << text;
  return path;
}

// The native map format (docs/tag_map.md), every pose in map.
std::string mapYaml() {
  std::string y = "frame_id: map\ntags:\n";
  char line[512];
  for (const auto& [id, p] : mapTags()) {
    const Eigen::Quaterniond q(p.R);
    std::snprintf(line, sizeof line,
                  "  - {id: %d, size: %.3f, pose: {x: %.9f, y: %.9f, z: %.9f, qw: %.12f, qx: %.12f, "
                  "qy: %.12f, qz: %.12f}}\n",
                  id, kTagSize, p.t.x(), p.t.y(), p.t.z(), q.w(), q.x(), q.y(), q.z());
    y += line;
  }
  return y;
}

// One frame of detections: the map tags' corners (tag_map.h order = TagDetection's order) through
// the distorted camera, with noise, plus one tag the map lacks.
ravven_tag::TagDetectionArrayPtr renderDetections(std::mt19937_64& rng, const ros::Time& stamp) {
  const CameraIntrinsics cam = testCamera();
  const Pose camera_map = (truthMapBase() * truthBaseCamera()).inverse();
  std::normal_distribution<double> noise(0.0, kNoisePx);
  auto msg = boost::make_shared<ravven_tag::TagDetectionArray>();
  msg->header.stamp = stamp;
  msg->header.frame_id = "camera_optical";
  auto tags = mapTags();
  // An unknown id 3 where tag 10 is, shifted: the Localizer must ignore it.
  Pose stray = tags[0].second;
  stray.t += Vec3(0.05, 0.05, 0);
  tags.emplace_back(3, stray);
  for (const auto& [id, map_tag] : tags) {
    std::vector<cv::Point3d> pts;
    for (const auto& c : tagCornersInTagFrame(kTagSize)) {
      const Vec3 Xc = camera_map.R * (map_tag.R * Vec3(c[0], c[1], c[2]) + map_tag.t) + camera_map.t;
      pts.emplace_back(Xc.x(), Xc.y(), Xc.z());
    }
    const cv::Matx33d K(cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1);
    std::vector<cv::Point2d> img;
    cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, cam.dist, img);
    ravven_tag::TagDetection d;
    d.id = {id};
    d.size = {kTagSize};
    d.family = "tag36h11";
    for (size_t k = 0; k < 4; ++k) {
      EXPECT_TRUE(img[k].x > 2 && img[k].x < kWidth - 3 && img[k].y > 2 && img[k].y < kHeight - 3)
          << "tag " << id << " corner " << k << " out of the image: " << img[k];
      d.corners[2 * k] = img[k].x + noise(rng);
      d.corners[2 * k + 1] = img[k].y + noise(rng);
      d.centre[0] += d.corners[2 * k] / 4;
      d.centre[1] += d.corners[2 * k + 1] / 4;
    }
    msg->detections.push_back(d);
  }
  return msg;
}

sensor_msgs::CameraInfo cameraInfo() {
  const CameraIntrinsics c = testCamera();
  sensor_msgs::CameraInfo info;
  info.header.frame_id = "camera_optical";
  info.width = kWidth;
  info.height = kHeight;
  info.distortion_model = "plumb_bob";
  info.D.assign(c.dist.begin(), c.dist.end());
  info.K = {c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1};
  info.P = {c.fx, 0, c.cx, 0, 0, c.fy, c.cy, 0, 0, 0, 1, 0};
  info.R = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  return info;
}

bool loadNodelet(const std::string& name) {
  nodelet::NodeletLoad srv;
  srv.request.name = name;
  srv.request.type = "ravven_tag/Localizer";
  if (!ros::service::waitForService("/manager/load_nodelet", ros::Duration(20))) return false;
  return ros::service::call("/manager/load_nodelet", srv) && srv.response.success;
}

class LocalizerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    char tmpl[] = "/tmp/ravven_localizer_XXXXXX";
    dir_ = mkdtemp(tmpl);
  }
  std::string dir() const { return dir_; }
  static std::string dir_;
};
std::string LocalizerTest::dir_;

TEST_F(LocalizerTest, BrokenMapIsRefusedWithoutCrash) {
  ros::NodeHandle nh;
  std::map<std::string, diagnostic_msgs::DiagnosticStatus> diags;
  ros::Subscriber diag_sub = nh.subscribe<diagnostic_msgs::DiagnosticArray>(
      "/diagnostics", 100, [&](const diagnostic_msgs::DiagnosticArray::ConstPtr& m) {
        for (const auto& s : m->status) diags[s.name.substr(0, s.name.find(':'))] = s;
      });
  const std::string bad = writeFile(dir(), "bad_map.yaml",
                                    "standalone_tags: []\ntags:\n"
                                    "  - {id: 1, size: -0.1, pose: {x: 0, y: 0, z: 0, qw: 1, qx: 0, qy: 0, qz: 0}}\n");
  ros::param::set("/bad/loc/map_file", bad);
  ASSERT_TRUE(loadNodelet("/bad/loc")) << "the manager refused to load a Localizer with a broken map";
  ASSERT_TRUE(waitFor([&] { return diags.count("bad/loc") > 0; }, 15)) << "no diagnostics from /bad/loc";
  const diagnostic_msgs::DiagnosticStatus& s = diags["bad/loc"];
  EXPECT_EQ(s.level, diagnostic_msgs::DiagnosticStatus::ERROR) << s.message;
  EXPECT_NE(s.message.find("bad_map.yaml:3:"), std::string::npos) << s.message;
  EXPECT_NE(s.message.find("size"), std::string::npos) << s.message;

  // Still alive, still refusing: a frame on its topics gives no pose.
  ros::Publisher det_pub = nh.advertise<ravven_tag::TagDetectionArray>("/bad/tag_detections", 10);
  bool got_pose = false;
  ros::Subscriber pose_sub = nh.subscribe<geometry_msgs::PoseWithCovarianceStamped>(
      "/bad/loc/pose", 10, [&](const geometry_msgs::PoseWithCovarianceStamped::ConstPtr&) { got_pose = true; });
  std::mt19937_64 rng(7);
  det_pub.publish(renderDetections(rng, ros::Time::now()));
  waitFor([&] { return got_pose; }, 1.0);
  EXPECT_FALSE(got_pose);
}

TEST_F(LocalizerTest, PublishesBaseLinkInMap) {
  ros::NodeHandle nh;
  // The camera mount, as a robot description would publish it: base_link -> camera_optical.
  tf2_ros::StaticTransformBroadcaster static_tf;
  {
    const Pose bc = truthBaseCamera();
    const Eigen::Quaterniond q(bc.R);
    geometry_msgs::TransformStamped t;
    t.header.stamp = ros::Time::now();
    t.header.frame_id = "base_link";
    t.child_frame_id = "camera_optical";
    t.transform.translation.x = bc.t.x();
    t.transform.translation.y = bc.t.y();
    t.transform.translation.z = bc.t.z();
    t.transform.rotation.w = q.w();
    t.transform.rotation.x = q.x();
    t.transform.rotation.y = q.y();
    t.transform.rotation.z = q.z();
    static_tf.sendTransform(t);
  }
  const std::string map_path = writeFile(dir(), "map.yaml", mapYaml());
  ros::param::set("/loc/map_file", map_path);
  ros::param::set("/loc/corner_sigma_px", kNoisePx);
  ASSERT_TRUE(loadNodelet("/loc"));

  geometry_msgs::PoseWithCovarianceStamped::ConstPtr pose;
  std::vector<geometry_msgs::TransformStamped> tfs;
  visualization_msgs::MarkerArray::ConstPtr markers;
  ros::Subscriber pose_sub = nh.subscribe<geometry_msgs::PoseWithCovarianceStamped>(
      "/loc/pose", 10, [&](const geometry_msgs::PoseWithCovarianceStamped::ConstPtr& m) { pose = m; });
  ros::Subscriber tf_sub = nh.subscribe<tf2_msgs::TFMessage>("/tf", 100, [&](const tf2_msgs::TFMessage::ConstPtr& m) {
    for (const auto& t : m->transforms)
      if (t.child_frame_id == "base_link") tfs.push_back(t);
  });
  ros::Subscriber markers_sub = nh.subscribe<visualization_msgs::MarkerArray>(
      "/loc/markers", 1, [&](const visualization_msgs::MarkerArray::ConstPtr& m) { markers = m; });
  ros::Publisher info_pub = nh.advertise<sensor_msgs::CameraInfo>("/camera_info", 10, true);
  ros::Publisher det_pub = nh.advertise<ravven_tag::TagDetectionArray>("/tag_detections", 10);
  ASSERT_TRUE(waitFor([&] { return det_pub.getNumSubscribers() > 0 && info_pub.getNumSubscribers() > 0; }, 20));
  info_pub.publish(cameraInfo());

  // Frames until poses come (the camera_info and the static tf may arrive after the first).
  std::mt19937_64 rng(42);
  ravven_tag::TagDetectionArrayPtr last;
  for (int i = 0; i < 100 && (!pose || tfs.empty() || i < 10); ++i) {
    last = renderDetections(rng, ros::Time::now());
    const ros::Time stamp = last->header.stamp;
    det_pub.publish(last);
    waitFor([&] { return pose && pose->header.stamp == stamp && !tfs.empty() && tfs.back().header.stamp == stamp; }, 0.5);
  }
  ASSERT_TRUE(pose) << "no ~pose";
  ASSERT_FALSE(tfs.empty()) << "no tf map -> base_link";
  ASSERT_EQ(pose->header.stamp, last->header.stamp);

  const Pose truth = truthMapBase();
  const auto check = [&](const std::string& what, const Vec3& t, const Eigen::Quaterniond& q) {
    const double dpos = (t - truth.t).norm();
    const double dang = so3Log(q.normalized().toRotationMatrix() * truth.R.transpose()).norm();
    std::printf("%s: position error %.2f mm, orientation error %.3f deg\n", what.c_str(), 1e3 * dpos,
                dang / kDeg);
    EXPECT_LT(dpos, 0.01) << what << ": position off by " << dpos << " m";
    EXPECT_LT(dang, 0.5 * kDeg) << what << ": orientation off by " << dang / kDeg << " deg";
  };
  EXPECT_EQ(pose->header.frame_id, "map");
  const auto& pp = pose->pose.pose;
  check("~pose", Vec3(pp.position.x, pp.position.y, pp.position.z),
        Eigen::Quaterniond(pp.orientation.w, pp.orientation.x, pp.orientation.y, pp.orientation.z));
  const geometry_msgs::TransformStamped& tf = tfs.back();
  EXPECT_EQ(tf.header.frame_id, "map");
  const auto& tt = tf.transform;
  check("tf map -> base_link", Vec3(tt.translation.x, tt.translation.y, tt.translation.z),
        Eigen::Quaterniond(tt.rotation.w, tt.rotation.x, tt.rotation.y, tt.rotation.z));

  // The covariance: the core's camera covariance of the same frame, carried to base_link by a
  // numerical Jacobian of T_map_base = T_map_camera * T_camera_base in the core's convention
  // (t' = t + dt, R' = exp([dr]x) R, map axes), must equal the published one.
  TagMap map;
  ASSERT_TRUE(loadTagMap(map_path, &map).ok());
  LocalizerOptions opt;
  opt.corner_sigma_px = kNoisePx;
  std::unique_ptr<Localizer> loc;
  ASSERT_TRUE(Localizer::create(map, opt, &loc).ok());
  std::vector<Detection> dets;
  for (const auto& m : last->detections) {
    Detection d;
    d.id = m.id[0];
    for (size_t k = 0; k < 4; ++k) d.p[k] = {m.corners[2 * k], m.corners[2 * k + 1]};
    dets.push_back(d);
  }
  LocalizerResult r;
  ASSERT_TRUE(loc->localize(dets, testCamera(), NAN, &r).ok());
  EXPECT_EQ(r.tags_used, (std::vector<int>{10, 11, 12, 13, 14, 15}));
  Pose map_camera;
  map_camera.R << r.R[0], r.R[1], r.R[2], r.R[3], r.R[4], r.R[5], r.R[6], r.R[7], r.R[8];
  map_camera.t = Vec3(r.t[0], r.t[1], r.t[2]);
  const Pose camera_base = truthBaseCamera().inverse();
  const Pose base0 = map_camera * camera_base;
  Mat6 J;
  const double h = 1e-6;
  for (int k = 0; k < 6; ++k) {
    Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Zero();
    d(k) = h;
    const Pose cam_p{so3Exp(d.tail<3>()) * map_camera.R, map_camera.t + d.head<3>()};
    const Pose base_p = cam_p * camera_base;
    J.block<3, 1>(0, k) = (base_p.t - base0.t) / h;
    J.block<3, 1>(3, k) = so3Log(base_p.R * base0.R.transpose()) / h;
  }
  Mat6 C_cam, C_pub;
  for (int a = 0; a < 6; ++a)
    for (int b = 0; b < 6; ++b) {
      C_cam(a, b) = r.covariance[static_cast<size_t>(6 * a + b)];
      C_pub(a, b) = pose->pose.covariance[static_cast<size_t>(6 * a + b)];
    }
  const Mat6 C_expected = J * C_cam * J.transpose();
  std::printf("covariance: |published - carried| / |carried| = %.2e, |camera - carried| / |carried| = %.2e\n",
              (C_pub - C_expected).norm() / C_expected.norm(), (C_cam - C_expected).norm() / C_expected.norm());
  EXPECT_LT((C_pub - C_expected).norm(), 0.01 * C_expected.norm())
      << "published:\n" << C_pub << "\nexpected:\n" << C_expected;
  EXPECT_LT((C_pub - C_pub.transpose()).norm(), 1e-12 * C_pub.norm());
  EXPECT_GT(C_pub.ldlt().vectorD().minCoeff(), 0.0) << "covariance not positive definite";
  // The lever arm (11 cm) must matter here, or the test would not tell an adjoint from a copy of
  // the camera covariance: the published one is far closer to the carried than to the original.
  EXPECT_LT((C_pub - C_expected).norm(), 0.1 * (C_cam - C_expected).norm())
      << "camera covariance:\n" << C_cam;

  // The map markers, sent on connection: cube + up strip + id text per tag.
  ASSERT_TRUE(waitFor([&] { return markers != nullptr; }, 5)) << "no ~markers";
  EXPECT_EQ(markers->markers.size(), 3u * 6u);
  int texts = 0;
  for (const auto& m : markers->markers) {
    EXPECT_EQ(m.header.frame_id, "map");
    if (m.type == visualization_msgs::Marker::TEXT_VIEW_FACING) ++texts;
  }
  EXPECT_EQ(texts, 6);
}

// No tf between the detections' frame and base_link, ~assume_camera_is_base false: a WARN that
// says so, and no pose (never a guessed identity).
TEST_F(LocalizerTest, MissingExtrinsicWarnsAndDoesNotGuess) {
  ros::NodeHandle nh;
  std::map<std::string, diagnostic_msgs::DiagnosticStatus> diags;
  ros::Subscriber diag_sub = nh.subscribe<diagnostic_msgs::DiagnosticArray>(
      "/diagnostics", 100, [&](const diagnostic_msgs::DiagnosticArray::ConstPtr& m) {
        for (const auto& s : m->status) diags[s.name.substr(0, s.name.find(':'))] = s;
      });
  ros::param::set("/noext/loc/map_file", writeFile(dir(), "map_noext.yaml", mapYaml()));
  ASSERT_TRUE(loadNodelet("/noext/loc"));
  bool got_pose = false;
  ros::Subscriber pose_sub = nh.subscribe<geometry_msgs::PoseWithCovarianceStamped>(
      "/noext/loc/pose", 10, [&](const geometry_msgs::PoseWithCovarianceStamped::ConstPtr&) { got_pose = true; });
  ros::Publisher info_pub = nh.advertise<sensor_msgs::CameraInfo>("/noext/camera_info", 10, true);
  ros::Publisher det_pub = nh.advertise<ravven_tag::TagDetectionArray>("/noext/tag_detections", 10);
  ASSERT_TRUE(waitFor([&] { return det_pub.getNumSubscribers() > 0 && info_pub.getNumSubscribers() > 0; }, 20));
  info_pub.publish(cameraInfo());
  std::mt19937_64 rng(3);
  const auto warned = [&] {
    const auto it = diags.find("noext/loc");
    return it != diags.end() && it->second.level == diagnostic_msgs::DiagnosticStatus::WARN &&
           it->second.message.find("no tf camera_unmounted -> base_link") != std::string::npos;
  };
  for (int i = 0; i < 40 && !warned(); ++i) {
    auto msg = renderDetections(rng, ros::Time::now());
    msg->header.frame_id = "camera_unmounted";
    det_pub.publish(msg);
    waitFor(warned, 0.25);
  }
  EXPECT_TRUE(warned()) << "last: " << diags["noext/loc"].message;
  EXPECT_NE(diags["noext/loc"].message.find("assume_camera_is_base"), std::string::npos);
  EXPECT_FALSE(got_pose);
}

}  // namespace

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "localizer_tf_test");
  ros::NodeHandle nh;
  return RUN_ALL_TESTS();
}
