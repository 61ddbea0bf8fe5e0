// Tests of stage 8 `pose` (include/ravven_tag/pose.h, docs/design.md "Pose"): exact poses from
// noise-free projections (with and without strong distortion), covariance consistency (NEES)
// under corner noise, rendered scenes, the ViSP photo's published poses, the ambiguity, the
// helpers and bad input.
//
// ViSP files (../shared/peer-data/visp-apriltag), as worked out in VispPhotoGroundTruth:
//  * ground_truth_detection.txt: per tag AprilTag 3's det->p[0..3] in its order (ours), each
//    line `v u` = (y, x), pixel centres at +0.5 (AprilTag 3's convention; ours = file - 0.5).
//  * ground_truth_pose.txt: `t theta_u` of the tag in the camera frame, computed from those
//    corners unshifted with the given intrinsics, tag frame = ours turned 180 degrees about x
//    (x right, y up, z out of the tag: R_file = R_ours * diag(1, -1, -1), t the same).
//  * Our IPPE pose from the file's corners is within 0.28 mm and 0.16 degrees of every one of
//    the 12 (0.27 mm, 0.06 degrees with the LM refinement).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <apriltag/apriltag.h>
#include <apriltag/common/image_u8.h>
#include <apriltag/common/zarray.h>
#include <apriltag/tag36h11.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>

#include "ravven_tag/pose.h"
#include "ravven_tag/sim/scene.h"

namespace ravven_tag {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

using Mat3 = Eigen::Matrix3d;
using Vec3 = Eigen::Vector3d;

Mat3 toEigen(const std::array<double, 9>& R) {
  Mat3 m;
  m << R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8];
  return m;
}

Vec3 toEigen(const std::array<double, 3>& t) { return Vec3(t[0], t[1], t[2]); }

// Rotation vector of R (the matrix logarithm), through Eigen's angle-axis.
Vec3 so3Log(const Mat3& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

double rotationAngle(const Mat3& a, const Mat3& b) { return so3Log(a * b.transpose()).norm(); }

Mat3 rotX(double a) { return Eigen::AngleAxisd(a, Vec3::UnitX()).toRotationMatrix(); }
Mat3 rotZ(double a) { return Eigen::AngleAxisd(a, Vec3::UnitZ()).toRotationMatrix(); }

struct TruePose {
  Mat3 R = Mat3::Identity();
  Vec3 t = Vec3(0, 0, 1);
  double size = 0.16;
};

// 640x480, fx != fy on purpose; optionally OpenCV plumb-bob distortion with a strong barrel term.
CameraIntrinsics testCamera(bool distorted) {
  CameraIntrinsics cam;
  cam.fx = 600.0;
  cam.fy = 605.0;
  cam.cx = 321.3;
  cam.cy = 238.7;
  if (distorted) cam.dist = {-0.3, 0.1, 1e-3, -5e-4, 0.0};
  return cam;
}
constexpr int kWidth = 640;
constexpr int kHeight = 480;

// Corners of the tag in Detection's order (pose.h's picture), projected with distortion.
std::array<cv::Point2d, 4> projectTag(const TruePose& p, const CameraIntrinsics& cam) {
  const double h = 0.5 * p.size;
  const Vec3 obj[4] = {{-h, h, 0}, {h, h, 0}, {h, -h, 0}, {-h, -h, 0}};
  std::vector<cv::Point3d> cam_pts;
  for (const Vec3& o : obj) {
    const Vec3 x = p.R * o + p.t;
    cam_pts.emplace_back(x.x(), x.y(), x.z());
  }
  const cv::Matx33d K(cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1);
  std::vector<cv::Point2d> img;
  cv::projectPoints(cam_pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, cam.dist, img);
  return {img[0], img[1], img[2], img[3]};
}

Detection detectionFrom(const std::array<cv::Point2d, 4>& c) {
  Detection d;
  d.family = "tag36h11";
  d.id = 0;
  for (size_t i = 0; i < 4; ++i) d.p[i] = {c[i].x, c[i].y};
  return d;
}

// A random pose as the brief asks: distance 0.3 .. 5 m along a ray into the field of view, size
// 0.05 .. 0.5 m, tilt 0 .. 70 degrees from facing the camera (tag normal against the line of
// sight) about a random axis in the tag plane, any roll; resampled
// until all four corners are in front of the camera and inside the image.
TruePose samplePose(std::mt19937_64& rng, const CameraIntrinsics& cam, double min_tilt_deg = 0.0,
                    double max_tilt_deg = 70.0) {
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  for (;;) {
    TruePose p;
    const double dist = 0.3 + 4.7 * u01(rng);
    p.size = 0.05 + 0.45 * u01(rng);
    const double tilt = (min_tilt_deg + (max_tilt_deg - min_tilt_deg) * u01(rng)) * kDeg;
    const double phi = 2 * kPi * u01(rng);
    const double roll = 2 * kPi * u01(rng) - kPi;
    const Vec3 ray((u01(rng) * kWidth - cam.cx) / cam.fx, (u01(rng) * kHeight - cam.cy) / cam.fy, 1.0);
    p.t = dist * ray.normalized();
    // Tilt against the line of sight (the angle that matters), not against the optical axis.
    const Mat3 face_ray = Eigen::Quaterniond::FromTwoVectors(Vec3::UnitZ(), ray).toRotationMatrix();
    p.R = face_ray * Eigen::AngleAxisd(tilt, Vec3(std::cos(phi), std::sin(phi), 0)).toRotationMatrix() * rotZ(roll);
    const double h = 0.5 * p.size;
    bool ok = true;
    for (const Vec3& o : {Vec3(-h, h, 0), Vec3(h, h, 0), Vec3(h, -h, 0), Vec3(-h, -h, 0)}) {
      if ((p.R * o + p.t).z() < 0.05) ok = false;
    }
    if (!ok) continue;
    for (const cv::Point2d& c : projectTag(p, cam)) {
      if (c.x < 0 || c.y < 0 || c.x > kWidth - 1 || c.y > kHeight - 1) ok = false;
    }
    if (ok) return p;
  }
}

double minEdgePx(const std::array<cv::Point2d, 4>& c) {
  double m = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < 4; ++i) m = std::min(m, cv::norm(c[i] - c[(i + 1) % 4]));
  return m;
}

