// Stage 9 `localize`: joint PnP over every visible map tag, outlier rejection, covariance and the
// single-tag ambiguity (include/ravven_tag/localizer.h has the method; docs/design.md "Localize").
#include "rotation_math.h"
#include "ravven_tag/localizer.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Dense>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "ravven_tag/pose.h"

namespace ravven_tag {
namespace {

using rotation_math::Mat3;
using rotation_math::Vec3;
using rotation_math::skew;
using rotation_math::toArray;
using rotation_math::toMat3;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat6 = Eigen::Matrix<double, 6, 6>;

constexpr double kInf = std::numeric_limits<double>::infinity();
// As pose.cpp: residuals below this are rounding; keeps the ratio of two perfect fits at 1.
constexpr double kAmbiguityEpsPx = 1e-6;
// Two LM minima closer than this (rotation, radians; translation relative to the range) are the
// same minimum: the other IPPE branch converged back into the best one.
constexpr double kSameMinimumRad = 2e-3;
constexpr double kSameMinimumRelative = 1e-3;
// A camera-frame depth below this (metres) is "behind the camera" for the residuals.
constexpr double kMinDepthM = 1e-6;

// T_map_camera.
struct CameraPose {
  Mat3 R = Mat3::Identity();
  Vec3 t = Vec3::Zero();
};

// One detection of a placed map tag: its corners in map and in the image.
struct Observation {
  int id = -1;
  size_t detection_index = 0;
  std::array<Vec3, 4> X;             // corners in map
  std::array<Eigen::Vector2d, 4> u;  // detected corners, pixels (distorted)
  Vec3 centre = Vec3::Zero();        // tag centre in map
  int hypotheses = 0;                // 0 or 2 (pose.h's two IPPE solutions)
  std::array<CameraPose, 2> hypothesis;
};

double rotationAngle(const Mat3& a, const Mat3& b) {
  const double c = 0.5 * ((a * b.transpose()).trace() - 1.0);
  return std::acos(std::max(-1.0, std::min(1.0, c)));
}

// The camera model of one call: OpenCV's K and plumb-bob D.
struct Camera {
  cv::Matx33d K;
  cv::Mat D;
};

// Residuals (projection - detection), 8 per observation, and optionally the Jacobian w.r.t.
// (dt, dr): t' = t + dt, R' = exp([dr]x) R. With X_c = R^T (X - t):
//   dX_c/ddt = -R^T,  dX_c/ddr = R^T [X - t]x,
// and d pixel / dX_c from cv::projectPoints of X_c with rvec = tvec = 0 (its tvec columns).
// False when a corner falls behind the camera or anything is not finite.
bool residuals(const std::vector<const Observation*>& obs, const CameraPose& p, const Camera& cam,
               Eigen::VectorXd* r, Eigen::MatrixXd* J) {
  const size_t n = obs.size() * 4;
  std::vector<cv::Point3d> pts(n);
  const Mat3 Rt = p.R.transpose();
  for (size_t i = 0; i < obs.size(); ++i) {
    for (size_t k = 0; k < 4; ++k) {
      const Vec3 xc = Rt * (obs[i]->X[k] - p.t);
      if (!(xc.z() > kMinDepthM)) return false;
      pts[4 * i + k] = cv::Point3d(xc.x(), xc.y(), xc.z());
    }
  }
  std::vector<cv::Point2d> img;
  cv::Mat jac;
  if (J != nullptr) {
    cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), cam.K, cam.D, img, jac);
  } else {
    cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), cam.K, cam.D, img);
  }
  r->resize(static_cast<Eigen::Index>(2 * n));
  if (J != nullptr) J->resize(static_cast<Eigen::Index>(2 * n), 6);
  for (size_t i = 0; i < obs.size(); ++i) {
    for (size_t k = 0; k < 4; ++k) {
      const size_t j = 4 * i + k;
      const auto row = static_cast<Eigen::Index>(2 * j);
      (*r)(row) = img[j].x - obs[i]->u[k].x();
      (*r)(row + 1) = img[j].y - obs[i]->u[k].y();
      if (J == nullptr) continue;
      Eigen::Matrix<double, 2, 3> dp_dx;
      for (int a = 0; a < 2; ++a) {
        for (int b = 0; b < 3; ++b) dp_dx(a, b) = jac.at<double>(static_cast<int>(row) + a, 3 + b);
      }
      J->block<2, 3>(row, 0) = -dp_dx * Rt;
      J->block<2, 3>(row, 3) = dp_dx * Rt * skew(obs[i]->X[k] - p.t);
    }
  }
  return r->allFinite() && (J == nullptr || J->allFinite());
}

