// Stage 8 `pose`: IPPE-square pose of one tag from its corners, both solutions, ambiguity and
// covariance (docs/design.md "Pose"; conventions in include/ravven_tag/pose.h).
#include "ravven_tag/pose.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Dense>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

namespace ravven_tag {
namespace {

// A tag smaller than this (after undistortion) carries no usable pose; the detector never
// reports one, so this only rejects garbage.
constexpr double kMinQuadAreaPx2 = 1.0;
// Reprojection errors below this are rounding, not fit: it keeps the ambiguity of two perfect
// fits (a noise-free face-on tag) at 1 instead of 0/0.
constexpr double kAmbiguityEpsPx = 1e-6;
// Newton polishing of cv::undistortPoints (see undistortCorners).
constexpr int kUndistortNewtonSteps = 10;
constexpr double kUndistortTolPx = 1e-10;

bool allFinite(const double* v, int n) {
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(v[i])) return false;
  }
  return true;
}

bool hasDistortion(const CameraIntrinsics& cam) {
  for (double d : cam.dist) {
    if (d != 0.0) return true;
  }
  return false;
}

cv::Matx33d cameraMatrix(const CameraIntrinsics& cam) {
  return cv::Matx33d(cam.fx, 0.0, cam.cx, 0.0, cam.fy, cam.cy, 0.0, 0.0, 1.0);
}

cv::Mat distCoeffs(const CameraIntrinsics& cam) {
  cv::Mat d(1, 5, CV_64F);
  for (int i = 0; i < 5; ++i) d.at<double>(0, i) = cam.dist[static_cast<size_t>(i)];
  return d;
}

// Object points in the order of Detection::p and of SOLVEPNP_IPPE_SQUARE (pose.h).
std::vector<cv::Point3d> objectPoints(double s) {
  const double h = 0.5 * s;
  return {{-h, h, 0.0}, {h, h, 0.0}, {h, -h, 0.0}, {-h, -h, 0.0}};
}

// Signed area and strict convexity of a quadrilateral (either winding: a tag seen from behind
// winds the other way and is still a valid rigid pose).
bool convexQuad(const std::vector<cv::Point2d>& q, double* area) {
  double a = 0.0;
  int positive = 0, negative = 0;
  for (int i = 0; i < 4; ++i) {
    const cv::Point2d& p0 = q[static_cast<size_t>(i)];
    const cv::Point2d& p1 = q[static_cast<size_t>((i + 1) % 4)];
    const cv::Point2d& p2 = q[static_cast<size_t>((i + 2) % 4)];
    a += p0.x * p1.y - p1.x * p0.y;
    const double cross = (p1.x - p0.x) * (p2.y - p1.y) - (p1.y - p0.y) * (p2.x - p1.x);
    if (cross > 0) ++positive;
    if (cross < 0) ++negative;
  }
  *area = 0.5 * std::fabs(a);
  return positive == 4 || negative == 4;
}

// Distorted pixel of a normalised point (x, y) and its 2x2 Jacobian, through cv::projectPoints
// of the camera-frame point (x, y, 1) with rvec = tvec = 0: d pixel / d tvec[0..1] is then
// exactly d pixel / d(x, y). (OpenCV's own distortion model, not a retyped copy.)
void distortNormalised(const cv::Point2d& xy, const cv::Matx33d& K, const cv::Mat& D,
                       cv::Point2d* px, cv::Matx22d* jac) {
  std::vector<cv::Point3d> pt{{xy.x, xy.y, 1.0}};
  std::vector<cv::Point2d> img;
  cv::Mat J;
  cv::projectPoints(pt, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, D, img, J);
  *px = img[0];
  // Columns of J: rvec (3), tvec (3), f (2), c (2), dist.
  *jac = cv::Matx22d(J.at<double>(0, 3), J.at<double>(0, 4), J.at<double>(1, 3), J.at<double>(1, 4));
}