Eigen::Matrix<double, 6, 6> covarianceOf(const TagPose& pose) {
  Eigen::Matrix<double, 6, 6> c;
  for (int r = 0; r < 6; ++r) {
    for (int k = 0; k < 6; ++k) c(r, k) = pose.covariance[static_cast<size_t>(6 * r + k)];
  }
  return c;
}

// Normalised estimation error squared of (log(R_est R_true^T), t_est - t_true): chi-square with
// 6 dof, mean 6, when the covariance is right.
double nees(const TagPose& pose, const TruePose& truth) {
  Eigen::Matrix<double, 6, 1> e;
  e.head<3>() = so3Log(toEigen(pose.R) * truth.R.transpose());
  e.tail<3>() = toEigen(pose.t) - truth.t;
  return e.dot(covarianceOf(pose).ldlt().solve(e));
}

// ---- noise-free: exact ----------------------------------------------------------------------

void expectExactPoses(bool distorted) {
  const CameraIntrinsics cam = testCamera(distorted);
  std::mt19937_64 rng(distorted ? 7 : 3);
  double worst_rot = 0, worst_trans = 0, worst_err = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    const TruePose truth = samplePose(rng, cam);
    TagPose pose;
    const Status st = estimateTagPose(detectionFrom(projectTag(truth, cam)), cam, truth.size, PoseOptions(), &pose);
    ASSERT_TRUE(st.ok()) << st.toString();
    const double rot = rotationAngle(toEigen(pose.R), truth.R);
    const double trans = (toEigen(pose.t) - truth.t).norm() / truth.t.norm();
    worst_rot = std::max(worst_rot, rot);
    worst_trans = std::max(worst_trans, trans);
    worst_err = std::max(worst_err, pose.reprojection_error);
    ASSERT_LT(rot, 1e-6) << "trial " << trial << ", truth rvec " << so3Log(truth.R).transpose()
                         << ", t " << truth.t.transpose() << ", size " << truth.size;
    ASSERT_LT(trans, 1e-6) << "trial " << trial;
    ASSERT_LE(pose.reprojection_error, pose.reprojection_error_alt);
  }
  std::printf("[ pose ] noise-free, %s: worst rotation %.2e rad, relative translation %.2e, "
              "reprojection %.2e px\n",
              distorted ? "distorted" : "pinhole", worst_rot, worst_trans, worst_err);
}

TEST(Pose, NoiseFreeProjectionsGiveTheExactPose) { expectExactPoses(false); }

TEST(Pose, NoiseFreeDistortedProjectionsGiveTheExactPose) { expectExactPoses(true); }

// Regression: OpenCV's IPPE returns Rodrigues vectors that are ~1e-4 rad off near 180 degrees
// (pose.cpp, quarterTurns); a tag seen upside down is exactly that case.
TEST(Pose, UpsideDownTagsAreExactToo) {
  for (bool distorted : {false, true}) {
    const CameraIntrinsics cam = testCamera(distorted);
    for (double roll : {kPi, kPi - 1e-3, -kPi + 1e-7, 0.5 * kPi, -0.5 * kPi, 0.25 * kPi, 0.75 * kPi}) {
      for (double tilt : {0.0, 1e-3, 0.3}) {
        TruePose p;
        p.size = 0.2;
        p.t = Vec3(0.05, -0.03, 1.0);
        p.R = rotX(tilt) * rotZ(roll);
        TagPose pose;
        ASSERT_TRUE(estimateTagPose(detectionFrom(projectTag(p, cam)), cam, p.size, PoseOptions(), &pose).ok());
        // Face-on within 1e-3 rad, the two branches are closer than that: either is exact.
        const double err = std::min(rotationAngle(toEigen(pose.R), p.R), rotationAngle(toEigen(pose.R_alt), p.R));
        EXPECT_LT(err, 1e-7) << "roll " << roll << " tilt " << tilt << " distorted " << distorted;
        if (tilt >= 0.3) {
          EXPECT_LT(rotationAngle(toEigen(pose.R), p.R), 1e-7);
        }
        EXPECT_LT((toEigen(pose.t) - p.t).norm(), 1e-9);
      }
    }
  }
}

// ---- noise: covariance consistency ----------------------------------------------------------

