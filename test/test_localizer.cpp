// Tests of the Localizer of stage 9 `localize` (include/ravven_tag/localizer.h): synthetic
// flights through a room of wall and floor tags (corners projected with distortion and 0.3 px
// Gaussian noise, tags at 1-4 m), moved and misdetected tags, the covariance's NEES, the
// face-on single-tag ambiguity over a sequence, and bad input.
#include <gtest/gtest.h>

#include <algorithm>
#include <limits>
#include <cmath>
#include <cstdio>
#include <memory>
#include <random>
#include <vector>

#include <Eigen/Dense>
#include <opencv2/calib3d.hpp>

#include "ravven_tag/localizer.h"
#include "ravven_tag/pose.h"

namespace ravven_tag {
namespace {

// Uniform and Gaussian draws from the raw 64-bit words of mt19937_64, the same numbers on every
// platform: libstdc++'s distributions go through generate_canonical, which works in long double
// (80 bits on x86, 64 on ARM), so the noise they gave differed between the two.
double unitDraw(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }  // [0, 1)
class PortableUniform {
 public:
  PortableUniform(double lo, double hi) : lo_(lo), hi_(hi) {}
  double operator()(std::mt19937_64& rng) const { return lo_ + (hi_ - lo_) * unitDraw(rng); }

 private:
  double lo_, hi_;
};
class PortableNormal {  // Box-Muller, one value per pair of words
 public:
  PortableNormal(double mean, double sigma) : mean_(mean), sigma_(sigma) {}
  double operator()(std::mt19937_64& rng) const {
    const double u1 = 1.0 - unitDraw(rng), u2 = unitDraw(rng);  // u1 in (0, 1]
    return mean_ + sigma_ * std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
  }

 private:
  double mean_, sigma_;
};

using Mat3 = Eigen::Matrix3d;
using Vec3 = Eigen::Vector3d;

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
constexpr int kWidth = 752;  // MT9V034
constexpr int kHeight = 480;
constexpr double kNoisePx = 0.3;

Mat3 toEigen(const std::array<double, 9>& R) {
  Mat3 m;
  m << R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8];
  return m;
}
Vec3 toEigen(const std::array<double, 3>& t) { return Vec3(t[0], t[1], t[2]); }
std::array<double, 9> toArray(const Mat3& R) {
  return {R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0), R(2, 1), R(2, 2)};
}
Vec3 so3Log(const Mat3& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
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

struct Pose {
  Mat3 R = Mat3::Identity();  // T_map_x
  Vec3 t = Vec3::Zero();
};

// A tag frame in map (apriltag_ros: z out of the face = normal n, y = up on walls).
Pose tagFacing(const Vec3& centre, const Vec3& n, const Vec3& up) {
  Pose p;
  const Vec3 x = up.cross(n).normalized();
  p.R.col(0) = x;
  p.R.col(1) = n.cross(x);
  p.R.col(2) = n;
  p.t = centre;
  return p;
}

// The room: 8 m x 8 m, three rows of wall tags (0.2 m) on each wall, a grid of floor tags (0.3 m).
TagMap roomMap() {
  TagMap map;
  int id = 0;
  const Vec3 up(0, 0, 1);
  const Vec3 normals[4] = {{-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}};
  for (const Vec3& n : normals) {
    for (int i = -3; i <= 3; ++i) {
      for (double h : {0.8, 1.5, 2.2}) {
        const Vec3 along = up.cross(n);
        const Vec3 c = -4.0 * n + 1.0 * i * along + Vec3(0, 0, h + 0.05 * (i % 2));
        const Pose p = tagFacing(c, n, up);
        MapTag t;
        t.id = id++;
        t.size = 0.2;
        t.has_pose = true;
        t.T_map_tag.R = toArray(p.R);
        t.T_map_tag.t = {p.t.x(), p.t.y(), p.t.z()};
        map.tags.push_back(t);
      }
    }
  }
  for (int i = -3; i <= 3; ++i) {
    for (int j = -3; j <= 3; ++j) {
      const Pose p = tagFacing(Vec3(1.0 * i, 1.0 * j, 0.0), Vec3(0, 0, 1), Vec3(0, 1, 0));
      MapTag t;
      t.id = id++;
      t.size = 0.3;
      t.has_pose = true;
      t.T_map_tag.R = toArray(p.R);
      t.T_map_tag.t = {p.t.x(), p.t.y(), p.t.z()};
      map.tags.push_back(t);
    }
  }
  return map;
}

// Camera looking along `forward` (optical z), image x to the right of it with z up.
Pose cameraLooking(const Vec3& position, const Vec3& forward) {
  Pose p;
  const Vec3 z = forward.normalized();
  Vec3 x = z.cross(Vec3(0, 0, 1));
  if (x.norm() < 1e-6) x = Vec3(1, 0, 0);
  x.normalize();
  p.R.col(0) = x;
  p.R.col(1) = z.cross(x);
  p.R.col(2) = z;
  p.t = position;
  return p;
}

// Corners of map tag `tag` seen by a camera at T_map_camera = cam_pose (with a moved tag pose
// when `tag_pose` is given): false when the tag is not fully visible, faces away, is outside
// [min_range, max_range] or its image is smaller than min_edge_px.
bool projectTag(const MapTag& tag, const Pose& tag_pose, const Pose& cam_pose, const CameraIntrinsics& cam,
                double min_range, double max_range, std::array<cv::Point2d, 4>* out) {
  const Vec3 to_cam = cam_pose.t - tag_pose.t;
  const double range = to_cam.norm();
  if (range < min_range || range > max_range) return false;
  if (tag_pose.R.col(2).dot(to_cam) < std::cos(75 * kDeg) * range) return false;
  const auto corners = tagCornersInTagFrame(tag.size);
  std::vector<cv::Point3d> pts;
  for (const auto& c : corners) {
    const Vec3 Xm = tag_pose.R * Vec3(c[0], c[1], c[2]) + tag_pose.t;
    const Vec3 Xc = cam_pose.R.transpose() * (Xm - cam_pose.t);
    if (Xc.z() < 0.1) return false;
    pts.emplace_back(Xc.x(), Xc.y(), Xc.z());
  }
  const cv::Matx33d K(cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1);
  std::vector<cv::Point2d> img;
  cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, cam.dist, img);
  double min_edge = 1e9;
  for (size_t k = 0; k < 4; ++k) {
    if (img[k].x < 2 || img[k].y < 2 || img[k].x > kWidth - 3 || img[k].y > kHeight - 3) return false;
    min_edge = std::min(min_edge, cv::norm(img[k] - img[(k + 1) % 4]));
    (*out)[k] = img[k];
  }
  return min_edge >= 12.0;
}