// Undistorted pixel coordinates (P = K) of the corners. cv::undistortPoints' fixed-point
// iteration stops after a handful of steps and, with strong barrel distortion near the image
// edge, is off by up to tenths of a pixel; a few Newton steps on the forward model
// (distortNormalised) bring it to the 1e-10 px the noise-free tests need.
bool undistortCorners(const std::vector<cv::Point2d>& px, const CameraIntrinsics& cam,
                      std::vector<cv::Point2d>* und) {
  if (!hasDistortion(cam)) {
    *und = px;
    return true;
  }
  const cv::Matx33d K = cameraMatrix(cam);
  const cv::Mat D = distCoeffs(cam);
  std::vector<cv::Point2d> norm;
  cv::undistortPoints(px, norm, K, D, cv::noArray(), cv::noArray(),
                      cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-12));
  und->resize(px.size());
  for (size_t i = 0; i < px.size(); ++i) {
    cv::Point2d xy = norm[i];
    if (!std::isfinite(xy.x) || !std::isfinite(xy.y)) return false;
    for (int it = 0; it < kUndistortNewtonSteps; ++it) {
      cv::Point2d p;
      cv::Matx22d J;
      distortNormalised(xy, K, D, &p, &J);
      const cv::Vec2d r(px[i].x - p.x, px[i].y - p.y);
      if (std::hypot(r[0], r[1]) < kUndistortTolPx) break;
      const double det = J(0, 0) * J(1, 1) - J(0, 1) * J(1, 0);
      if (!(std::fabs(det) > 0)) break;
      xy.x += (J(1, 1) * r[0] - J(0, 1) * r[1]) / det;
      xy.y += (-J(1, 0) * r[0] + J(0, 0) * r[1]) / det;
    }
    (*und)[i] = cv::Point2d(xy.x * cam.fx + cam.cx, xy.y * cam.fy + cam.cy);
  }
  return true;
}

// One IPPE solution in the turned tag frame of solveInTurnedFrame (rvec, tvec), with its RMS
// reprojection error on the distorted image, pixels.
struct Solution {
  cv::Vec3d rvec;
  cv::Vec3d tvec;
  double rms = 0.0;
};

// Quarter turns of the tag frame about its z axis that bring the tag's image roll near 0.
//
// Why: OpenCV's IPPE hands its rotations out as Rodrigues vectors, and its matrix -> vector
// conversion loses ~1e-4 rad near 180 degrees (measured: a tag facing the camera upside down
// came back 1.35e-4 rad off from noise-free corners). Feeding the corners shifted by k
// (corner i -> i + k) makes IPPE solve for the frame turned by -k * 90 degrees about z
// (object point i + k = Rz(-90 deg)^k object point i), whose rotation, for any tag that shows
// its printed face, stays well below 180 degrees; the exact turn is put back as a matrix.
int quarterTurns(const std::vector<cv::Point2d>& und) {
  // The tag's x axis in the image: from the middle of edge p0-p3 to the middle of p1-p2.
  const double dx = und[1].x + und[2].x - und[0].x - und[3].x;
  const double dy = und[1].y + und[2].y - und[0].y - und[3].y;
  const long k = std::lround(std::atan2(dy, dx) / (0.5 * 3.14159265358979323846));
  return static_cast<int>(((k % 4) + 4) % 4);
}

// R' Rz(k * 90 deg), exactly (the cosines and sines are 0 and +-1).
std::array<double, 9> untwist(const std::array<double, 9>& Rp, int k) {
  static const int kCos[4] = {1, 0, -1, 0};
  static const int kSin[4] = {0, 1, 0, -1};
  const double c = kCos[k], s = kSin[k];
  std::array<double, 9> R{};
  for (int r = 0; r < 3; ++r) {
    const double a = Rp[static_cast<size_t>(3 * r)], b = Rp[static_cast<size_t>(3 * r + 1)];
    R[static_cast<size_t>(3 * r)] = a * c + b * s;
    R[static_cast<size_t>(3 * r + 1)] = -a * s + b * c;
    R[static_cast<size_t>(3 * r + 2)] = Rp[static_cast<size_t>(3 * r + 2)];
  }
  return R;
}