struct NeesStats {
  double mean = 0;    // over the trials where the chosen branch is the right one
  double median = 0;  // over all trials
  int trials = 0;
  int flips = 0;        // the other IPPE branch is nearer the truth than the chosen one
  double mean_sq_rot = 0;  // mean squared rotation error, rad^2 (right branch)
  double us_per_call = 0;
};

// One random pose and one noise draw per trial, tilts from min_tilt_deg to max_tilt_deg. The
// linearised covariance describes the error of the branch it was computed for while that error is
// small against the tag, so poses whose smallest image edge is under `min_edge_px` are drawn
// again, and the trials where noise made the wrong IPPE branch fit better are counted apart:
// their error is the distance between the branches, which no covariance of either describes.
NeesStats runNees(bool distorted, bool refine, double min_tilt_deg, double max_tilt_deg,
                  double min_edge_px, int trials, uint64_t seed) {
  const CameraIntrinsics cam = testCamera(distorted);
  const double noise = 0.3;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  PoseOptions opt;
  opt.corner_sigma_px = noise;
  opt.refine = refine;
  NeesStats s;
  double sum = 0, sum_rot = 0, seconds = 0;
  std::vector<double> all;
  while (s.trials < trials) {
    const TruePose truth = samplePose(rng, cam, min_tilt_deg, max_tilt_deg);
    auto c = projectTag(truth, cam);
    if (minEdgePx(c) < min_edge_px) continue;
    for (auto& p : c) p += cv::Point2d(noise * n01(rng), noise * n01(rng));
    TagPose pose;
    const int64_t t0 = cv::getTickCount();
    const Status st = estimateTagPose(detectionFrom(c), cam, truth.size, opt, &pose);
    seconds += static_cast<double>(cv::getTickCount() - t0) / cv::getTickFrequency();
    if (!st.ok()) {
      ADD_FAILURE() << st.toString();
      break;
    }
    ++s.trials;
    const double n = nees(pose, truth);
    all.push_back(n);
    const double rot = rotationAngle(toEigen(pose.R), truth.R);
    if (rotationAngle(toEigen(pose.R_alt), truth.R) < rot) {
      ++s.flips;
      continue;
    }
    sum += n;
    sum_rot += rot * rot;
  }
  const int right = s.trials - s.flips;
  s.mean = sum / std::max(1, right);
  s.mean_sq_rot = sum_rot / std::max(1, right);
  s.us_per_call = 1e6 * seconds / std::max(1, s.trials);
  if (!all.empty()) {
    std::nth_element(all.begin(), all.begin() + all.size() / 2, all.end());
    s.median = all[all.size() / 2];
  }
  return s;
}

void printNees(const char* what, bool distorted, bool refine, const NeesStats& s) {
  std::printf("[ pose ] NEES %s, 0.3 px noise, %s, refine %s: mean %.3f, median %.3f over %d trials "
              "(%d branch flips left out of the mean), rms rotation error %.3f deg, %.0f us per call\n",
              what, distorted ? "distorted" : "pinhole  ", refine ? "on " : "off", s.mean, s.median,
              s.trials, s.flips, std::sqrt(s.mean_sq_rot) / kDeg, s.us_per_call);
}

TEST(Pose, CovarianceIsConsistentWithTheErrors) {
  // Tilts 20 .. 70 degrees (against the line of sight), tags >= 30 px: 2000 trials, so the mean
  // of chi-square(6) has a standard deviation of sqrt(12 / 2000) = 0.08 (median 5.35).
  // Refinement on and off see the same poses and noise.
  for (bool distorted : {false, true}) {
    const NeesStats off = runNees(distorted, false, 20, 70, 30.0, 2000, distorted ? 11 : 5);
    const NeesStats on = runNees(distorted, true, 20, 70, 30.0, 2000, distorted ? 11 : 5);
    printNees("tilt 20-70 deg", distorted, false, off);
    printNees("tilt 20-70 deg", distorted, true, on);
    EXPECT_NEAR(off.mean, 6.0, 0.6);
    EXPECT_NEAR(on.mean, 6.0, 0.5);
    EXPECT_NEAR(off.median, 5.35, 0.6);
    EXPECT_LT(off.flips, off.trials / 100);
  }
}

// Near face-on (tilt < 20 degrees) the two IPPE branches lie within a few sigma of each other:
// the error is a folded, non-Gaussian distribution and the branch flips often, so the
// covariance of the chosen branch is too small there. This is a known limit of any single
// Gaussian for a planar target; the ambiguity (near 1 there) is the flag. Printed, and bounded
// loosely so a regression would show.
TEST(Pose, NearFaceOnTheCovarianceIsOptimistic) {
  const NeesStats s = runNees(false, false, 0, 20, 30.0, 2000, 17);
  printNees("tilt 0-20 deg ", false, false, s);
  EXPECT_LT(s.flips, s.trials / 4);
  EXPECT_LT(s.median, 12.0);
}