// RMS corner residual of each observation at pose p (infinite when it cannot be projected).
std::vector<double> tagRms(const std::vector<Observation>& obs, const CameraPose& p, const Camera& cam) {
  std::vector<double> out(obs.size(), kInf);
  for (size_t i = 0; i < obs.size(); ++i) {
    Eigen::VectorXd r;
    if (residuals({&obs[i]}, p, cam, &r, nullptr)) out[i] = std::sqrt(r.squaredNorm() / 4.0);
  }
  return out;
}

CameraPose applyStep(const CameraPose& p, const Vec6& dx) {
  CameraPose q;
  q.t = p.t + dx.head<3>();
  q.R = toMat3(rodriguesToRotation({dx(3), dx(4), dx(5)})) * p.R;
  return q;
}

// Levenberg-Marquardt from *p over the observations; returns the iterations taken, -1 when the
// start itself cannot be evaluated. *p is left at the best pose found.
int refine(const std::vector<const Observation*>& obs, int max_iterations, const Camera& cam, CameraPose* p) {
  Eigen::VectorXd r;
  Eigen::MatrixXd J;
  if (obs.empty() || !residuals(obs, *p, cam, &r, &J)) return -1;
  double cost = r.squaredNorm();
  double lambda = 1e-3;
  int it = 0;
  for (; it < max_iterations; ++it) {
    const Mat6 H = J.transpose() * J;
    const Vec6 g = J.transpose() * r;
    Mat6 A = H;
    // Marquardt's scaling (the diagonal), floored so a direction the data does not see still
    // gets damped.
    for (int d = 0; d < 6; ++d) A(d, d) += lambda * std::max(H(d, d), 1e-9);
    const Vec6 dx = -A.ldlt().solve(g);
    if (!dx.allFinite()) break;
    const CameraPose q = applyStep(*p, dx);
    Eigen::VectorXd rq;
    Eigen::MatrixXd Jq;
    if (residuals(obs, q, cam, &rq, &Jq) && rq.squaredNorm() < cost) {
      const double previous = cost;
      *p = q;
      r = rq;
      J = Jq;
      cost = rq.squaredNorm();
      lambda = std::max(lambda * 0.1, 1e-12);
      if (dx.norm() < 1e-12 || previous - cost < 1e-14 * (1.0 + previous)) break;
    } else {
      lambda *= 10.0;
      if (lambda > 1e10) break;
    }
  }
  return it + 1;
}

double rmsOver(const std::vector<const Observation*>& obs, const CameraPose& p, const Camera& cam) {
  Eigen::VectorXd r;
  if (obs.empty() || !residuals(obs, p, cam, &r, nullptr)) return kInf;
  return std::sqrt(r.squaredNorm() / static_cast<double>(4 * obs.size()));
}

// The hypothesis (observation, branch) that explains the chosen observations best: the
// truncated-quadratic score of localizer.h step 2; ties go to the lower own residual.
bool bestHypothesis(const std::vector<Observation>& obs, const std::vector<bool>& among, double gate,
                    const Camera& cam, size_t* best_obs, int* best_branch) {
  double best_score = kInf;
  double best_own = kInf;
  bool found = false;
  for (size_t i = 0; i < obs.size(); ++i) {
    if (!among[i]) continue;
    for (int b = 0; b < obs[i].hypotheses; ++b) {
      const std::vector<double> rms = tagRms(obs, obs[i].hypothesis[static_cast<size_t>(b)], cam);
      double score = 0;
      for (size_t j = 0; j < obs.size(); ++j) {
        if (among[j]) score += std::min(rms[j] * rms[j], gate * gate);
      }
      const double own = rms[i];
      if (score < best_score || (score == best_score && own < best_own)) {
        best_score = score;
        best_own = own;
        *best_obs = i;
        *best_branch = b;
        found = true;
      }
    }
  }
  return found;
}

std::vector<const Observation*> subset(const std::vector<Observation>& obs, const std::vector<bool>& in) {
  std::vector<const Observation*> out;
  for (size_t i = 0; i < obs.size(); ++i) {
    if (in[i]) out.push_back(&obs[i]);
  }
  return out;
}