std::vector<cv::Point2d> shifted(const std::vector<cv::Point2d>& p, int k) {
  std::vector<cv::Point2d> out(4);
  for (size_t i = 0; i < 4; ++i) out[i] = p[(i + static_cast<size_t>(k)) % 4];
  return out;
}

std::array<double, 9> rotationArray(const cv::Vec3d& rvec) {
  return rodriguesToRotation({rvec[0], rvec[1], rvec[2]});
}

// A camera without distortion (all coefficients 0): the pixel of camera-frame point (x, y, z),
// in cv::projectPoints' order of operations (x times 1/z, then f and c; its distortion terms are
// then exact ones and zeros). Why not cv::projectPoints: its set-up costs ~25 K instructions a
// call, which was half of the pose stage on a frame of 30 tags.
cv::Point2d pinholePixel(const cv::Matx33d& K, double x, double y, double z) {
  const double iz = z != 0 ? 1.0 / z : 1.0;
  return {x * iz * K(0, 0) + K(0, 2), y * iz * K(1, 1) + K(1, 2)};
}

// D empty: a camera without distortion (estimateTagPose), projected by pinholePixel.
double rmsError(const std::vector<cv::Point3d>& obj, const std::vector<cv::Point2d>& px,
                const Solution& s, const cv::Matx33d& K, const cv::Mat& D) {
  std::vector<cv::Point2d> proj;
  if (D.empty()) {
    const std::array<double, 9> R = rotationArray(s.rvec);
    for (const cv::Point3d& p : obj) {
      proj.push_back(pinholePixel(K, R[0] * p.x + R[1] * p.y + R[2] * p.z + s.tvec[0],
                                  R[3] * p.x + R[4] * p.y + R[5] * p.z + s.tvec[1],
                                  R[6] * p.x + R[7] * p.y + R[8] * p.z + s.tvec[2]));
    }
  } else {
    cv::projectPoints(obj, s.rvec, s.tvec, K, D, proj);
  }
  double sum = 0.0;
  for (size_t i = 0; i < px.size(); ++i) {
    const double dx = proj[i].x - px[i].x, dy = proj[i].y - px[i].y;
    sum += dx * dx + dy * dy;
  }
  return std::sqrt(sum / static_cast<double>(px.size()));
}

// 8x6 Jacobian of the distorted reprojections w.r.t. (dtheta, dt), R' = exp([dtheta]x) R,
// t' = t + dt. With X = R P + t in the camera frame, dX/ddtheta = -[R P]x and dX/ddt = I; the
// projection's d pixel / dX comes from cv::projectPoints of X with rvec = tvec = 0 (its tvec
// columns are d pixel / dX), or for an empty D (no distortion) from the pinhole model.
bool reprojectionJacobian(const std::vector<cv::Point3d>& obj, const std::array<double, 9>& R,
                          const cv::Vec3d& t, const cv::Matx33d& K, const cv::Mat& D,
                          Eigen::Matrix<double, 8, 6>* J) {
  const bool pinhole = D.empty();
  std::vector<cv::Point3d> cam_pts(obj.size());
  std::vector<Eigen::Vector3d> rp(obj.size());
  for (size_t i = 0; i < obj.size(); ++i) {
    const Eigen::Vector3d p(obj[i].x, obj[i].y, obj[i].z);
    Eigen::Matrix3d Rm;
    Rm << R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8];
    rp[i] = Rm * p;
    cam_pts[i] = cv::Point3d(rp[i].x() + t[0], rp[i].y() + t[1], rp[i].z() + t[2]);
    if (!(cam_pts[i].z > 0)) return false;
  }
  std::vector<cv::Point2d> img;
  cv::Mat jac;
  if (!pinhole) cv::projectPoints(cam_pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, D, img, jac);
  for (size_t i = 0; i < obj.size(); ++i) {
    Eigen::Matrix<double, 2, 3> dp_dx;
    if (pinhole) {
      // d (f x / z + c) / d (x, y, z), and the same for y.
      const cv::Point3d& X = cam_pts[i];
      const double iz = 1.0 / X.z;
      dp_dx << K(0, 0) * iz, 0, -K(0, 0) * X.x * iz * iz, 0, K(1, 1) * iz, -K(1, 1) * X.y * iz * iz;
    } else {
      for (int r = 0; r < 2; ++r) {
        for (int c = 0; c < 3; ++c) dp_dx(r, c) = jac.at<double>(static_cast<int>(2 * i) + r, 3 + c);
      }
    }
    Eigen::Matrix3d skew;
    const Eigen::Vector3d& v = rp[i];
    skew << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
    J->block<2, 3>(static_cast<int>(2 * i), 0) = -dp_dx * skew;
    J->block<2, 3>(static_cast<int>(2 * i), 3) = dp_dx;
  }
  return J->allFinite();
}