// sigma from the residual: sum(r^2) / 2 is an unbiased estimate of sigma^2 for the least-squares
// fit (8 residuals, 6 parameters); IPPE's residual is a hair above the least-squares one.
TEST(Pose, SigmaFromTheResidualIsUnbiased) {
  const CameraIntrinsics cam = testCamera(true);
  const double noise = 0.3;
  std::mt19937_64 rng(23);
  std::normal_distribution<double> n01(0.0, 1.0);
  for (bool refine : {false, true}) {
    PoseOptions unit, from_residual;
    unit.corner_sigma_px = 1.0;
    unit.refine = from_residual.refine = refine;
    from_residual.sigma_from_residual = true;
    from_residual.min_sigma_px = 1e-6;
    double sum = 0;
    const int trials = 2000;
    for (int i = 0; i < trials; ++i) {
      const TruePose truth = samplePose(rng, cam, 20, 70);
      auto c = projectTag(truth, cam);
      for (auto& p : c) p += cv::Point2d(noise * n01(rng), noise * n01(rng));
      TagPose a, b;
      ASSERT_TRUE(estimateTagPose(detectionFrom(c), cam, truth.size, unit, &a).ok());
      ASSERT_TRUE(estimateTagPose(detectionFrom(c), cam, truth.size, from_residual, &b).ok());
      sum += b.covariance[0] / a.covariance[0];  // the estimated sigma^2
    }
    const double est = std::sqrt(sum / trials);
    std::printf("[ pose ] sigma from the residual, refine %s: rms %.4f px for a true %.2f px\n",
                refine ? "on " : "off", est, noise);
    EXPECT_NEAR(est, noise, 0.1 * noise);
  }
}

// ---- rendered scenes ------------------------------------------------------------------------

TEST(Pose, RenderedSingleTagsFromTheirGroundTruthCorners) {
  struct Case {
    double roll, pitch, yaw;
    cv::Vec3d t;
    double size;
  };
  const Case cases[] = {
      {0, 0, 0, {0, 0, 1.0}, 0.16},          {0.3, 0, 0, {0.1, -0.05, 0.8}, 0.16},
      {0, 0.6, 0, {-0.1, 0.05, 1.2}, 0.2},   {0.5, -0.4, 0.7, {0.05, 0.1, 1.5}, 0.16},
      {-1.2, 0.9, -0.3, {0, 0, 0.7}, 0.1},   {2.5, 0.2, 1.0, {-0.2, -0.1, 2.0}, 0.3},
  };
  for (const Case& c : cases) {
    sim::SceneSpec spec;
    sim::TagPlacement tag;
    tag.id = 3;
    tag.size_m = c.size;
    tag.rvec = sim::rvecFromRollPitchYaw(c.roll, c.pitch, c.yaw);
    tag.tvec = c.t;
    spec.tags = {tag};
    sim::RenderedScene scene;
    const Status rs = sim::renderScene(spec, &scene);
    ASSERT_TRUE(rs.ok()) << rs.toString();
    const sim::TagGroundTruth& gt = scene.truth[0];
    ASSERT_TRUE(gt.fully_visible);

    // The renderer's corners are our order: corner k is the projection of object point k of
    // pose.h's picture under the ground-truth pose (pinhole, OpenCV pixel centres).
    TruePose truth;
    truth.R = toEigen(rodriguesToRotation({gt.rvec[0], gt.rvec[1], gt.rvec[2]}));
    truth.t = Vec3(gt.tvec[0], gt.tvec[1], gt.tvec[2]);
    truth.size = gt.size_m;
    CameraIntrinsics cam;
    cam.fx = spec.camera.fx;
    cam.fy = spec.camera.fy;
    cam.cx = spec.camera.cx;
    cam.cy = spec.camera.cy;
    const auto mine = projectTag(truth, cam);
    for (size_t k = 0; k < 4; ++k) {
      EXPECT_LT(cv::norm(mine[k] - gt.corners[k]), 1e-9) << "corner " << k;
    }

    // ... and in the image: just inside each corner (towards the centre) is ink, just outside
    // (away from it) is paper of the quiet zone.
    for (size_t k = 0; k < 4; ++k) {
      const cv::Point2d dir = (gt.centre - gt.corners[k]) * (1.0 / cv::norm(gt.centre - gt.corners[k]));
      const cv::Point in = gt.corners[k] + 2.0 * dir;
      const cv::Point outp = gt.corners[k] - 2.0 * dir;
      EXPECT_LT(scene.image.at<uint8_t>(in), 100) << "corner " << k;
      EXPECT_GT(scene.image.at<uint8_t>(outp), 150) << "corner " << k;
    }

    Detection det;
    for (size_t k = 0; k < 4; ++k) det.p[k] = {gt.corners[k].x, gt.corners[k].y};
    TagPose pose;
    ASSERT_TRUE(estimateTagPose(det, cam, gt.size_m, PoseOptions(), &pose).ok());
    EXPECT_LT(rotationAngle(toEigen(pose.R), truth.R), 1e-3);
    EXPECT_LT((toEigen(pose.t) - truth.t).norm(), 1e-3);
  }

  // Upright and face-on, corner 3 is the top-left one and the order runs counter-clockwise on
  // the screen: bottom-left, bottom-right, top-right, top-left (detection.h).
  sim::SceneSpec spec;
  sim::TagPlacement tag;
  spec.tags = {tag};
  sim::RenderedScene scene;
  ASSERT_TRUE(sim::renderScene(spec, &scene).ok());
  const auto& c = scene.truth[0].corners;
  EXPECT_LT(c[0].x, c[1].x);
  EXPECT_GT(c[0].y, c[3].y);
  EXPECT_LT(c[3].x, c[2].x);
  EXPECT_GT(c[1].y, c[2].y);
}

// ---- the ViSP photo -------------------------------------------------------------------------