Pose tagPose(const MapTag& t) { return Pose{toEigen(t.T_map_tag.R), toEigen(t.T_map_tag.t)}; }

struct Frame {
  std::vector<Detection> detections;
  double mean_range = 0;
};

Frame renderFrame(const TagMap& map, const Pose& cam_pose, const CameraIntrinsics& cam, double noise_px,
                  std::mt19937_64& rng, double min_range = 1.0, double max_range = 4.0) {
  PortableNormal noise(0.0, noise_px);
  Frame f;
  for (const MapTag& t : map.tags) {
    std::array<cv::Point2d, 4> c;
    const Pose tp = tagPose(t);
    if (!projectTag(t, tp, cam_pose, cam, min_range, max_range, &c)) continue;
    Detection d;
    d.family = "tag36h11";
    d.id = t.id;
    for (size_t k = 0; k < 4; ++k) d.p[k] = {c[k].x + noise(rng), c[k].y + noise(rng)};
    f.detections.push_back(d);
    f.mean_range += (cam_pose.t - tp.t).norm();
  }
  if (!f.detections.empty()) f.mean_range /= static_cast<double>(f.detections.size());
  return f;
}

Eigen::Matrix<double, 6, 6> covarianceOf(const LocalizerResult& r) {
  Eigen::Matrix<double, 6, 6> c;
  for (int a = 0; a < 6; ++a) {
    for (int b = 0; b < 6; ++b) c(a, b) = r.covariance[static_cast<size_t>(6 * a + b)];
  }
  return c;
}

// Error in the covariance's coordinates (x, y, z, rx, ry, rz): t_true = t + dt,
// R_true = exp([dr]x) R.
Eigen::Matrix<double, 6, 1> poseError(const LocalizerResult& r, const Pose& truth) {
  Eigen::Matrix<double, 6, 1> e;
  e.head<3>() = truth.t - toEigen(r.t);
  e.tail<3>() = so3Log(truth.R * toEigen(r.R).transpose());
  return e;
}

std::unique_ptr<Localizer> makeLocalizer(const TagMap& map, LocalizerOptions opt = LocalizerOptions()) {
  std::unique_ptr<Localizer> loc;
  const Status st = Localizer::create(map, opt, &loc);
  EXPECT_TRUE(st.ok()) << st.toString();
  return loc;
}

// A random pose in the room looking at a wall or down at the floor.
Pose randomCamera(std::mt19937_64& rng) {
  PortableUniform u(-1.0, 1.0);
  // One draw a statement: the order in which a call's arguments are evaluated is unspecified, and
  // GCC takes them right to left on x86-64 and left to right on ARM (a Vec3 of three draws put
  // the same numbers in other coordinates there: every NEES figure then differed).
  const double pz = u(rng);  // z, y, x: the order x86-64's GCC took, so its figures stay
  const double py = u(rng);
  const double px = u(rng);
  const Vec3 position(2.0 * px, 2.0 * py, 1.5 + 0.5 * pz);
  const double yaw = kPi * u(rng);
  const double pitch = u(rng) > 0.6 ? -(50 + 30 * std::fabs(u(rng))) * kDeg : (-10 + 15 * u(rng)) * kDeg;
  Vec3 forward(std::cos(yaw) * std::cos(pitch), std::sin(yaw) * std::cos(pitch), std::sin(pitch));
  Pose p = cameraLooking(position, forward);
  // Some roll, as a drone banks.
  p.R = p.R * Eigen::AngleAxisd(10 * kDeg * u(rng), Vec3::UnitZ()).toRotationMatrix();
  return p;
}