Status invalid(const char* msg) { return Status::Error(StatusCode::kInvalidArgument, msg); }

}  // namespace

Status estimateTagPose(const Detection& det, const CameraIntrinsics& cam, double tag_size_m,
                       const PoseOptions& opt, TagPose* out) {
  if (out == nullptr) return invalid("estimateTagPose: null output");
  if (!std::isfinite(tag_size_m) || !(tag_size_m > 0)) {
    return invalid("estimateTagPose: tag size must be finite and > 0");
  }
  const double intr[4] = {cam.fx, cam.fy, cam.cx, cam.cy};
  if (!allFinite(intr, 4) || !allFinite(cam.dist.data(), 5) || !cam.valid()) {
    return invalid("estimateTagPose: invalid intrinsics (fx, fy must be > 0, all finite)");
  }
  if (!std::isfinite(opt.corner_sigma_px) || !(opt.corner_sigma_px > 0) ||
      !std::isfinite(opt.min_sigma_px) || !(opt.min_sigma_px > 0) ||
      opt.refine_max_iterations < 1) {
    return invalid("estimateTagPose: invalid options (sigmas must be > 0, iterations >= 1)");
  }
  std::vector<cv::Point2d> px(4);
  for (size_t i = 0; i < 4; ++i) {
    if (!std::isfinite(det.p[i].x) || !std::isfinite(det.p[i].y)) {
      return invalid("estimateTagPose: corner not finite");
    }
    px[i] = cv::Point2d(det.p[i].x, det.p[i].y);
  }

  const cv::Matx33d K = cameraMatrix(cam);
  // Empty without distortion: the reprojections then take the pinhole model (rmsError).
  const cv::Mat D = hasDistortion(cam) ? distCoeffs(cam) : cv::Mat();
  const std::vector<cv::Point3d> obj = objectPoints(tag_size_m);
  std::vector<Solution> sols;
  std::array<double, 36> covariance{};
  int turns = 0;
  try {
    std::vector<cv::Point2d> und;
    if (!undistortCorners(px, cam, &und)) return invalid("estimateTagPose: undistortion failed");
    double area = 0.0;
    if (!convexQuad(und, &area) || !(area >= kMinQuadAreaPx2)) {
      return invalid("estimateTagPose: degenerate or non-convex corners");
    }

    // Everything up to the covariance is solved in the tag frame turned by k quarter turns
    // (see quarterTurns); px_k and und_k are the corners in the matching order.
    turns = quarterTurns(und);
    const std::vector<cv::Point2d> px_k = shifted(px, turns);
    const std::vector<cv::Point2d> und_k = shifted(und, turns);
    std::vector<cv::Mat> rvecs, tvecs;
    const int n = cv::solvePnPGeneric(obj, und_k, K, cv::noArray(), rvecs, tvecs, false,
                                      cv::SOLVEPNP_IPPE_SQUARE);
    for (int i = 0; i < n && i < static_cast<int>(rvecs.size()) && i < static_cast<int>(tvecs.size()); ++i) {
      Solution s;
      cv::Mat r, t;
      rvecs[static_cast<size_t>(i)].convertTo(r, CV_64F);
      tvecs[static_cast<size_t>(i)].convertTo(t, CV_64F);
      if (r.total() != 3 || t.total() != 3) continue;
      s.rvec = cv::Vec3d(r.ptr<double>()[0], r.ptr<double>()[1], r.ptr<double>()[2]);
      s.tvec = cv::Vec3d(t.ptr<double>()[0], t.ptr<double>()[1], t.ptr<double>()[2]);
      if (!allFinite(s.rvec.val, 3) || !allFinite(s.tvec.val, 3)) continue;
      s.rms = rmsError(obj, px_k, s, K, D);
      if (!std::isfinite(s.rms)) continue;
      sols.push_back(s);
    }
    if (sols.empty()) return invalid("estimateTagPose: PnP solver found no solution");
    std::stable_sort(sols.begin(), sols.end(),
                     [](const Solution& a, const Solution& b) { return a.rms < b.rms; });
    if (opt.refine) {
      // The best branch only, on the original corners with the distortion: the least-squares
      // fit in the image the corners were measured in (IPPE fitted the undistorted ones).
      // Refining the other branch too would often pull it into the best one's basin, leaving two
      // equal solutions that read as "fully ambiguous" when the opposite is true; IPPE's second
      // solution is the honest competitor.
      Solution r = sols[0];
      cv::solvePnPRefineLM(obj, px_k, K, D, r.rvec, r.tvec,
                           cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS,
                                            opt.refine_max_iterations, 1e-12));
      if (allFinite(r.rvec.val, 3) && allFinite(r.tvec.val, 3)) {
        r.rms = rmsError(obj, px_k, r, K, D);
        if (std::isfinite(r.rms) && r.rms <= sols[0].rms) sols[0] = r;
      }
    }
    if (!(sols[0].tvec[2] > 0)) return invalid("estimateTagPose: solution behind the camera");

    // Covariance of the best solution.
    Eigen::Matrix<double, 8, 6> J;
    if (!reprojectionJacobian(obj, untwist(rotationArray(sols[0].rvec), turns), sols[0].tvec, K, D, &J)) {
      return invalid("estimateTagPose: Jacobian not finite");
    }
    double sigma = opt.corner_sigma_px;
    if (opt.sigma_from_residual) {
      // 8 residuals, 6 parameters: sum r^2 / 2 (rms^2 is sum / 4).
      sigma = std::max(opt.min_sigma_px, std::sqrt(sols[0].rms * sols[0].rms * 4.0 / 2.0));
    }
    // (J^T J)^-1 = V S^-2 V^T from the SVD of J itself: no squaring of its condition number
    // (a small, far tag's J is badly conditioned).
    const Eigen::JacobiSVD<Eigen::Matrix<double, 8, 6>> svd(J, Eigen::ComputeFullV);
    const Eigen::Matrix<double, 6, 1> sv = svd.singularValues();  // descending
    if (!sv.allFinite() || !(sv(5) > sv(0) * 1e-12)) return invalid("estimateTagPose: singular Jacobian");
    const Eigen::Matrix<double, 6, 6> V = svd.matrixV();
    const Eigen::Matrix<double, 6, 6> cov =
        sigma * sigma * V * sv.cwiseAbs2().cwiseInverse().asDiagonal() * V.transpose();
    for (int r = 0; r < 6; ++r) {
      for (int c = 0; c < 6; ++c) covariance[static_cast<size_t>(6 * r + c)] = 0.5 * (cov(r, c) + cov(c, r));
    }
  } catch (const cv::Exception&) {
    return invalid("estimateTagPose: OpenCV error in the PnP solver");
  } catch (const std::exception&) {
    return invalid("estimateTagPose: error in the PnP solver");
  }

  const Solution& best = sols[0];
  const Solution& alt = sols.size() > 1 ? sols[1] : sols[0];
  TagPose pose;
  pose.R = untwist(rotationArray(best.rvec), turns);
  pose.t = {best.tvec[0], best.tvec[1], best.tvec[2]};
  pose.reprojection_error = best.rms;
  pose.R_alt = untwist(rotationArray(alt.rvec), turns);
  pose.t_alt = {alt.tvec[0], alt.tvec[1], alt.tvec[2]};
  pose.reprojection_error_alt = alt.rms;
  // One solution only (never seen with IPPE): nothing tells it apart, report it as ambiguous.
  pose.ambiguity = sols.size() > 1 ? (best.rms + kAmbiguityEpsPx) / (alt.rms + kAmbiguityEpsPx) : 1.0;
  pose.covariance = covariance;
  *out = pose;
  return Status::Ok();
}