struct VispTag {
  int id = -1;
  std::array<cv::Point2d, 4> corners;  // the file's, as (x = u, y = v)
  cv::Vec3d t, theta_u;
  bool has_pose = false;
};

// Both files: per tag a label line `36h11_id:_<n>`, then 4 lines `v u` (detection) or one line
// `tx ty tz tux tuy tuz` (pose).
std::map<int, VispTag> readVisp(const std::string& dir) {
  std::map<int, VispTag> tags;
  const std::string prefix = "36h11_id:_";
  {
    std::ifstream f(dir + "/ground_truth_detection.txt");
    std::string line;
    int id = -1, k = 0;
    while (std::getline(f, line)) {
      if (line.compare(0, prefix.size(), prefix) == 0) {
        id = std::stoi(line.substr(prefix.size()));
        k = 0;
        tags[id].id = id;
        continue;
      }
      std::istringstream ss(line);
      double v, u;
      if (id >= 0 && k < 4 && (ss >> v >> u)) tags[id].corners[static_cast<size_t>(k++)] = {u, v};
    }
  }
  {
    std::ifstream f(dir + "/ground_truth_pose.txt");
    std::string line;
    int id = -1;
    while (std::getline(f, line)) {
      if (line.compare(0, prefix.size(), prefix) == 0) {
        id = std::stoi(line.substr(prefix.size()));
        continue;
      }
      std::istringstream ss(line);
      VispTag& t = tags[id];
      if (id >= 0 && (ss >> t.t[0] >> t.t[1] >> t.t[2] >> t.theta_u[0] >> t.theta_u[1] >> t.theta_u[2])) {
        t.has_pose = true;
      }
    }
  }
  return tags;
}

CameraIntrinsics vispCamera() {
  CameraIntrinsics cam;
  cam.fx = 615.1674805;
  cam.fy = 615.1675415;
  cam.cx = 312.1889954;
  cam.cy = 243.4373779;
  return cam;
}
constexpr double kVispTagSize = 0.053;

// The 8 symmetries of the square as corner permutations: ours[k] = file[perm(k)], with
// perm(k) = (dir * k + rot) mod 4 (dir = -1: the reflections).
std::array<cv::Point2d, 4> permuted(const std::array<cv::Point2d, 4>& c, int rot, int dir, double shift) {
  std::array<cv::Point2d, 4> out;
  for (int k = 0; k < 4; ++k) {
    out[static_cast<size_t>(k)] = c[static_cast<size_t>(((dir * k + rot) % 4 + 4) % 4)] + cv::Point2d(shift, shift);
  }
  return out;
}

// The 8 candidate frame changes F (R_file = R_ours * F): Rz(k 90 deg), Rz(k 90 deg) Rx(180 deg).
Mat3 frameChange(int i) { return rotZ((i % 4) * 90 * kDeg) * (i >= 4 ? rotX(kPi) : Mat3::Identity()); }
std::string frameName(int i) {
  std::string s = "Rz(" + std::to_string((i % 4) * 90) + ")";
  if (i >= 4) s += "*Rx(180)";
  return s;
}

