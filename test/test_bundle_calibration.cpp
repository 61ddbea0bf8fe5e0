// Tests of the bundle calibration of stage 9 `localize` (include/ravven_tag/bundle_calibration.h):
// a synthetic, not quite planar bundle seen from many frames (corners projected with distortion
// and 0.3 px noise) recovered within 2 mm and 0.5 degrees, the apriltag_ros YAML round trip
// through the tag map loader, a corrupted observation, a given master, and bad input.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include <Eigen/Dense>
#include <opencv2/calib3d.hpp>

#include "ravven_tag/bundle_calibration.h"
#include "ravven_tag/tag_map.h"

namespace ravven_tag {
namespace {

using Mat3 = Eigen::Matrix3d;
using Vec3 = Eigen::Vector3d;

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
constexpr int kWidth = 752;
constexpr int kHeight = 480;
constexpr double kNoisePx = 0.3;

struct Pose {
  Mat3 R = Mat3::Identity();
  Vec3 t = Vec3::Zero();
};

Pose compose(const Pose& a, const Pose& b) { return Pose{a.R * b.R, a.R * b.t + a.t}; }
Pose inverse(const Pose& a) { return Pose{a.R.transpose(), -(a.R.transpose() * a.t)}; }

Mat3 toEigen(const std::array<double, 9>& R) {
  Mat3 m;
  m << R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8];
  return m;
}
Pose fromTransform(const RigidTransform& T) { return Pose{toEigen(T.R), Vec3(T.t[0], T.t[1], T.t[2])}; }
double angle(const Mat3& a, const Mat3& b) { return Eigen::AngleAxisd(a * b.transpose()).angle(); }
Mat3 rot(double a, const Vec3& axis) { return Eigen::AngleAxisd(a, axis.normalized()).toRotationMatrix(); }

CameraIntrinsics testCamera() {
  CameraIntrinsics cam;
  cam.fx = 450.0;
  cam.fy = 452.0;
  cam.cx = 377.1;
  cam.cy = 238.4;
  cam.dist = {-0.25, 0.07, 4e-4, -3e-4, 0.0};
  return cam;
}

struct TrueTag {
  int id;
  double size;
  Pose T_world_tag;
};

// A 0.7 m x 0.5 m board in the world, six tags, not quite planar: one raised 2 cm, one tilted
// 20 degrees, one turned 30 degrees in its plane, one bigger. The lowest id is not the board's
// centre, so the layout is not trivially the board's.
std::vector<TrueTag> trueBundle() {
  Pose board;
  board.R = rot(0.3, Vec3(0.2, 1, 0.1)) * rot(kPi, Vec3::UnitX());  // faces roughly -z of the world
  board.t = Vec3(0.2, -0.1, 0.3);
  struct Local {
    int id;
    double size;
    Vec3 t;
    Mat3 R;
  };
  const std::vector<Local> local = {
      {3, 0.10, {-0.25, 0.15, 0.0}, Mat3::Identity()},
      {4, 0.10, {0.0, 0.17, 0.0}, rot(30 * kDeg, Vec3::UnitZ())},
      {5, 0.10, {0.25, 0.15, 0.02}, Mat3::Identity()},
      {8, 0.15, {-0.22, -0.12, 0.0}, Mat3::Identity()},
      {9, 0.10, {0.03, -0.15, 0.0}, rot(20 * kDeg, Vec3::UnitX())},
      {12, 0.10, {0.27, -0.14, -0.01}, rot(-5 * kDeg, Vec3(0, 1, 0))},
  };
  std::vector<TrueTag> out;
  for (const Local& l : local) out.push_back({l.id, l.size, compose(board, Pose{l.R, l.t})});
  return out;
}

// Frames from cameras 0.8-2 m from the board's centre, up to 50 degrees off its normal, any roll.
std::vector<std::vector<Detection>> renderFrames(const std::vector<TrueTag>& tags, int n, std::mt19937_64& rng) {
  const CameraIntrinsics cam = testCamera();
  const cv::Matx33d K(cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> noise(0.0, kNoisePx);
  Vec3 centre = Vec3::Zero();
  for (const TrueTag& t : tags) centre += t.T_world_tag.t / static_cast<double>(tags.size());
  const Vec3 normal = tags[0].T_world_tag.R.col(2);  // out of the faces
  std::vector<std::vector<Detection>> frames;
  while (static_cast<int>(frames.size()) < n) {
    const double dist = 1.4 + 0.6 * u(rng);
    const Vec3 axis = normal.cross(Vec3(u(rng), u(rng), u(rng))).normalized();
    const Vec3 dir = rot(50 * kDeg * std::fabs(u(rng)), axis) * normal;
    Pose cam_pose;
    cam_pose.t = centre + dist * dir;
    const Vec3 z = (centre + 0.05 * Vec3(u(rng), u(rng), u(rng)) - cam_pose.t).normalized();
    Vec3 x = z.cross(Vec3(0.3, 0.2, 1)).normalized();
    cam_pose.R.col(0) = x;
    cam_pose.R.col(1) = z.cross(x);
    cam_pose.R.col(2) = z;
    cam_pose.R = cam_pose.R * rot(kPi * u(rng), Vec3::UnitZ());
    std::vector<Detection> dets;
    for (const TrueTag& t : tags) {
      const Vec3 to_cam = cam_pose.t - t.T_world_tag.t;
      if (t.T_world_tag.R.col(2).dot(to_cam) < 0.3 * to_cam.norm()) continue;
      std::vector<cv::Point3d> pts;
      for (const auto& c : tagCornersInTagFrame(t.size)) {
        const Vec3 Xw = t.T_world_tag.R * Vec3(c[0], c[1], c[2]) + t.T_world_tag.t;
        const Vec3 Xc = cam_pose.R.transpose() * (Xw - cam_pose.t);
        pts.emplace_back(Xc.x(), Xc.y(), Xc.z());
      }
      std::vector<cv::Point2d> img;
      cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, cam.dist, img);
      bool inside = true;
      for (const cv::Point2d& p : img) inside &= p.x > 2 && p.y > 2 && p.x < kWidth - 3 && p.y < kHeight - 3;
      if (!inside) continue;
      Detection d;
      d.family = "tag36h11";
      d.id = t.id;
      for (size_t k = 0; k < 4; ++k) d.p[k] = {img[k].x + noise(rng), img[k].y + noise(rng)};
      dets.push_back(d);
    }
    if (dets.size() >= 2) frames.push_back(dets);
  }
  return frames;
}

BundleCalibrationOptions optionsFor(const std::vector<TrueTag>& tags) {
  BundleCalibrationOptions opt;
  for (const TrueTag& t : tags) opt.tag_sizes[t.id] = t.size;
  opt.corner_sigma_px = kNoisePx;
  return opt;
}

// Worst position and rotation error of the layout against the truth, relative to `master`.
void layoutError(const std::vector<TrueTag>& truth, const BundleCalibrationResult& res, int master, double* worst_m,
                 double* worst_rad) {
  Pose T_w_master;
  for (const TrueTag& t : truth) {
    if (t.id == master) T_w_master = t.T_world_tag;
  }
  *worst_m = 0;
  *worst_rad = 0;
  for (const TrueTag& t : truth) {
    const Pose expected = compose(inverse(T_w_master), t.T_world_tag);
    const BundleTag* got = nullptr;
    for (const BundleTag& b : res.tags) {
      if (b.id == t.id) got = &b;
    }
    ASSERT_NE(got, nullptr) << "tag " << t.id;
    const Pose est = fromTransform(got->T_master_tag);
    *worst_m = std::max(*worst_m, (est.t - expected.t).norm());
    *worst_rad = std::max(*worst_rad, angle(est.R, expected.R));
  }
}

TEST(BundleCalibration, RecoversASyntheticLayout) {
  const std::vector<TrueTag> truth = trueBundle();
  std::mt19937_64 rng(42);
  const auto frames = renderFrames(truth, 40, rng);
  BundleCalibrationResult res;
  const Status st = calibrateBundle(frames, testCamera(), optionsFor(truth), &res);
  ASSERT_TRUE(st.ok()) << st.toString();
  EXPECT_EQ(res.master_id, 3);
  ASSERT_EQ(res.tags.size(), truth.size());
  EXPECT_EQ(res.frames_used.size(), frames.size());
  EXPECT_EQ(res.observations_rejected, 0);
  double worst_m = 0, worst_rad = 0;
  layoutError(truth, res, 3, &worst_m, &worst_rad);
  double worst_sigma_mm = 0;
  for (const BundleTag& b : res.tags) {
    if (b.id == 3) continue;
    worst_sigma_mm = std::max(worst_sigma_mm, 1e3 * std::sqrt(std::max({b.covariance[0], b.covariance[7], b.covariance[14]})));
  }
  std::printf("[ bundle ] %zu frames, %d observations, RMS %.3f px, %d iterations: worst tag error %.3f mm, "
              "%.4f deg (largest 1-sigma from the covariance %.3f mm)\n",
              res.frames_used.size(), res.observations_used, res.rms_residual_px, res.iterations, 1e3 * worst_m,
              worst_rad / kDeg, worst_sigma_mm);
  EXPECT_LE(worst_m, 0.002);
  EXPECT_LE(worst_rad, 0.5 * kDeg);
  EXPECT_LT(res.rms_residual_px, 1.5 * kNoisePx);
  // The master is the identity.
  const Pose master = fromTransform(res.tags[0].T_master_tag);
  EXPECT_EQ(res.tags[0].id, 3);
  EXPECT_LT(angle(master.R, Mat3::Identity()), 1e-12);
  EXPECT_LT(master.t.norm(), 1e-12);
}

TEST(BundleCalibration, YamlRoundTripThroughTheTagMapLoader) {
  const std::vector<TrueTag> truth = trueBundle();
  std::mt19937_64 rng(7);
  const auto frames = renderFrames(truth, 30, rng);
  BundleCalibrationResult res;
  ASSERT_TRUE(calibrateBundle(frames, testCamera(), optionsFor(truth), &res).ok());
  const std::string yaml = bundleLayoutYaml("board 'A'", res);
  TagMap map;
  const Status st = parseTagMap(yaml, "calibrated.yaml", &map);
  ASSERT_TRUE(st.ok()) << st.toString() << "\n" << yaml;
  ASSERT_EQ(map.bundles.size(), 1u);
  EXPECT_EQ(map.bundles[0].name, "board 'A'");
  ASSERT_EQ(map.tags.size(), res.tags.size());
  for (const BundleTag& b : res.tags) {
    const MapTag* t = map.find(b.id);
    ASSERT_NE(t, nullptr);
    EXPECT_DOUBLE_EQ(t->size, b.size);
    const Pose a = fromTransform(t->T_map_tag), e = fromTransform(b.T_master_tag);
    EXPECT_LT((a.t - e.t).norm(), 1e-6);
    EXPECT_LT(angle(a.R, e.R), 1e-7);
  }
  // apriltag_ros asserts `size` is a double: it must be written with a decimal point.
  EXPECT_NE(yaml.find("size: 0.150000000"), std::string::npos) << yaml;
}

TEST(BundleCalibration, GivenMasterAndACorruptedObservation) {
  const std::vector<TrueTag> truth = trueBundle();
  std::mt19937_64 rng(99);
  auto frames = renderFrames(truth, 40, rng);
  // One observation 10 px off (a corner refined onto the wrong edge, a tag that slipped), and a
  // tag without a size (not part of the bundle: ignored).
  frames[5][0].p[2].x += 10.0;
  frames[5][0].p[3].y -= 6.0;
  Detection other = frames[6][0];
  other.id = 77;
  frames[6].push_back(other);
  BundleCalibrationOptions opt = optionsFor(truth);
  opt.master_id = 9;
  BundleCalibrationResult res;
  const Status st = calibrateBundle(frames, testCamera(), opt, &res);
  ASSERT_TRUE(st.ok()) << st.toString();
  EXPECT_EQ(res.master_id, 9);
  EXPECT_EQ(res.observations_rejected, 1);
  ASSERT_EQ(res.tags.size(), truth.size());
  double worst_m = 0, worst_rad = 0;
  layoutError(truth, res, 9, &worst_m, &worst_rad);
  std::printf("[ bundle ] master 9, one corrupted observation rejected: worst %.3f mm, %.4f deg\n", 1e3 * worst_m,
              worst_rad / kDeg);
  EXPECT_LE(worst_m, 0.002);
  EXPECT_LE(worst_rad, 0.5 * kDeg);
}

TEST(BundleCalibration, BadInputIsAnErrorNeverACrash) {
  const std::vector<TrueTag> truth = trueBundle();
  std::mt19937_64 rng(1);
  const auto frames = renderFrames(truth, 10, rng);
  const CameraIntrinsics cam = testCamera();
  BundleCalibrationResult res;
  res.master_id = -7;
  const BundleCalibrationOptions good = optionsFor(truth);
  EXPECT_FALSE(calibrateBundle(frames, cam, good, nullptr).ok());
  EXPECT_FALSE(calibrateBundle({}, cam, good, &res).ok());
  // One tag a frame only.
  std::vector<std::vector<Detection>> singles;
  for (const auto& f : frames) singles.push_back({f[0]});
  EXPECT_FALSE(calibrateBundle(singles, cam, good, &res).ok());
  // No sizes known.
  EXPECT_FALSE(calibrateBundle(frames, cam, BundleCalibrationOptions(), &res).ok());
  // A master that is never seen.
  BundleCalibrationOptions opt = good;
  opt.master_id = 1234;
  Status st = calibrateBundle(frames, cam, opt, &res);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message.find("1234"), std::string::npos) << st.message;
  // Bad options and intrinsics.
  opt = good;
  opt.tag_sizes[3] = -1;
  EXPECT_FALSE(calibrateBundle(frames, cam, opt, &res).ok());
  opt = good;
  opt.max_iterations = 0;
  EXPECT_FALSE(calibrateBundle(frames, cam, opt, &res).ok());
  CameraIntrinsics bad_cam = cam;
  bad_cam.cx = std::nan("");
  EXPECT_FALSE(calibrateBundle(frames, bad_cam, good, &res).ok());
  // Two groups of tags that no frame connects.
  std::vector<std::vector<Detection>> split;
  for (const auto& f : frames) {
    std::vector<Detection> a, b;
    for (const Detection& d : f) (d.id < 8 ? a : b).push_back(d);
    if (a.size() >= 2) split.push_back(a);
    if (b.size() >= 2) split.push_back(b);
  }
  st = calibrateBundle(split, cam, good, &res);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message.find("chain"), std::string::npos) << st.message;
  // Garbage corners everywhere.
  auto garbage = frames;
  for (auto& f : garbage) {
    for (Detection& d : f) {
      for (auto& p : d.p) p = {std::nan(""), 0.0};
    }
  }
  EXPECT_FALSE(calibrateBundle(garbage, cam, good, &res).ok());
  EXPECT_EQ(res.master_id, -7);  // untouched by every failure
}

}  // namespace
}  // namespace ravven_tag