Status invalid(const std::string& msg) { return Status::Error(StatusCode::kInvalidArgument, msg); }

Camera cameraOf(const CameraIntrinsics& intrinsics) {
  Camera cam;
  cam.K = cv::Matx33d(intrinsics.fx, 0, intrinsics.cx, 0, intrinsics.fy, intrinsics.cy, 0, 0, 1);
  cam.D = cv::Mat(1, 5, CV_64F);
  for (int i = 0; i < 5; ++i) cam.D.at<double>(0, i) = intrinsics.dist[static_cast<size_t>(i)];
  return cam;
}

// Observations of placed map tags, with their two IPPE hypotheses each; the ids of the other
// detections go to `unknown` (sorted).
std::vector<Observation> observationsOf(const std::vector<Detection>& detections, const TagMap& map,
                                        const CameraIntrinsics& intrinsics, std::vector<int>* unknown) {
  std::vector<Observation> obs;
  for (size_t d = 0; d < detections.size(); ++d) {
    const Detection& det = detections[d];
    const MapTag* tag = map.find(det.id);
    if (tag == nullptr || !tag->has_pose) {
      unknown->push_back(det.id);
      continue;
    }
    Observation o;
    o.id = det.id;
    o.detection_index = d;
    const Mat3 R_mt = toMat3(tag->T_map_tag.R);
    const Vec3 t_mt(tag->T_map_tag.t[0], tag->T_map_tag.t[1], tag->T_map_tag.t[2]);
    const auto corners = tagCornersInTagFrame(tag->size);
    for (size_t k = 0; k < 4; ++k) {
      o.X[k] = R_mt * Vec3(corners[k][0], corners[k][1], corners[k][2]) + t_mt;
      o.u[k] = Eigen::Vector2d(det.p[k].x, det.p[k].y);
    }
    o.centre = t_mt;
    TagPose pose;
    if (estimateTagPose(det, intrinsics, tag->size, PoseOptions(), &pose).ok()) {
      // pose.h's tag frame -> apriltag_ros's (the map's), then T_map_camera = T_map_tag T_tag_camera.
      const TagPose ros = toApriltagRosFrame(pose);
      const std::array<std::array<double, 9>, 2> Rs = {ros.R, ros.R_alt};
      const std::array<std::array<double, 3>, 2> ts = {ros.t, ros.t_alt};
      for (size_t b = 0; b < 2; ++b) {
        const Mat3 R_ct = toMat3(Rs[b]);
        const Vec3 t_ct(ts[b][0], ts[b][1], ts[b][2]);
        o.hypothesis[b].R = R_mt * R_ct.transpose();
        o.hypothesis[b].t = t_mt - o.hypothesis[b].R * t_ct;
      }
      o.hypotheses = 2;
    }
    obs.push_back(o);
  }
  std::sort(unknown->begin(), unknown->end());
  return obs;
}

// True when every chosen observation's RMS is within `thr`.
bool explainsAll(const std::vector<double>& rms, const std::vector<bool>& in, double thr) {
  for (size_t i = 0; i < rms.size(); ++i) {
    if (in[i] && !(rms[i] <= thr)) return false;
  }
  return true;
}