TEST(Pose, VispPhotoGroundTruth) {
  const std::string dir = std::string(RAVVEN_SHARED_DIR) + "/peer-data/visp-apriltag";
  const std::map<int, VispTag> tags = readVisp(dir);
  if (tags.empty()) {
    GTEST_SKIP() << "optional ViSP photo (GPL-2, not in the repository) not found at " << dir
                 << ": skipped (see test/data/README.md)";
  }
  ASSERT_EQ(tags.size(), 12u);
  for (const auto& kv : tags) ASSERT_TRUE(kv.second.has_pose) << "id " << kv.first;
  const CameraIntrinsics cam = vispCamera();

  // 1. Corner order and pixel convention of the detection file against libapriltag (AprilTag 3
  //    order and its pixel centres at +0.5) on the photo itself. The poses alone cannot tell the
  //    order: a rotated corner order is the same fit in a frame turned about z, a reflected one
  //    the same fit in a frame turned 180 degrees about an in-plane axis.
  const cv::Mat photo = cv::imread(dir + "/AprilTag.png", cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(photo.empty());
  apriltag_family_t* fam = tag36h11_create();
  apriltag_detector_t* td = apriltag_detector_create();
  apriltag_detector_add_family(td, fam);
  td->quad_decimate = 1.0f;
  td->nthreads = 1;
  image_u8_t im = {photo.cols, photo.rows, static_cast<int32_t>(photo.step), photo.data};
  zarray_t* found = apriltag_detector_detect(td, &im);
  std::map<int, std::array<cv::Point2d, 4>> at3;  // AprilTag 3's p, its own pixel convention
  for (int i = 0; i < zarray_size(found); ++i) {
    apriltag_detection_t* d = nullptr;
    zarray_get(found, i, &d);
    for (size_t k = 0; k < 4; ++k) at3[d->id][k] = {d->p[k][0], d->p[k][1]};
  }
  apriltag_detections_destroy(found);
  apriltag_detector_destroy(td);
  tag36h11_destroy(fam);
  ASSERT_EQ(at3.size(), 12u) << "libapriltag should find the 12 tags of the photo";
  int best_rot = -1, best_dir = 0;
  double best_dist = std::numeric_limits<double>::infinity(), best_shift = 0;
  for (int dirn : {1, -1}) {
    for (int rot = 0; rot < 4; ++rot) {
      for (double shift : {-0.5, 0.0, 0.5}) {
        double worst = 0;
        for (const auto& kv : tags) {
          const auto p = permuted(kv.second.corners, rot, dirn, shift);
          for (size_t k = 0; k < 4; ++k) worst = std::max(worst, cv::norm(p[k] - at3[kv.first][k]));
        }
        if (shift == 0.0 || (rot == 0 && dirn == 1)) {
          std::printf("[ pose ] ViSP detection file, order rot %d dir %+d shift %+.1f vs libapriltag: "
                      "worst %.3f px\n", rot, dirn, shift, worst);
        }
        if (worst < best_dist) {
          best_dist = worst;
          best_rot = rot;
          best_dir = dirn;
          best_shift = shift;
        }
      }
    }
  }
  // Found: the file lists AprilTag 3's det->p in its order (= Detection's), each as
  // (row, column) = (p.y, p.x), in AprilTag 3's pixel convention (pixel centres at +0.5: ours is
  // the file - 0.5): libapriltag gives the same corners to 0.044 px at worst (its version and
  // settings differ a little from ViSP's copy), 0.74 px with either half-pixel shift, >= 85 px in
  // any other order.
  EXPECT_EQ(best_rot, 0);
  EXPECT_EQ(best_dir, 1);
  EXPECT_EQ(best_shift, 0.0);
  EXPECT_LT(best_dist, 0.1);

  // 2. Pose convention: our pose from the file's corners for each corner order, each shift
  //    (ours = file + shift) and each frame change F (R_file = R_ours F), worst errors over the
  //    12 tags. Every order fits equally well in its own frame (the printed table shows it), so
  //    the order comes from step 1; the shift is settled by the translation.
  struct Fit {
    double trans = 0, rot = 0;
  };
  auto fitOf = [&](int rot, int dirn, double shift, int frame, bool print_tags,
                   const PoseOptions& opt = PoseOptions()) {
    Fit fit;
    for (const auto& kv : tags) {
      const VispTag& v = kv.second;
      TagPose pose;
      const Status st = estimateTagPose(detectionFrom(permuted(v.corners, rot, dirn, shift)), cam,
                                        kVispTagSize, opt, &pose);
      if (!st.ok()) return Fit{1e9, 1e9};
      const Mat3 R_file = toEigen(rodriguesToRotation({v.theta_u[0], v.theta_u[1], v.theta_u[2]}));
      const Vec3 t_file(v.t[0], v.t[1], v.t[2]);
      const double et = (toEigen(pose.t) - t_file).norm();
      const double er = rotationAngle(toEigen(pose.R) * frameChange(frame), R_file) / kDeg;
      if (print_tags) {
        std::printf("[ pose ] ViSP id %2d: translation error %.2e m, rotation error %.3f deg, "
                    "reprojection %.3f px, ambiguity %.3f\n",
                    kv.first, et, er, pose.reprojection_error, pose.ambiguity);
      }
      fit.trans = std::max(fit.trans, et);
      fit.rot = std::max(fit.rot, er);
    }
    return fit;
  };
  std::printf("[ pose ] ViSP poses, worst over 12 tags (corner order as ours[k] = file[(dir k + rot) mod 4]):\n");
  struct Best {
    int rot, dirn, frame;
    double shift;
    Fit fit;
  };
  std::vector<Best> all;
  for (int dirn : {1, -1}) {
    for (int rot = 0; rot < 4; ++rot) {
      for (double shift : {-0.5, 0.0, 0.5}) {
        int bf = 0;
        Fit bfit{1e9, 1e9};
        for (int frame = 0; frame < 8; ++frame) {
          const Fit f = fitOf(rot, dirn, shift, frame, false);
          if (f.rot < bfit.rot) {
            bfit = f;
            bf = frame;
          }
        }
        all.push_back({rot, dirn, bf, shift, bfit});
        std::printf("[ pose ]   rot %d dir %+d shift %+.1f: best frame %-16s %.2e m %.3f deg\n", rot,
                    dirn, shift, frameName(bf).c_str(), bfit.trans, bfit.rot);
      }
    }
  }
  // With the order found from the photo, the shift that fits the poses best, and its frame.
  const Best* chosen = nullptr;
  for (const Best& b : all) {
    if (b.rot == 0 && b.dirn == 1 && (chosen == nullptr || b.fit.trans < chosen->fit.trans)) chosen = &b;
  }
  ASSERT_NE(chosen, nullptr);
  std::printf("[ pose ] ViSP: best shift %+.1f px, frame R_file = R_ours * %s\n", chosen->shift,
              frameName(chosen->frame).c_str());
  // Found: the published poses were computed from the file's corners as they are with the given
  // intrinsics (no shift: ViSP's principal point is in the same +0.5 convention as its corners,
  // or it ignores the half pixel), in our frame turned 180 degrees about x: x right, y up, z out
  // of the tag towards the camera, the same translation (apriltag_ros's frame; pose.h).
  EXPECT_EQ(chosen->shift, 0.0);
  EXPECT_EQ(chosen->frame, 4);
  const Fit f = fitOf(0, 1, 0.0, 4, true);
  std::printf("[ pose ] ViSP: max translation error %.2e m, max rotation error %.3f deg over 12 tags\n",
              f.trans, f.rot);
  EXPECT_LT(f.trans, 0.01);
  EXPECT_LT(f.rot, 1.0);
  // The same with the LM refinement (a least-squares fit, as ViSP's virtual visual servoing):
  // the unshifted corners fit best in both translation and rotation, so the shift is settled.
  PoseOptions refined;
  refined.refine = true;
  std::map<double, Fit> by_shift;
  for (double shift : {-0.5, 0.0, 0.5}) {
    by_shift[shift] = fitOf(0, 1, shift, 4, false, refined);
    std::printf("[ pose ] ViSP, LM refinement on, shift %+.1f: max translation error %.2e m, max "
                "rotation error %.3f deg\n", shift, by_shift[shift].trans, by_shift[shift].rot);
  }
  for (double shift : {-0.5, 0.5}) {
    EXPECT_LT(by_shift[0.0].trans, by_shift[shift].trans);
    EXPECT_LT(by_shift[0.0].rot, by_shift[shift].rot);
  }
}

// ---- ambiguity ------------------------------------------------------------------------------

TEST(Pose, AmbiguityFaceOnSmallVersusTiltedLarge) {
  const CameraIntrinsics cam = testCamera(false);
  std::mt19937_64 rng(21);
  std::normal_distribution<double> noise(0.0, 0.3);
  PoseOptions opt;
  opt.corner_sigma_px = 0.3;

  // Small (0.05 m at 2 m: 15 px) and face-on: both branches fit the noisy corners.
  double face_on_sum = 0;
  for (int i = 0; i < 50; ++i) {
    TruePose p;
    p.size = 0.05;
    p.t = Vec3(0.02, -0.01, 2.0);
    p.R = rotZ(0.3);
    auto c = projectTag(p, cam);
    for (auto& q : c) q += cv::Point2d(noise(rng), noise(rng));
    TagPose pose;
    ASSERT_TRUE(estimateTagPose(detectionFrom(c), cam, p.size, opt, &pose).ok());
    EXPECT_LT(pose.reprojection_error_alt, 1.0);
    EXPECT_LE(pose.ambiguity, 1.0);
    face_on_sum += pose.ambiguity;
  }
  // Noise-free and exactly face-on, the two solutions coincide: ambiguity 1.
  {
    TruePose p;
    p.size = 0.05;
    p.t = Vec3(0, 0, 2.0);
    TagPose pose;
    ASSERT_TRUE(estimateTagPose(detectionFrom(projectTag(p, cam)), cam, p.size, opt, &pose).ok());
    EXPECT_NEAR(pose.ambiguity, 1.0, 1e-3);
    EXPECT_LT(pose.reprojection_error_alt, 1e-6);
  }
  // Large (0.4 m at 1.2 m) and tilted 60 degrees: the other branch is far off.
  double tilted_sum = 0;
  for (int i = 0; i < 50; ++i) {
    TruePose p;
    p.size = 0.4;
    p.t = Vec3(0.05, 0.02, 1.2);
    p.R = Eigen::AngleAxisd(60 * kDeg, Vec3(1, 1, 0).normalized()).toRotationMatrix();
    auto c = projectTag(p, cam);
    for (auto& q : c) q += cv::Point2d(noise(rng), noise(rng));
    TagPose pose;
    ASSERT_TRUE(estimateTagPose(detectionFrom(c), cam, p.size, opt, &pose).ok());
    EXPECT_LT(rotationAngle(toEigen(pose.R), p.R), 2 * kDeg);
    EXPECT_GT(pose.reprojection_error_alt, 3.0);
    tilted_sum += pose.ambiguity;
  }
  std::printf("[ pose ] ambiguity: small face-on %.3f, large tilted %.4f (means of 50)\n",
              face_on_sum / 50, tilted_sum / 50);
  EXPECT_GT(face_on_sum / 50, 0.5);
  EXPECT_LT(tilted_sum / 50, 0.1);
}

// ---- helpers --------------------------------------------------------------------------------

TEST(Pose, RodriguesAndQuaternionHelpers) {
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 0; i < 2000; ++i) {
    Vec3 r(u(rng), u(rng), u(rng));
    // Angles from 0 to just under pi, and a few tiny ones for the series branch.
    r = r.normalized() * (i < 100 ? 1e-7 * (i + 1) : (kPi - 1e-6) * std::fabs(u(rng)));
    const auto R = rodriguesToRotation({r.x(), r.y(), r.z()});
    const Mat3 ref = Eigen::AngleAxisd(r.norm(), r.normalized()).toRotationMatrix();
    EXPECT_LT((toEigen(R) - ref).norm(), 1e-12);
    const auto q = rotationToQuaternion(R);
    EXPECT_GE(q[3], 0.0);
    EXPECT_NEAR(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3], 1.0, 1e-12);
    const Eigen::Quaterniond eq(q[3], q[0], q[1], q[2]);
    EXPECT_LT((eq.toRotationMatrix() - ref).norm(), 1e-9);
  }
  // Exactly 180 degrees about each axis and the identity.
  for (int axis = 0; axis < 3; ++axis) {
    std::array<double, 3> r{0, 0, 0};
    r[static_cast<size_t>(axis)] = kPi;
    const auto q = rotationToQuaternion(rodriguesToRotation(r));
    EXPECT_NEAR(std::fabs(q[static_cast<size_t>(axis)]), 1.0, 1e-12);
    EXPECT_NEAR(q[3], 0.0, 1e-12);
  }
  const auto qi = rotationToQuaternion(rodriguesToRotation({0, 0, 0}));
  EXPECT_EQ(qi[3], 1.0);

  // apriltag_ros frame: 180 degrees about x, an involution.
  TagPose p;
  p.R = rodriguesToRotation({0.1, 0.2, 0.3});
  p.R_alt = rodriguesToRotation({-0.3, 0.2, 0.1});
  p.t = {1, 2, 3};
  const TagPose ros = toApriltagRosFrame(p);
  EXPECT_LT((toEigen(ros.R) - toEigen(p.R) * rotX(kPi)).norm(), 1e-12);
  EXPECT_LT((toEigen(ros.R_alt) - toEigen(p.R_alt) * rotX(kPi)).norm(), 1e-12);
  EXPECT_EQ(ros.t, p.t);
  const TagPose back = toApriltagRosFrame(ros);
  EXPECT_EQ(back.R, p.R);
}