// ---- accuracy on a flight --------------------------------------------------------------------

TEST(Localizer, FlightPositionAndYawAccuracy) {
  const TagMap map = roomMap();
  const CameraIntrinsics cam = testCamera();
  LocalizerOptions opt;
  opt.corner_sigma_px = kNoisePx;
  auto loc = makeLocalizer(map, opt);
  std::mt19937_64 rng(11);
  double sum_pos2 = 0, sum_yaw2 = 0, sum_rot2 = 0, sum_range = 0, sum_rms = 0;
  int frames = 0, tags = 0;
  const int kFrames = 600;
  for (int k = 0; k < kFrames; ++k) {
    // 20 s at 30 Hz: a circle of 1.5 m radius at 1.2-1.8 m height, looking outwards at the
    // walls, the heading swinging +-40 degrees, pitched down 5-25 degrees.
    const double s = static_cast<double>(k) / 30.0;
    const double a = 2 * kPi * s / 20.0;
    const Vec3 position(1.5 * std::cos(a), 1.5 * std::sin(a), 1.5 + 0.3 * std::sin(3 * a));
    const double yaw = a + 40 * kDeg * std::sin(5 * a);
    const double pitch = -(15 + 10 * std::sin(7 * a)) * kDeg;
    const Pose truth =
        cameraLooking(position, Vec3(std::cos(yaw) * std::cos(pitch), std::sin(yaw) * std::cos(pitch), std::sin(pitch)));
    const Frame f = renderFrame(map, truth, cam, kNoisePx, rng);
    if (f.detections.size() < 2) {
      loc->reset();
      continue;
    }
    LocalizerResult r;
    const Status st = loc->localize(f.detections, cam, s, &r);
    ASSERT_TRUE(st.ok()) << "frame " << k << ": " << st.toString();
    EXPECT_TRUE(r.tags_rejected.empty()) << "frame " << k << ": a good tag rejected";
    const Eigen::Matrix<double, 6, 1> e = poseError(r, truth);
    sum_pos2 += e.head<3>().squaredNorm();
    sum_rot2 += e.tail<3>().squaredNorm();
    sum_yaw2 += e(5) * e(5);  // rotation about map z
    sum_range += f.mean_range;
    sum_rms += r.rms_residual_px;
    tags += static_cast<int>(r.tags_used.size());
    ++frames;
  }
  ASSERT_GT(frames, kFrames / 2);
  const double pos_rms = std::sqrt(sum_pos2 / frames);
  const double yaw_rms = std::sqrt(sum_yaw2 / frames) / kDeg;
  const double mean_range = sum_range / frames;
  std::printf("[ localize ] flight: %d frames, %.1f tags a frame, mean range %.2f m, position RMS %.1f mm "
              "(%.2f%% of range), yaw RMS %.3f deg, rotation RMS %.3f deg, residual %.3f px\n",
              frames, static_cast<double>(tags) / frames, mean_range, 1e3 * pos_rms, 100 * pos_rms / mean_range,
              yaw_rms, std::sqrt(sum_rot2 / frames) / kDeg, sum_rms / frames);
  EXPECT_LE(pos_rms, 0.01 * mean_range);
  EXPECT_LE(yaw_rms, 1.0);
}

TEST(Localizer, NoiseFreeCornersGiveTheExactPose) {
  const TagMap map = roomMap();
  const CameraIntrinsics cam = testCamera();
  auto loc = makeLocalizer(map);
  std::mt19937_64 rng(5);
  int n = 0;
  for (int trial = 0; trial < 300 && n < 100; ++trial) {
    const Pose truth = randomCamera(rng);
    const Frame f = renderFrame(map, truth, cam, 0.0, rng);
    if (f.detections.empty()) continue;
    LocalizerResult r;
    loc->reset();
    ASSERT_TRUE(loc->localize(f.detections, cam, 0.0, &r).ok());
    const Eigen::Matrix<double, 6, 1> e = poseError(r, truth);
    // One tag alone may take the other branch (equally exact in the image: both are exact only
    // when the tag is exactly face-on, so the lower residual is the truth here).
    EXPECT_LT(e.head<3>().norm(), 1e-7) << "trial " << trial << ", " << f.detections.size() << " tags";
    EXPECT_LT(e.tail<3>().norm(), 1e-8) << "trial " << trial;
    EXPECT_LT(r.rms_residual_px, 1e-6);
    ++n;
  }
  EXPECT_GE(n, 100);
}

// ---- covariance ------------------------------------------------------------------------------

struct NeesStats {
  int n = 0;
  double mean = 0, median = 0, p99 = 0;
};