std::array<double, 4> rotationToQuaternion(const std::array<double, 9>& R) {
  // Shepperd's method: start from the largest of 4w^2, 4x^2, 4y^2, 4z^2 so the division is by a
  // number >= 1/2 (no loss of precision near 180 degrees).
  const double m00 = R[0], m01 = R[1], m02 = R[2];
  const double m10 = R[3], m11 = R[4], m12 = R[5];
  const double m20 = R[6], m21 = R[7], m22 = R[8];
  const double tr = m00 + m11 + m22;
  double x, y, z, w;
  if (tr >= m00 && tr >= m11 && tr >= m22) {
    const double s = 2.0 * std::sqrt(std::max(0.0, 1.0 + tr));
    w = 0.25 * s;
    x = (m21 - m12) / s;
    y = (m02 - m20) / s;
    z = (m10 - m01) / s;
  } else if (m00 >= m11 && m00 >= m22) {
    const double s = 2.0 * std::sqrt(std::max(0.0, 1.0 + m00 - m11 - m22));
    w = (m21 - m12) / s;
    x = 0.25 * s;
    y = (m01 + m10) / s;
    z = (m02 + m20) / s;
  } else if (m11 >= m22) {
    const double s = 2.0 * std::sqrt(std::max(0.0, 1.0 + m11 - m00 - m22));
    w = (m02 - m20) / s;
    x = (m01 + m10) / s;
    y = 0.25 * s;
    z = (m12 + m21) / s;
  } else {
    const double s = 2.0 * std::sqrt(std::max(0.0, 1.0 + m22 - m00 - m11));
    w = (m10 - m01) / s;
    x = (m02 + m20) / s;
    y = (m12 + m21) / s;
    z = 0.25 * s;
  }
  const double n = std::sqrt(x * x + y * y + z * z + w * w);
  if (!(n > 0)) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    return {nan, nan, nan, nan};
  }
  // q and -q are the same rotation; w >= 0 makes the answer unique (but for w == 0).
  const double sign = w < 0 ? -1.0 : 1.0;
  return {sign * x / n, sign * y / n, sign * z / n, sign * w / n};
}