// ---- bad input ------------------------------------------------------------------------------

TEST(Pose, BadInputIsAnErrorNotACrash) {
  const CameraIntrinsics cam = testCamera(true);
  TruePose truth;
  const Detection good = detectionFrom(projectTag(truth, cam));
  const PoseOptions opt;
  TagPose pose;
  ASSERT_TRUE(estimateTagPose(good, cam, 0.16, opt, &pose).ok());
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();

  EXPECT_FALSE(estimateTagPose(good, cam, 0.16, opt, nullptr).ok());
  for (double s : {0.0, -0.1, nan, inf}) {
    EXPECT_EQ(estimateTagPose(good, cam, s, opt, &pose).code, StatusCode::kInvalidArgument) << s;
  }
  for (int field = 0; field < 5; ++field) {
    for (double v : {0.0, -600.0, nan, inf}) {
      CameraIntrinsics c = cam;
      double* f[5] = {&c.fx, &c.fy, &c.cx, &c.cy, &c.dist[0]};
      if (field >= 2 && (v == 0.0 || v == -600.0)) continue;  // any finite cx, cy, k1 is fine
      *f[field] = v;
      EXPECT_FALSE(estimateTagPose(good, c, 0.16, opt, &pose).ok()) << field << " " << v;
    }
  }
  {
    PoseOptions o;
    o.corner_sigma_px = 0;
    EXPECT_FALSE(estimateTagPose(good, cam, 0.16, o, &pose).ok());
    o = PoseOptions();
    o.corner_sigma_px = nan;
    EXPECT_FALSE(estimateTagPose(good, cam, 0.16, o, &pose).ok());
    o = PoseOptions();
    o.refine = true;
    o.refine_max_iterations = 0;
    EXPECT_FALSE(estimateTagPose(good, cam, 0.16, o, &pose).ok());
  }
  // Non-finite, repeated, collinear, bow-tie, tiny, huge.
  std::vector<Detection> bad;
  for (double v : {nan, inf, -inf}) {
    Detection d = good;
    d.p[2].y = v;
    bad.push_back(d);
  }
  {
    Detection d = good;
    for (auto& p : d.p) p = {100, 100};
    bad.push_back(d);
    d = good;
    d.p[1] = d.p[0];
    bad.push_back(d);
    d = good;
    for (size_t k = 0; k < 4; ++k) d.p[k] = {100.0 + 10 * k, 100.0 + 5 * k};
    bad.push_back(d);
    d = good;
    std::swap(d.p[1], d.p[2]);  // self-intersecting
    bad.push_back(d);
    d = good;
    for (size_t k = 0; k < 4; ++k) d.p[k] = {300 + 0.1 * (k == 1 || k == 2), 200 + 0.1 * (k < 2)};
    bad.push_back(d);
  }
  for (const Detection& d : bad) {
    const TagPose before = pose;
    const Status st = estimateTagPose(d, cam, 0.16, opt, &pose);
    EXPECT_EQ(st.code, StatusCode::kInvalidArgument) << st.message;
    EXPECT_EQ(pose.t, before.t) << "output must be untouched on error";
  }
  // Random garbage (and huge coordinates) with and without distortion and refinement: either an
  // error or a finite answer, never a crash.
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u(-2000.0, 3000.0);
  int ok = 0;
  for (int i = 0; i < 3000; ++i) {
    Detection d;
    const double scale = (i % 10 == 0) ? 1e150 : (i % 10 == 1) ? 1e300 : (i % 10 == 2) ? 1e-300 : 1.0;
    for (auto& p : d.p) p = {u(rng) * scale, u(rng) * scale};
    PoseOptions o;
    o.refine = (i % 3 == 0);
    o.sigma_from_residual = (i % 2 == 0);
    const Status st = estimateTagPose(d, testCamera(i % 4 < 2), 0.16, o, &pose);
    if (!st.ok()) continue;
    ++ok;
    for (double v : pose.R) EXPECT_TRUE(std::isfinite(v));
    for (double v : pose.t) EXPECT_TRUE(std::isfinite(v));
    for (double v : pose.covariance) EXPECT_TRUE(std::isfinite(v));
    EXPECT_TRUE(std::isfinite(pose.ambiguity));
  }
  std::printf("[ pose ] garbage corners: %d of 3000 gave a pose, the rest an error\n", ok);
}

}  // namespace
}  // namespace ravven_tag