// Frames of the NEES tests: 2000; 500 under the sanitizers, where they took 4 minutes (the mean
// NEES of 500 frames is still within about 0.2 of its expectation of 6, far inside the bounds).
#ifdef RAVVEN_SANITIZED
constexpr int kNeesFrames = 500;
#else
constexpr int kNeesFrames = 2000;
#endif

// Mean NEES over kNeesFrames multi-tag frames whose corners get `noise_px`, the Localizer told `nominal_px`.
NeesStats multiTagNees(const LocalizerOptions& opt, double noise_px, uint64_t seed) {
  const TagMap map = roomMap();
  const CameraIntrinsics cam = testCamera();
  auto loc = makeLocalizer(map, opt);
  std::mt19937_64 rng(seed);
  NeesStats st;
  std::vector<double> all;
  for (int trial = 0; trial < 10 * kNeesFrames && st.n < kNeesFrames; ++trial) {
    const Pose truth = randomCamera(rng);
    const Frame f = renderFrame(map, truth, cam, noise_px, rng);
    // Two or more tags: a single tag near face-on is not Gaussian (pose.h), and that case is
    // handled by the ambiguity logic, not by the covariance.
    if (f.detections.size() < 2) continue;
    LocalizerResult r;
    loc->reset();
    EXPECT_TRUE(loc->localize(f.detections, cam, 0.0, &r).ok());
    const Eigen::Matrix<double, 6, 6> P = covarianceOf(r);
    EXPECT_LT((P - P.transpose()).norm(), 1e-12 * P.norm());
    EXPECT_GT(P.ldlt().vectorD().minCoeff(), 0.0);
    const Eigen::Matrix<double, 6, 1> e = poseError(r, truth);
    const double nees = e.dot(P.ldlt().solve(e));
    all.push_back(nees);
    st.mean += nees;
    ++st.n;
  }
  if (st.n == 0) return st;
  std::sort(all.begin(), all.end());
  st.mean /= st.n;
  st.median = all[all.size() / 2];
  st.p99 = all[all.size() * 99 / 100];
  return st;
}

TEST(Localizer, CovarianceIsConsistentNees) {
  LocalizerOptions opt;
  opt.corner_sigma_px = kNoisePx;  // the noise the corners get
  for (bool from_residual : {false, true}) {
    opt.sigma_from_residual = from_residual;
    const NeesStats st = multiTagNees(opt, kNoisePx, 23);
    ASSERT_GE(st.n, kNeesFrames);
    std::printf("[ localize ] NEES over %d multi-tag frames, sigma %s: mean %.3f (6 is exact), median %.3f, 99th %.2f\n",
                st.n, from_residual ? "blended with the residuals" : "fixed", st.mean, st.median, st.p99);
    EXPECT_GT(st.mean, 4.5);
    EXPECT_LT(st.mean, 8.0);
  }
}

// The corners are 4x noisier than the nominal sigma (a blurred frame) or 4x cleaner: with the
// sigma fixed the NEES is off by 16x either way; blended with the residuals (step 6) it stays near
// 6 (within the pull of the prior's 8 coordinates).
TEST(Localizer, ResidualSigmaFollowsTheRealNoise) {
  for (double factor : {4.0, 0.25}) {
    LocalizerOptions opt;
    opt.corner_sigma_px = kNoisePx;
    opt.sigma_from_residual = false;
    const NeesStats fixed = multiTagNees(opt, kNoisePx * factor, 29);
    opt.sigma_from_residual = true;
    const NeesStats blended = multiTagNees(opt, kNoisePx * factor, 29);
    std::printf("[ localize ] corners %.2fx the nominal noise: mean NEES fixed sigma %.2f, blended %.2f\n", factor,
                fixed.mean, blended.mean);
    ASSERT_GE(blended.n, kNeesFrames);
    if (factor > 1) {
      EXPECT_GT(fixed.mean, 40.0);
    } else {
      EXPECT_LT(fixed.mean, 1.0);
    }
    // Measured 11.8 and 2.3: the prior still counts for 8 of the 16 coordinates of a two-tag frame.
    EXPECT_GT(blended.mean, 1.5);
    EXPECT_LT(blended.mean, 15.0);
  }
}

TEST(Localizer, SigmaPriorDofIsChecked) {
  LocalizerOptions opt;
  opt.sigma_prior_dof = -1;
  std::unique_ptr<Localizer> loc;
  EXPECT_FALSE(Localizer::create(roomMap(), opt, &loc).ok());
  opt.sigma_prior_dof = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(Localizer::create(roomMap(), opt, &loc).ok());
}

// ---- outliers --------------------------------------------------------------------------------

// A camera at the room centre looking at the +x wall from 2.5 m: about a dozen wall tags.
Pose wallView() { return cameraLooking(Vec3(1.5, 0.2, 1.5), Vec3(1, 0.1, -0.1)); }