// Outlier phase (localizer.h step 4): from the best single-tag hypothesis, drop the worst tag
// over `max_tag_rms_px` or readmit those under it, refitting after each change. `in`: the tags
// the fit uses; `p`: the pose over them. False with the reason in `why` when none is left.
bool selectInliers(const std::vector<Observation>& obs, const Camera& cam, const LocalizerOptions& options,
                   CameraPose* p_out, std::vector<bool>* in_out, int* iterations, std::string* why) {
  const size_t n = obs.size();
  const double thr = options.max_tag_rms_px;
  std::vector<bool> all(n, true);
  size_t h_obs = 0;
  int h_branch = 0;
  if (!bestHypothesis(obs, all, options.init_gate_px, cam, &h_obs, &h_branch)) {
    *why = "Localizer::localize: no tag gave a single-tag pose";
    return false;
  }
  CameraPose p = obs[h_obs].hypothesis[static_cast<size_t>(h_branch)];
  std::vector<double> rms = tagRms(obs, p, cam);
  std::vector<bool> in(n, false);
  for (size_t i = 0; i < n; ++i) in[i] = rms[i] < options.init_gate_px;
  in[h_obs] = true;
  *iterations += std::max(0, refine(subset(obs, in), options.max_iterations, cam, &p));
  for (size_t round = 0; round < 2 * n + 2; ++round) {
    rms = tagRms(obs, p, cam);
    size_t worst = n;
    bool readmit = false;
    for (size_t i = 0; i < n; ++i) {
      if (in[i] && !(rms[i] <= thr) && (worst == n || !(rms[i] <= rms[worst]))) worst = i;
      if (!in[i] && rms[i] <= thr) readmit = true;
    }
    if (worst != n) {
      in[worst] = false;
    } else if (readmit) {
      for (size_t i = 0; i < n; ++i) {
        if (rms[i] <= thr) in[i] = true;
      }
    } else {
      break;
    }
    if (std::none_of(in.begin(), in.end(), [](bool b) { return b; })) break;
    *iterations += std::max(0, refine(subset(obs, in), options.max_iterations, cam, &p));
  }
  rms = tagRms(obs, p, cam);
  if (subset(obs, in).empty() || !explainsAll(rms, in, thr)) {
    *why = "Localizer::localize: every map tag was rejected (no pose explains any tag within " +
           std::to_string(thr) + " px)";
    return false;
  }
  *p_out = p;
  *in_out = std::move(in);
  return true;
}

// Final phase over the tags used (localizer.h step 5): both branches of the best hypothesis among
// them, refined, against the outlier phase's pose `p`; minima[0] the better (RMS over `used`).
void finalMinima(const std::vector<Observation>& obs, const std::vector<bool>& in,
                 const std::vector<const Observation*>& used, const CameraPose& p, const Camera& cam,
                 const LocalizerOptions& options, std::array<CameraPose, 2>* minima,
                 std::array<double, 2>* minima_rms, int* iterations) {
  *minima_rms = {kInf, kInf};
  size_t h_obs = 0;
  int h_branch = 0;
  if (bestHypothesis(obs, in, options.init_gate_px, cam, &h_obs, &h_branch)) {
    for (size_t b = 0; b < 2; ++b) {
      CameraPose q = obs[h_obs].hypothesis[b == 0 ? static_cast<size_t>(h_branch) : static_cast<size_t>(1 - h_branch)];
      *iterations += std::max(0, refine(used, options.max_iterations, cam, &q));
      const bool explains = explainsAll(tagRms(obs, q, cam), in, options.max_tag_rms_px);
      (*minima)[b] = q;
      (*minima_rms)[b] = explains ? rmsOver(used, q, cam) : kInf;
    }
  }
  // The outlier phase's pose competes too (the hypotheses may all have failed to refine).
  const double p_rms = rmsOver(used, p, cam);
  if (!((*minima_rms)[0] <= p_rms * (1.0 + 1e-9) + 1e-12)) {
    (*minima)[0] = p;
    (*minima_rms)[0] = p_rms;
  }
  if ((*minima_rms)[1] < (*minima_rms)[0]) {
    std::swap((*minima)[0], (*minima)[1]);
    std::swap((*minima_rms)[0], (*minima_rms)[1]);
  }
}

// What the branch choice of step 5 reads of the previous frame.
struct BranchPrior {
  bool valid = false;  // a previous pose, young enough
  Mat3 R = Mat3::Identity();
  Vec3 t = Vec3::Zero();
  double evidence = 0;  // the previous frame's branch evidence
};

// Which of two distinct minima to report (0 or 1), from this frame's likelihood ratio and the
// decayed evidence of the frames before (`*evidence`: the evidence this frame ends on).
int chooseBranch(const std::array<CameraPose, 2>& minima, const std::array<double, 2>& minima_rms,
                 size_t used_count, double range, const BranchPrior& prior, const LocalizerOptions& options,
                 double* evidence) {
  // Log-likelihood ratio of the two minima under Gaussian corner noise: sum r^2 / (2 sigma^2).
  const double sigma2 = options.corner_sigma_px * options.corner_sigma_px;
  const double corners = 4.0 * static_cast<double>(used_count);
  const double llr = (minima_rms[1] * minima_rms[1] - minima_rms[0] * minima_rms[0]) * corners / (2.0 * sigma2);
  const double cap = 2.0 * options.branch_switch_evidence;
  if (!prior.valid) {
    *evidence = std::min(cap, llr);
    return 0;
  }
  // Which minimum continues the previous frame's branch (the poses move little between frames,
  // the two branches are far apart)?
  double dist[2];
  for (size_t b = 0; b < 2; ++b) {
    dist[b] = rotationAngle(minima[b].R, prior.R) + (minima[b].t - prior.t).norm() / range;
  }
  const int current = dist[1] < dist[0] ? 1 : 0;
  // Evidence for the current branch: the decayed history plus this frame's ratio; switch only
  // when it has turned clearly against it.
  const double frame_llr = current == 0 ? llr : -llr;
  *evidence = std::max(-cap, std::min(cap, options.branch_evidence_decay * prior.evidence + frame_llr));
  int chosen = current;
  if (*evidence < -options.branch_switch_evidence) {
    chosen = 1 - current;
    *evidence = -*evidence;
  }
  return chosen;
}