std::array<double, 9> rodriguesToRotation(const std::array<double, 3>& r) {
  const double theta2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
  const double theta = std::sqrt(theta2);
  // R = I + a [r]x + b [r]x^2 with a = sin(t)/t, b = (1 - cos(t))/t^2; Taylor series below
  // 1e-4 rad, where the closed forms lose digits.
  double a, b;
  if (theta < 1e-4) {
    a = 1.0 - theta2 / 6.0;
    b = 0.5 - theta2 / 24.0;
  } else {
    a = std::sin(theta) / theta;
    b = (1.0 - std::cos(theta)) / theta2;
  }
  const double x = r[0], y = r[1], z = r[2];
  // [r]x^2 = r r^T - theta^2 I.
  return {1.0 + b * (x * x - theta2), -a * z + b * x * y,           a * y + b * x * z,
          a * z + b * x * y,           1.0 + b * (y * y - theta2), -a * x + b * y * z,
          -a * y + b * x * z,          a * x + b * y * z,           1.0 + b * (z * z - theta2)};
}

TagPose toApriltagRosFrame(const TagPose& pose) {
  TagPose out = pose;
  for (int r = 0; r < 3; ++r) {
    for (int c = 1; c < 3; ++c) {
      out.R[static_cast<size_t>(3 * r + c)] = -pose.R[static_cast<size_t>(3 * r + c)];
      out.R_alt[static_cast<size_t>(3 * r + c)] = -pose.R_alt[static_cast<size_t>(3 * r + c)];
    }
  }
  return out;
}

}  // namespace ravven_tag