TEST(Localizer, MovedTagIsRejected) {
  const TagMap map = roomMap();
  const CameraIntrinsics cam = testCamera();
  LocalizerOptions opt;
  opt.corner_sigma_px = kNoisePx;
  const Pose truth = wallView();
  std::mt19937_64 rng(3);
  int cases = 0;
  // Moves: 3 cm and 30 cm sideways, 25 cm out of the wall (along the line of sight only the
  // scale changes: 5 cm there moves the corners by < 1 px, and the pose by as little), 8 degrees
  // turned in its plane, 35 degrees tilted (seen face-on, a tilt shows as
  // foreshortening only: 1 - cos).
  struct Move {
    Vec3 dt;
    Vec3 rot;  // in the tag frame, radians
  };
  const std::vector<Move> moves = {{{0.03, 0, 0}, {0, 0, 0}},      {{0.3, 0, 0}, {0, 0, 0}},
                                   {{0, 0, 0.25}, {0, 0, 0}},      {{0, 0, 0}, {0, 0, 8 * kDeg}},
                                   {{0, 0, 0}, {35 * kDeg, 0, 0}}};
  for (const Move& mv : moves) {
    Frame f = renderFrame(map, truth, cam, kNoisePx, rng);
    ASSERT_GE(f.detections.size(), 6u);
    // Move the nearest tag (~2.5 m: 3 cm is ~5 px there): render it from its moved pose instead.
    size_t nearest = 0;
    for (size_t i = 0; i < f.detections.size(); ++i) {
      const auto range = [&](size_t j) { return (tagPose(*map.find(f.detections[j].id)).t - truth.t).norm(); };
      if (range(i) < range(nearest)) nearest = i;
    }
    Detection& victim = f.detections[nearest];
    const MapTag* t = map.find(victim.id);
    Pose moved = tagPose(*t);
    moved.t += moved.R * mv.dt;
    moved.R = moved.R * Eigen::AngleAxisd(mv.rot.norm(), mv.rot.norm() > 0 ? mv.rot.normalized() : Vec3::UnitX())
                            .toRotationMatrix();
    std::array<cv::Point2d, 4> c;
    ASSERT_TRUE(projectTag(*t, moved, truth, cam, 0.1, 10.0, &c));
    PortableNormal noise(0.0, kNoisePx);
    for (size_t k = 0; k < 4; ++k) victim.p[k] = {c[k].x + noise(rng), c[k].y + noise(rng)};
    auto loc = makeLocalizer(map, opt);
    LocalizerResult r;
    ASSERT_TRUE(loc->localize(f.detections, cam, 0.0, &r).ok());
    ASSERT_EQ(r.tags_rejected, std::vector<int>{victim.id}) << "move " << mv.dt.transpose() << " / "
                                                            << mv.rot.transpose();
    EXPECT_EQ(r.tags_used.size(), f.detections.size() - 1);
    const Eigen::Matrix<double, 6, 1> e = poseError(r, truth);
    EXPECT_LT(e.head<3>().norm(), 0.02);
    EXPECT_LT(e.tail<3>().norm(), 0.5 * kDeg);
    for (const LocalizedTag& lt : r.tags) {
      if (lt.id == victim.id) {
        EXPECT_FALSE(lt.used);
        EXPECT_GT(lt.rms_px, opt.max_tag_rms_px);
      }
    }
    ++cases;
  }
  EXPECT_EQ(cases, 5);
}

TEST(Localizer, MisdetectedIdsAndUnknownTagsAreLeftOut) {
  const TagMap map = roomMap();
  const CameraIntrinsics cam = testCamera();
  const Pose truth = wallView();
  std::mt19937_64 rng(8);
  Frame f = renderFrame(map, truth, cam, kNoisePx, rng);
  ASSERT_GE(f.detections.size(), 6u);
  // A map id that is not in view decoded on the corners of another tag (a wrong decode), and an
  // id the map lacks.
  Detection wrong = f.detections[1];
  for (wrong.id = 0;; ++wrong.id) {
    bool visible = false;
    for (const Detection& d : f.detections) visible |= d.id == wrong.id;
    if (!visible) break;
  }
  Detection stranger = f.detections[3];
  stranger.id = 4000;
  f.detections.push_back(wrong);
  f.detections.push_back(stranger);
  auto loc = makeLocalizer(map);
  LocalizerResult r;
  ASSERT_TRUE(loc->localize(f.detections, cam, 0.0, &r).ok());
  EXPECT_EQ(r.tags_rejected, std::vector<int>{wrong.id});
  EXPECT_EQ(r.tags_unknown, std::vector<int>{4000});
  EXPECT_LT(poseError(r, truth).head<3>().norm(), 0.02);
}