// Covariance: sigma^2 (J^T J)^-1 through the SVD of J (no squaring of its condition number);
// also the pose, sigma and RMS of `res`.
bool finishResult(const std::vector<const Observation*>& used, const CameraPose& best, const Camera& cam,
                  const LocalizerOptions& options, LocalizerResult* res, std::string* why) {
  Eigen::VectorXd r;
  Eigen::MatrixXd J;
  if (!residuals(used, best, cam, &r, &J)) {
    *why = "Localizer::localize: final pose not finite";
    return false;
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(J, Eigen::ComputeThinV);
  const Eigen::VectorXd sv = svd.singularValues();
  if (sv.size() != 6 || !sv.allFinite() || !(sv(5) > sv(0) * 1e-12)) {
    *why = "Localizer::localize: singular Jacobian";
    return false;
  }
  double sigma = options.corner_sigma_px;
  if (options.sigma_from_residual) {
    const double nu0 = options.sigma_prior_dof;
    const double dof = nu0 + static_cast<double>(r.size()) - 6.0;
    if (dof > 0) sigma = std::sqrt((nu0 * sigma * sigma + r.squaredNorm()) / dof);
  }
  res->sigma_px = sigma;
  const Eigen::MatrixXd V = svd.matrixV();
  const Mat6 cov = sigma * sigma * V * sv.cwiseAbs2().cwiseInverse().asDiagonal() * V.transpose();
  for (int a = 0; a < 6; ++a) {
    for (int b = 0; b < 6; ++b) res->covariance[static_cast<size_t>(6 * a + b)] = 0.5 * (cov(a, b) + cov(b, a));
  }
  res->R = toArray(best.R);
  res->t = {best.t.x(), best.t.y(), best.t.z()};
  res->rms_residual_px = std::sqrt(r.squaredNorm() / static_cast<double>(r.size() / 2));
  return true;
}

}  // namespace

Status Localizer::create(const TagMap& map, const LocalizerOptions& options, std::unique_ptr<Localizer>* out) {
  if (out == nullptr) return invalid("Localizer::create: null output");
  const LocalizerOptions& o = options;
  if (!std::isfinite(o.corner_sigma_px) || !(o.corner_sigma_px > 0)) {
    return invalid("Localizer::create: corner_sigma_px must be finite and > 0");
  }
  if (!std::isfinite(o.sigma_prior_dof) || !(o.sigma_prior_dof >= 0)) {
    return invalid("Localizer::create: sigma_prior_dof must be finite and >= 0");
  }
  if (!std::isfinite(o.max_tag_rms_px) || !(o.max_tag_rms_px > 0)) {
    return invalid("Localizer::create: max_tag_rms_px must be finite and > 0");
  }
  if (!std::isfinite(o.init_gate_px) || !(o.init_gate_px >= o.max_tag_rms_px)) {
    return invalid("Localizer::create: init_gate_px must be finite and >= max_tag_rms_px");
  }
  if (!std::isfinite(o.branch_switch_evidence) || !(o.branch_switch_evidence > 0)) {
    return invalid("Localizer::create: branch_switch_evidence must be finite and > 0");
  }
  if (!(o.branch_evidence_decay >= 0 && o.branch_evidence_decay < 1)) {
    return invalid("Localizer::create: branch_evidence_decay must be in [0, 1)");
  }
  if (std::isnan(o.prior_max_age_s)) return invalid("Localizer::create: prior_max_age_s is NaN");
  if (o.max_iterations < 1) return invalid("Localizer::create: max_iterations must be >= 1");
  if (map.localizableCount() == 0) return invalid("Localizer::create: the tag map has no tag with a pose");
  out->reset(new Localizer(map, options));
  return Status::Ok();
}