TEST(Localizer, HalfTheTagsMovedTogetherStillLeavesAConsistentSet) {
  // Two tags shifted the same way agree with each other but not with the five others: the
  // majority wins, the two are rejected.
  const TagMap map = roomMap();
  const CameraIntrinsics cam = testCamera();
  const Pose truth = wallView();
  std::mt19937_64 rng(9);
  Frame f = renderFrame(map, truth, cam, kNoisePx, rng);
  ASSERT_GE(f.detections.size(), 7u);
  std::vector<int> moved_ids;
  for (size_t i : {0u, 1u}) {
    Detection& d = f.detections[i];
    const MapTag* t = map.find(d.id);
    Pose moved = tagPose(*t);
    moved.t += Vec3(0, 0, 0.25);
    std::array<cv::Point2d, 4> c;
    ASSERT_TRUE(projectTag(*t, moved, truth, cam, 0.1, 10.0, &c));
    for (size_t k = 0; k < 4; ++k) d.p[k] = {c[k].x, c[k].y};
    moved_ids.push_back(d.id);
  }
  std::sort(moved_ids.begin(), moved_ids.end());
  auto loc = makeLocalizer(map);
  LocalizerResult r;
  ASSERT_TRUE(loc->localize(f.detections, cam, 0.0, &r).ok());
  EXPECT_EQ(r.tags_rejected, moved_ids);
  EXPECT_LT(poseError(r, truth).head<3>().norm(), 0.02);
}

// ---- the single-tag ambiguity ----------------------------------------------------------------

// A sequence with one tag seen from `range` metres, the line of sight `off_normal_deg` from the
// tag's normal (drifting by a few degrees). Each frame's two IPPE solutions are labelled by the
// truth: the branch closer to the true pose and the other one; a flip is a frame whose pose sits
// on the other branch than the previous frame's. Counted for the Localizer and for the baseline,
// each frame's lower-residual IPPE solution on its own (pose.h).
struct FlipStats {
  int frames = 0;
  int flips = 0;
  int baseline_flips = 0;
  int distinct = 0;     // frames where the joint fit found two distinct minima
  int by_previous = 0;  // frames where the previous pose chose between them
  double mean_separation_deg = 0;
  double worst_error_deg = 0;
};

FlipStats singleTagSequence(double range, double off_normal_deg, double noise_px, uint64_t seed) {
  TagMap map;
  MapTag t;
  t.id = 7;
  t.size = 0.16;
  t.has_pose = true;
  const Pose tag = tagFacing(Vec3(3, 0, 1.5), Vec3(-1, 0, 0), Vec3(0, 0, 1));
  t.T_map_tag.R = toArray(tag.R);
  t.T_map_tag.t = {tag.t.x(), tag.t.y(), tag.t.z()};
  map.tags.push_back(t);
  const CameraIntrinsics cam = testCamera();
  LocalizerOptions opt;
  opt.corner_sigma_px = noise_px;
  auto loc = makeLocalizer(map, opt);
  std::mt19937_64 rng(seed);
  PortableNormal noise(0.0, noise_px);
  auto dist = [](const Mat3& a, const Mat3& b) { return so3Log(a * b.transpose()).norm(); };
  FlipStats st;
  bool prev_side = false, prev_base_side = false;
  double sum_sep = 0;
  const int kFrames = 900;
  for (int k = 0; k < kFrames; ++k) {
    // 30 s at 30 Hz: the line of sight swings +-3 degrees about its mean, the camera drifts
    // a few cm and turns a little about it.
    const double s = k / 30.0;
    const double az = (off_normal_deg + 3 * std::sin(0.4 * s)) * kDeg;
    const double el = 2 * std::sin(0.25 * s) * kDeg;
    const Vec3 dir(-std::cos(az) * std::cos(el), std::sin(az) * std::cos(el), std::sin(el));  // tag -> camera
    const Vec3 position = tag.t + range * dir + Vec3(0, 0.02 * std::sin(0.7 * s), 0.02 * std::cos(0.5 * s));
    const Vec3 look = (tag.t - position).normalized() + Vec3(0, 0.03 * std::sin(0.3 * s), 0.02 * std::cos(0.35 * s));
    const Pose truth = cameraLooking(position, look);
    std::array<cv::Point2d, 4> c;
    if (!projectTag(t, tag, truth, cam, 0.1, 10.0, &c)) continue;
    Detection d;
    d.id = 7;
    for (size_t i = 0; i < 4; ++i) d.p[i] = {c[i].x + noise(rng), c[i].y + noise(rng)};
    LocalizerResult r;
    if (!loc->localize({d}, cam, s, &r).ok()) continue;
    TagPose tp;
    if (!estimateTagPose(d, cam, t.size, PoseOptions(), &tp).ok()) continue;
    const TagPose ros = toApriltagRosFrame(tp);
    const Mat3 R = toEigen(r.R);
    const Mat3 best = tag.R * toEigen(ros.R).transpose();
    const Mat3 alt = tag.R * toEigen(ros.R_alt).transpose();
    const bool best_is_true = dist(best, truth.R) < dist(alt, truth.R);
    const Mat3& true_branch = best_is_true ? best : alt;
    const Mat3& other_branch = best_is_true ? alt : best;
    const bool side = dist(R, true_branch) < dist(R, other_branch);
    const bool base_side = best_is_true;
    sum_sep += dist(best, alt);
    st.worst_error_deg = std::max(st.worst_error_deg, dist(truth.R, R) / kDeg);
    st.distinct += r.ambiguity > 0;
    st.by_previous += r.chosen_by_previous_pose;
    if (st.frames > 0) {
      st.flips += side != prev_side;
      st.baseline_flips += base_side != prev_base_side;
    }
    prev_side = side;
    prev_base_side = base_side;
    ++st.frames;
  }
  st.mean_separation_deg = st.frames > 0 ? sum_sep / st.frames / kDeg : 0;
  std::printf("[ localize ] single tag at %.1f m, %2.0f deg off its normal, %.2f px noise: %d frames, IPPE branches "
              "%.1f deg apart, %d with two distinct minima, %d chosen by the previous pose; flips %d "
              "(lower-residual IPPE alone: %d), worst error %.2f deg\n",
              range, off_normal_deg, noise_px, st.frames, st.mean_separation_deg, st.distinct, st.by_previous,
              st.flips, st.baseline_flips, st.worst_error_deg);
  return st;
}

TEST(Localizer, FaceOnSingleTagDoesNotFlipBetweenFrames) {
  // Near face-on (pose.h: below ~20 degrees the two branches are within a few sigma of each
  // other) and small noise: two distinct minima in most frames, and the lower residual alone
  // jumps between them dozens of times; the Localizer never does.
  struct Case {
    double range, off_normal_deg, noise_px;
  };
  for (const Case& c : {Case{3.0, 10.0, 0.05}, Case{4.0, 20.0, 0.1}, Case{3.0, 20.0, 0.1}, Case{3.0, 20.0, 0.3}}) {
    const FlipStats st = singleTagSequence(c.range, c.off_normal_deg, c.noise_px, 17);
    EXPECT_GT(st.frames, 800);
    EXPECT_GT(st.distinct, st.frames / 2);
    EXPECT_EQ(st.flips, 0) << c.range << " m, " << c.off_normal_deg << " deg, " << c.noise_px << " px";
    EXPECT_GT(st.baseline_flips, 20) << "the branches do not compete: the case tests nothing";
  }
  // Exactly face-on the two branches are closer than the noise (often one minimum only), so which
  // branch is "true" is itself decided by the noise and flips cannot be avoided frame by frame;
  // there the Localizer must still do better than the lower residual alone.
  const FlipStats st = singleTagSequence(3.0, 0.0, 0.1, 17);
  EXPECT_LT(st.flips, st.baseline_flips);
}

TEST(Localizer, PreviousPoseExpiresAndResets) {
  TagMap map;
  MapTag t;
  t.id = 1;
  t.size = 0.16;
  t.has_pose = true;
  map.tags.push_back(t);
  const CameraIntrinsics cam = testCamera();
  LocalizerOptions opt;
  opt.prior_max_age_s = 0.5;
  auto loc = makeLocalizer(map, opt);
  // Tag at the map origin facing +z; camera 1.5 m above looking down, exactly face-on and
  // noise-free: two equally good branches, the first frame takes the lower residual.
  const Pose truth = cameraLooking(Vec3(0.01, 0.02, 1.5), Vec3(0.001, 0.0, -1));
  std::array<cv::Point2d, 4> c;
  ASSERT_TRUE(projectTag(t, tagPose(t), truth, cam, 0.1, 10, &c));
  Detection d;
  d.id = 1;
  for (size_t i = 0; i < 4; ++i) d.p[i] = {c[i].x, c[i].y};
  LocalizerResult r;
  ASSERT_TRUE(loc->localize({d}, cam, 10.0, &r).ok());
  EXPECT_FALSE(r.chosen_by_previous_pose);
  // Stamps going backwards or too old: the previous pose is not used (nothing to assert on
  // the choice but that it still works and never reports the previous pose's influence).
  ASSERT_TRUE(loc->localize({d}, cam, 5.0, &r).ok());
  EXPECT_FALSE(r.chosen_by_previous_pose);
  ASSERT_TRUE(loc->localize({d}, cam, 100.0, &r).ok());
  EXPECT_FALSE(r.chosen_by_previous_pose);
  loc->reset();
  ASSERT_TRUE(loc->localize({d}, cam, 100.1, &r).ok());
  EXPECT_FALSE(r.chosen_by_previous_pose);
}

// ---- frames ----------------------------------------------------------------------------------