void Localizer::reset() {
  has_previous_ = false;
  branch_evidence_ = 0;
}

Status Localizer::localize(const std::vector<Detection>& detections, const CameraIntrinsics& intrinsics,
                           double stamp_s, LocalizerResult* out) {
  if (out == nullptr) return invalid("Localizer::localize: null output");
  const double intr[4] = {intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy};
  for (double v : intr) {
    if (!std::isfinite(v)) return invalid("Localizer::localize: intrinsics not finite");
  }
  for (double v : intrinsics.dist) {
    if (!std::isfinite(v)) return invalid("Localizer::localize: distortion not finite");
  }
  if (!intrinsics.valid()) return invalid("Localizer::localize: fx and fy must be > 0");

  LocalizerResult res;
  // The branch evidence of localizer.h step 5, for the minimum this frame ends on.
  double evidence = 0;
  try {
    const Camera cam = cameraOf(intrinsics);
    const std::vector<Observation> obs = observationsOf(detections, map_, intrinsics, &res.tags_unknown);
    if (obs.empty()) return invalid("Localizer::localize: no detection of a placed map tag");
    const size_t n = obs.size();

    std::string why;
    CameraPose p;
    std::vector<bool> in;
    int iterations = 0;
    if (!selectInliers(obs, cam, options_, &p, &in, &iterations, &why)) return invalid(why);
    const std::vector<const Observation*> used = subset(obs, in);

    std::array<CameraPose, 2> minima;
    std::array<double, 2> minima_rms;
    finalMinima(obs, in, used, p, cam, options_, &minima, &minima_rms, &iterations);
    double range = 0;
    for (const Observation* o : used) range += (o->centre - minima[0].t).norm();
    range = std::max(range / static_cast<double>(used.size()), 1e-3);
    const bool distinct = std::isfinite(minima_rms[1]) &&
                          (rotationAngle(minima[0].R, minima[1].R) > kSameMinimumRad ||
                           (minima[0].t - minima[1].t).norm() > kSameMinimumRelative * range);
    int chosen = 0;
    if (distinct) {
      BranchPrior prior;
      prior.valid = has_previous_;
      if (prior.valid && options_.prior_max_age_s > 0 && std::isfinite(stamp_s)) {
        prior.valid = stamp_s >= previous_stamp_s_ && stamp_s - previous_stamp_s_ <= options_.prior_max_age_s;
      }
      prior.R = toMat3(previous_.R);
      prior.t = Vec3(previous_.t[0], previous_.t[1], previous_.t[2]);
      prior.evidence = branch_evidence_;
      res.ambiguity = (minima_rms[0] + kAmbiguityEpsPx) / (minima_rms[1] + kAmbiguityEpsPx);
      chosen = chooseBranch(minima, minima_rms, used.size(), range, prior, options_, &evidence);
      res.chosen_by_previous_pose = chosen != 0;
      const CameraPose& other = minima[static_cast<size_t>(1 - chosen)];
      res.R_alt = toArray(other.R);
      res.t_alt = {other.t.x(), other.t.y(), other.t.z()};
    }
    const CameraPose& best = minima[static_cast<size_t>(chosen)];
    if (!finishResult(used, best, cam, options_, &res, &why)) return invalid(why);
    res.iterations = iterations;
    const std::vector<double> rms = tagRms(obs, best, cam);
    for (size_t i = 0; i < n; ++i) {
      LocalizedTag t;
      t.id = obs[i].id;
      t.detection_index = obs[i].detection_index;
      t.rms_px = rms[i];
      t.used = in[i];
      res.tags.push_back(t);
      (in[i] ? res.tags_used : res.tags_rejected).push_back(obs[i].id);
    }
    std::sort(res.tags_used.begin(), res.tags_used.end());
    std::sort(res.tags_rejected.begin(), res.tags_rejected.end());
  } catch (const cv::Exception&) {
    return invalid("Localizer::localize: OpenCV error in the projection");
  } catch (const std::exception&) {
    return invalid("Localizer::localize: error in the fit");
  }

  has_previous_ = true;
  previous_.R = res.R;
  previous_.t = res.t;
  previous_stamp_s_ = std::isfinite(stamp_s) ? stamp_s : previous_stamp_s_;
  branch_evidence_ = evidence;
  *out = std::move(res);
  return Status::Ok();
}

}  // namespace ravven_tag