TEST(Localizer, TagFrameMatchesPoseHViaApriltagRosFrame) {
  // tagCornersInTagFrame (apriltag_ros frame) projected with a known T_camera_tag, then pose.h's
  // estimateTagPose + toApriltagRosFrame, must give that T_camera_tag back.
  const CameraIntrinsics cam = testCamera();
  const Mat3 R_ct = Eigen::AngleAxisd(kPi, Vec3::UnitX()).toRotationMatrix() *
                    Eigen::AngleAxisd(0.4, Vec3(0.3, 1, 0.2).normalized()).toRotationMatrix();
  const Vec3 t_ct(0.1, -0.05, 1.2);
  const auto corners = tagCornersInTagFrame(0.16);
  std::vector<cv::Point3d> pts;
  for (const auto& q : corners) {
    const Vec3 X = R_ct * Vec3(q[0], q[1], q[2]) + t_ct;
    pts.emplace_back(X.x(), X.y(), X.z());
  }
  std::vector<cv::Point2d> img;
  cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), cv::Matx33d(cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1),
                    cam.dist, img);
  Detection d;
  for (size_t i = 0; i < 4; ++i) d.p[i] = {img[i].x, img[i].y};
  TagPose tp;
  ASSERT_TRUE(estimateTagPose(d, cam, 0.16, PoseOptions(), &tp).ok());
  const TagPose ros = toApriltagRosFrame(tp);
  EXPECT_LT(so3Log(toEigen(ros.R) * R_ct.transpose()).norm(), 1e-8);
  EXPECT_LT((toEigen(ros.t) - t_ct).norm(), 1e-8);
}

// ---- bad input -------------------------------------------------------------------------------

TEST(Localizer, BadInputIsAnErrorNeverACrash) {
  const TagMap map = roomMap();
  const CameraIntrinsics cam = testCamera();
  std::unique_ptr<Localizer> loc;
  // Options and maps.
  LocalizerOptions bad;
  bad.corner_sigma_px = 0;
  EXPECT_FALSE(Localizer::create(map, bad, &loc).ok());
  bad = LocalizerOptions();
  bad.init_gate_px = 1.0;  // below max_tag_rms_px
  EXPECT_FALSE(Localizer::create(map, bad, &loc).ok());
  bad = LocalizerOptions();
  bad.branch_switch_evidence = 0;
  EXPECT_FALSE(Localizer::create(map, bad, &loc).ok());
  bad = LocalizerOptions();
  bad.branch_evidence_decay = 1.0;
  EXPECT_FALSE(Localizer::create(map, bad, &loc).ok());
  bad = LocalizerOptions();
  bad.max_iterations = 0;
  EXPECT_FALSE(Localizer::create(map, bad, &loc).ok());
  TagMap no_pose;
  MapTag t;
  t.id = 1;
  t.size = 0.1;
  no_pose.tags.push_back(t);
  EXPECT_FALSE(Localizer::create(no_pose, LocalizerOptions(), &loc).ok());
  EXPECT_FALSE(Localizer::create(map, LocalizerOptions(), nullptr).ok());

  ASSERT_TRUE(Localizer::create(map, LocalizerOptions(), &loc).ok());
  std::mt19937_64 rng(1);
  const Frame f = renderFrame(map, wallView(), cam, kNoisePx, rng);
  ASSERT_FALSE(f.detections.empty());
  LocalizerResult r;
  r.rms_residual_px = -1;
  EXPECT_FALSE(loc->localize(f.detections, cam, 0.0, nullptr).ok());
  CameraIntrinsics nan_cam = cam;
  nan_cam.fx = std::nan("");
  EXPECT_FALSE(loc->localize(f.detections, nan_cam, 0.0, &r).ok());
  CameraIntrinsics zero_cam = cam;
  zero_cam.fy = 0;
  EXPECT_FALSE(loc->localize(f.detections, zero_cam, 0.0, &r).ok());
  EXPECT_FALSE(loc->localize({}, cam, 0.0, &r).ok());
  Detection unknown;
  unknown.id = 99999;
  EXPECT_FALSE(loc->localize({unknown}, cam, 0.0, &r).ok());
  // Garbage corners on a map id: NaN, all equal, collinear, huge.
  for (int kind = 0; kind < 4; ++kind) {
    Detection g;
    g.id = 3;
    for (size_t i = 0; i < 4; ++i) {
      const double v = static_cast<double>(i);
      if (kind == 0) g.p[i] = {std::nan(""), 1.0};
      if (kind == 1) g.p[i] = {100.0, 100.0};
      if (kind == 2) g.p[i] = {10.0 * v, 10.0 * v};
      if (kind == 3) g.p[i] = {1e300 * v, -1e300};
    }
    EXPECT_FALSE(loc->localize({g}, cam, 0.0, &r).ok()) << "kind " << kind;
    // With good tags beside it, the garbage is rejected and the frame still localizes.
    std::vector<Detection> dets = f.detections;
    dets.push_back(g);
    const Status st = loc->localize(dets, cam, 0.0, &r);
    EXPECT_TRUE(st.ok()) << "kind " << kind << ": " << st.toString();
    EXPECT_NE(std::find(r.tags_rejected.begin(), r.tags_rejected.end(), 3), r.tags_rejected.end()) << "kind " << kind;
  }
  EXPECT_EQ(r.tags_used.size(), f.detections.size());
}

}  // namespace
}  // namespace ravven_tag
