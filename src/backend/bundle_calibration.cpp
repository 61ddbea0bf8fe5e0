// Stage 9 `localize`, offline: bundle layout calibration (include/ravven_tag/bundle_calibration.h
// has the method; the layout is apriltag_ros's `tag_bundles`).
#include "rotation_math.h"
#include "ravven_tag/bundle_calibration.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <set>
#include <sstream>

#include <Eigen/Dense>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "ravven_tag/localizer.h"
#include "ravven_tag/pose.h"

namespace ravven_tag {
namespace {

using rotation_math::Mat3;
using rotation_math::Vec3;
using rotation_math::skew;
using rotation_math::toArray;
using rotation_math::toMat3;
using Vec2 = Eigen::Vector2d;

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kMinDepthM = 1e-6;
// The Localizer that gives the initial camera poses must not reject tags for the initial
// layout's errors (a few pixels): its thresholds are opened wide.
constexpr double kInitLocalizerGatePx = 100.0;

struct Pose {
  Mat3 R = Mat3::Identity();
  Vec3 t = Vec3::Zero();
};

RigidTransform toTransform(const Pose& p) {
  RigidTransform T;
  T.R = toArray(p.R);
  T.t = {p.t.x(), p.t.y(), p.t.z()};
  return T;
}

Pose compose(const Pose& a, const Pose& b) { return Pose{a.R * b.R, a.R * b.t + a.t}; }
Pose inverse(const Pose& a) { return Pose{a.R.transpose(), -(a.R.transpose() * a.t)}; }

Mat3 expSo3(const Vec3& w) { return toMat3(rodriguesToRotation({w.x(), w.y(), w.z()})); }

double rotationAngle(const Mat3& a, const Mat3& b) {
  const double c = 0.5 * ((a * b.transpose()).trace() - 1.0);
  return std::acos(std::max(-1.0, std::min(1.0, c)));
}

// One tag seen in one frame.
struct Observation {
  size_t frame = 0;  // index into the usable frames
  int id = -1;
  std::array<Vec2, 4> u;
  bool has_pose = false;
  Pose T_camera_tag;  // single-tag IPPE, apriltag_ros tag frame
  bool active = true;
  Detection det;
};

// The unknowns of the adjustment and their slots in the parameter vector.
struct Problem {
  std::vector<Pose> cameras;               // T_camera_master per usable frame
  std::map<int, Pose> tags;                // T_master_tag
  std::map<int, double> sizes;
  int master = -1;
  std::vector<int> camera_slot;            // -1: frame not in the adjustment
  std::map<int, int> tag_slot;             // -1 for the master
  int unknowns = 0;
};

struct Camera {
  cv::Matx33d K;
  cv::Mat D;
};

void assignSlots(const std::vector<Observation>& obs, Problem* pb) {
  pb->camera_slot.assign(pb->cameras.size(), -1);
  pb->tag_slot.clear();
  int next = 0;
  for (const Observation& o : obs) {
    if (!o.active) continue;
    if (pb->camera_slot[o.frame] < 0) {
      pb->camera_slot[o.frame] = next;
      next += 6;
    }
  }
  for (const Observation& o : obs) {
    if (!o.active || pb->tag_slot.count(o.id)) continue;
    if (o.id == pb->master) {
      pb->tag_slot[o.id] = -1;
    } else {
      pb->tag_slot[o.id] = next;
      next += 6;
    }
  }
  pb->unknowns = next;
}

// Residuals of the active observations (8 each, in order) and, optionally, per observation the
// Jacobian blocks w.r.t. its camera (dt, dr) and its tag (dt, dr). With Y = R_t P + t_t (master
// frame) and X = R_c Y + t_c (camera frame), left perturbations R' = exp([w]x) R, t' = t + v:
//   dX/dv_c = I, dX/dw_c = -[R_c Y]x,  dX/dv_t = R_c, dX/dw_t = -R_c [R_t P]x.
bool evaluate(const std::vector<Observation>& obs, const Problem& pb, const Camera& cam, Eigen::VectorXd* r,
              std::vector<Eigen::Matrix<double, 8, 6>>* Jc, std::vector<Eigen::Matrix<double, 8, 6>>* Jt,
              std::vector<size_t>* index) {
  std::vector<cv::Point3d> pts;
  std::vector<Vec3> Ys, RtPs;
  index->clear();
  for (size_t i = 0; i < obs.size(); ++i) {
    const Observation& o = obs[i];
    if (!o.active) continue;
    index->push_back(i);
    const Pose& c = pb.cameras[o.frame];
    const Pose& t = pb.tags.at(o.id);
    const auto corners = tagCornersInTagFrame(pb.sizes.at(o.id));
    for (size_t k = 0; k < 4; ++k) {
      const Vec3 P(corners[k][0], corners[k][1], corners[k][2]);
      const Vec3 RtP = t.R * P;
      const Vec3 Y = RtP + t.t;
      const Vec3 X = c.R * Y + c.t;
      if (!(X.z() > kMinDepthM)) return false;
      pts.emplace_back(X.x(), X.y(), X.z());
      Ys.push_back(Y);
      RtPs.push_back(RtP);
    }
  }
  if (pts.empty()) return false;
  std::vector<cv::Point2d> img;
  cv::Mat jac;
  const bool want_j = Jc != nullptr;
  if (want_j) {
    cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), cam.K, cam.D, img, jac);
    Jc->resize(index->size());
    Jt->resize(index->size());
  } else {
    cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), cam.K, cam.D, img);
  }
  r->resize(static_cast<Eigen::Index>(2 * pts.size()));
  for (size_t m = 0; m < index->size(); ++m) {
    const Observation& o = obs[(*index)[m]];
    const Pose& c = pb.cameras[o.frame];
    for (size_t k = 0; k < 4; ++k) {
      const size_t j = 4 * m + k;
      const auto row = static_cast<Eigen::Index>(2 * j);
      (*r)(row) = img[j].x - o.u[k].x();
      (*r)(row + 1) = img[j].y - o.u[k].y();
      if (!want_j) continue;
      Eigen::Matrix<double, 2, 3> dp;
      for (int a = 0; a < 2; ++a) {
        for (int b = 0; b < 3; ++b) dp(a, b) = jac.at<double>(static_cast<int>(row) + a, 3 + b);
      }
      const int lr = static_cast<int>(2 * k);
      (*Jc)[m].block<2, 3>(lr, 0) = dp;
      (*Jc)[m].block<2, 3>(lr, 3) = -dp * skew(c.R * Ys[j]);
      (*Jt)[m].block<2, 3>(lr, 0) = dp * c.R;
      (*Jt)[m].block<2, 3>(lr, 3) = -dp * c.R * skew(RtPs[j]);
    }
  }
  return r->allFinite();
}

// Dense normal equations H = J^T J, g = J^T r from the per-observation blocks.
void normalEquations(const std::vector<Observation>& obs, const Problem& pb, const Eigen::VectorXd& r,
                     const std::vector<Eigen::Matrix<double, 8, 6>>& Jc,
                     const std::vector<Eigen::Matrix<double, 8, 6>>& Jt, const std::vector<size_t>& index,
                     Eigen::MatrixXd* H, Eigen::VectorXd* g) {
  H->setZero(pb.unknowns, pb.unknowns);
  g->setZero(pb.unknowns);
  for (size_t m = 0; m < index.size(); ++m) {
    const Observation& o = obs[index[m]];
    const int cs = pb.camera_slot[o.frame];
    const int ts = pb.tag_slot.at(o.id);
    const Eigen::Matrix<double, 8, 1> rm = r.segment<8>(static_cast<Eigen::Index>(8 * m));
    H->block<6, 6>(cs, cs) += Jc[m].transpose() * Jc[m];
    g->segment<6>(cs) += Jc[m].transpose() * rm;
    if (ts < 0) continue;
    H->block<6, 6>(ts, ts) += Jt[m].transpose() * Jt[m];
    g->segment<6>(ts) += Jt[m].transpose() * rm;
    const Eigen::Matrix<double, 6, 6> cross = Jc[m].transpose() * Jt[m];
    H->block<6, 6>(cs, ts) += cross;
    H->block<6, 6>(ts, cs) += cross.transpose();
  }
}

Problem applyStep(const Problem& pb, const Eigen::VectorXd& dx) {
  Problem q = pb;
  for (size_t f = 0; f < q.cameras.size(); ++f) {
    const int s = pb.camera_slot[f];
    if (s < 0) continue;
    q.cameras[f].t += dx.segment<3>(s);
    q.cameras[f].R = expSo3(dx.segment<3>(s + 3)) * q.cameras[f].R;
  }
  for (const auto& kv : pb.tag_slot) {
    if (kv.second < 0) continue;
    Pose& t = q.tags[kv.first];
    t.t += dx.segment<3>(kv.second);
    t.R = expSo3(dx.segment<3>(kv.second + 3)) * t.R;
  }
  return q;
}

// Levenberg-Marquardt over all unknowns; returns the iterations, -1 if the start is invalid.
int adjust(const std::vector<Observation>& obs, const Camera& cam, int max_iterations, Problem* pb) {
  assignSlots(obs, pb);
  Eigen::VectorXd r;
  std::vector<Eigen::Matrix<double, 8, 6>> Jc, Jt;
  std::vector<size_t> index;
  if (!evaluate(obs, *pb, cam, &r, &Jc, &Jt, &index)) return -1;
  double cost = r.squaredNorm();
  double lambda = 1e-4;
  Eigen::MatrixXd H;
  Eigen::VectorXd g;
  normalEquations(obs, *pb, r, Jc, Jt, index, &H, &g);
  int it = 0;
  for (; it < max_iterations; ++it) {
    Eigen::MatrixXd A = H;
    for (int d = 0; d < pb->unknowns; ++d) A(d, d) += lambda * std::max(H(d, d), 1e-9);
    const Eigen::VectorXd dx = -A.ldlt().solve(g);
    if (!dx.allFinite()) break;
    const Problem q = applyStep(*pb, dx);
    Eigen::VectorXd rq;
    std::vector<Eigen::Matrix<double, 8, 6>> Jcq, Jtq;
    std::vector<size_t> iq;
    if (evaluate(obs, q, cam, &rq, &Jcq, &Jtq, &iq) && rq.squaredNorm() < cost) {
      const double previous = cost;
      *pb = q;
      r = rq;
      cost = rq.squaredNorm();
      normalEquations(obs, *pb, r, Jcq, Jtq, iq, &H, &g);
      lambda = std::max(lambda * 0.1, 1e-12);
      if (dx.norm() < 1e-12 || previous - cost < 1e-14 * (1.0 + previous)) break;
    } else {
      lambda *= 10.0;
      if (lambda > 1e10) break;
    }
  }
  return it + 1;
}

// RMS residual of each observation (infinite when inactive or not projectable).
std::vector<double> observationRms(const std::vector<Observation>& obs, const Problem& pb, const Camera& cam) {
  std::vector<double> out(obs.size(), kInf);
  Eigen::VectorXd r;
  std::vector<size_t> index;
  if (!evaluate(obs, pb, cam, &r, nullptr, nullptr, &index)) return out;
  for (size_t m = 0; m < index.size(); ++m) {
    out[index[m]] = std::sqrt(r.segment<8>(static_cast<Eigen::Index>(8 * m)).squaredNorm() / 4.0);
  }
  return out;
}

// The estimate with the smallest summed distance to the others (localizer-free, robust to a
// minority of wrong IPPE branches). Distance: angle + translation / scale.
Pose medoid(const std::vector<Pose>& v, double scale) {
  size_t best = 0;
  double best_sum = kInf;
  for (size_t i = 0; i < v.size(); ++i) {
    double s = 0;
    for (size_t j = 0; j < v.size(); ++j) {
      s += rotationAngle(v[i].R, v[j].R) + (v[i].t - v[j].t).norm() / scale;
    }
    if (s < best_sum) {
      best_sum = s;
      best = i;
    }
  }
  return v[best];
}

Status invalid(const std::string& msg) { return Status::Error(StatusCode::kInvalidArgument, msg); }


// The size of tag `id` (options' table, else the default; 0: unsized, not used).
double tagSizeOf(const BundleCalibrationOptions& o, int id) {
  auto it = o.tag_sizes.find(id);
  if (it != o.tag_sizes.end()) return it->second;
  return o.default_tag_size > 0 ? o.default_tag_size : 0.0;
}

// Usable frames: at least min_tags_per_frame sized tags, each id once (an id seen twice in one
// image is a misdetection of one of them; neither can be trusted). Their observations go to
// `obs` (frame = the index into `usable`), the indices of the frames into `usable`.
void usableObservations(const std::vector<std::vector<Detection>>& frames, const CameraIntrinsics& intrinsics,
                        const BundleCalibrationOptions& o, std::vector<Observation>* obs,
                        std::vector<size_t>* usable) {
  for (size_t f = 0; f < frames.size(); ++f) {
    std::map<int, int> count;
    for (const Detection& d : frames[f]) {
      if (tagSizeOf(o, d.id) > 0) ++count[d.id];
    }
    std::vector<const Detection*> keep;
    for (const Detection& d : frames[f]) {
      bool finite_corners = true;
      for (const Point2d& p : d.p) finite_corners &= std::isfinite(p.x) && std::isfinite(p.y);
      if (tagSizeOf(o, d.id) > 0 && count[d.id] == 1 && finite_corners) keep.push_back(&d);
    }
    if (static_cast<int>(keep.size()) < o.min_tags_per_frame) continue;
    for (const Detection* d : keep) {
      Observation ob;
      ob.frame = usable->size();
      ob.id = d->id;
      ob.det = *d;
      for (size_t k = 0; k < 4; ++k) ob.u[k] = Vec2(d->p[k].x, d->p[k].y);
      TagPose pose;
      if (estimateTagPose(*d, intrinsics, tagSizeOf(o, d->id), PoseOptions(), &pose).ok()) {
        const TagPose ros = toApriltagRosFrame(pose);
        ob.T_camera_tag = Pose{toMat3(ros.R), Vec3(ros.t[0], ros.t[1], ros.t[2])};
        ob.has_pose = true;
      }
      obs->push_back(ob);
    }
    usable->push_back(f);
  }
}

// Initial layout (header step 2): outwards from the master over the co-visibility graph, each
// new tag at the medoid of its estimates through the tags already placed.
Status initialLayout(const std::map<size_t, std::vector<const Observation*>>& by_frame, const std::set<int>& ids,
                     Problem* pb) {
  pb->tags[pb->master] = Pose();
  for (;;) {
    std::map<int, std::vector<Pose>> estimates;
    for (const auto& kv : by_frame) {
      for (const Observation* a : kv.second) {
        if (!a->has_pose || !pb->tags.count(a->id)) continue;
        for (const Observation* b : kv.second) {
          if (!b->has_pose || pb->tags.count(b->id)) continue;
          estimates[b->id].push_back(compose(compose(pb->tags[a->id], inverse(a->T_camera_tag)), b->T_camera_tag));
        }
      }
    }
    if (estimates.empty()) break;
    auto most = std::max_element(estimates.begin(), estimates.end(), [](const auto& x, const auto& y) {
      return x.second.size() < y.second.size();
    });
    pb->tags[most->first] = medoid(most->second, pb->sizes[most->first]);
  }
  for (int id : ids) {
    if (!pb->tags.count(id)) {
      return invalid("calibrateBundle: tag " + std::to_string(id) +
                     " is connected to the master by no chain of frames with valid poses");
    }
  }
  return Status::Ok();
}

// Initial camera poses (header step 3): the Localizer on the initial layout; the observations of
// a frame it cannot place are set inactive.
Status initialCameras(const std::map<size_t, std::vector<const Observation*>>& by_frame, size_t frames,
                      const CameraIntrinsics& intrinsics, Problem* pb, std::vector<Observation>* obs) {
  TagMap layout;
  for (const auto& kv : pb->tags) {
    MapTag t;
    t.id = kv.first;
    t.size = pb->sizes[kv.first];
    t.has_pose = true;
    t.T_map_tag = toTransform(kv.second);
    layout.tags.push_back(t);
  }
  LocalizerOptions lo;
  lo.max_tag_rms_px = kInitLocalizerGatePx;
  lo.init_gate_px = kInitLocalizerGatePx;
  std::unique_ptr<Localizer> localizer;
  Status s = Localizer::create(layout, lo, &localizer);
  if (!s.ok()) return s;
  pb->cameras.assign(frames, Pose());
  std::vector<bool> camera_ok(frames, false);
  for (const auto& kv : by_frame) {
    std::vector<Detection> dets;
    for (const Observation* ob : kv.second) dets.push_back(ob->det);
    LocalizerResult lr;
    if (localizer->localize(dets, intrinsics, std::numeric_limits<double>::quiet_NaN(), &lr).ok()) {
      pb->cameras[kv.first] = inverse(Pose{toMat3(lr.R), Vec3(lr.t[0], lr.t[1], lr.t[2])});
      camera_ok[kv.first] = true;
    }
    localizer->reset();
  }
  for (Observation& ob : *obs) {
    if (!camera_ok[ob.frame]) ob.active = false;
  }
  return Status::Ok();
}

// Adjustment, dropping inconsistent observations between rounds (header steps 4, 5), then the
// check that every tag and the master keep consistent observations.
Status adjustRounds(const Camera& cam, const BundleCalibrationOptions& o, const std::set<int>& ids,
                    std::vector<Observation>* obs_io, Problem* pb, int* iterations) {
  std::vector<Observation>& obs = *obs_io;
  std::vector<double> rms;
  for (int round = 0; round < 20; ++round) {
    const int it = adjust(obs, cam, o.max_iterations, pb);
    if (it < 0) return invalid("calibrateBundle: the adjustment cannot start (a tag behind a camera)");
    *iterations += it;
    rms = observationRms(obs, *pb, cam);
    double worst = 0;
    for (size_t i = 0; i < obs.size(); ++i) {
      if (obs[i].active) worst = std::max(worst, rms[i]);
    }
    if (worst <= o.max_observation_rms_px) break;
    // The worst cluster first: one gross outlier inflates its neighbours' residuals too.
    const double cut = std::max(o.max_observation_rms_px, 0.5 * worst);
    for (size_t i = 0; i < obs.size(); ++i) {
      if (obs[i].active && !(rms[i] <= cut)) obs[i].active = false;
    }
  }
  // A tag left without observations or a master without any: the layout is not determined.
  std::map<int, int> seen;
  for (size_t i = 0; i < obs.size(); ++i) {
    if (obs[i].active) ++seen[obs[i].id];
  }
  if (!seen.count(pb->master)) return invalid("calibrateBundle: no consistent observation of the master tag");
  for (int id : ids) {
    if (!seen.count(id)) {
      return invalid("calibrateBundle: tag " + std::to_string(id) + " has no consistent observation");
    }
  }
  for (size_t i = 0; i < obs.size(); ++i) {
    if (obs[i].active && !(rms[i] <= o.max_observation_rms_px)) {
      return invalid("calibrateBundle: the adjustment did not converge to a consistent layout");
    }
  }
  return Status::Ok();
}

// The result at the solution: covariance sigma^2 (J^T J)^-1, per-tag residuals, the frames used.
Status layoutResult(const std::vector<Observation>& obs, const Camera& cam, const BundleCalibrationOptions& o,
                    const std::set<int>& ids, const std::vector<size_t>& usable, Problem* pb_io,
                    BundleCalibrationResult* res) {
  Problem& pb = *pb_io;
  assignSlots(obs, &pb);
  Eigen::VectorXd r;
  std::vector<Eigen::Matrix<double, 8, 6>> Jc, Jt;
  std::vector<size_t> index;
  if (!evaluate(obs, pb, cam, &r, &Jc, &Jt, &index)) return invalid("calibrateBundle: final layout not finite");
  Eigen::MatrixXd H;
  Eigen::VectorXd g;
  normalEquations(obs, pb, r, Jc, Jt, index, &H, &g);
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(H);
  if (ldlt.info() != Eigen::Success) return invalid("calibrateBundle: singular normal equations");
  const Eigen::MatrixXd Hinv = ldlt.solve(Eigen::MatrixXd::Identity(pb.unknowns, pb.unknowns));
  if (!Hinv.allFinite()) return invalid("calibrateBundle: singular normal equations");

  const double sigma2 = o.corner_sigma_px * o.corner_sigma_px;
  std::map<int, std::pair<int, double>> per_tag;  // id -> (observations, sum r^2)
  for (size_t m = 0; m < index.size(); ++m) {
    auto& e = per_tag[obs[index[m]].id];
    ++e.first;
    e.second += r.segment<8>(static_cast<Eigen::Index>(8 * m)).squaredNorm();
  }
  for (int id : ids) {
    BundleTag bt;
    bt.id = id;
    bt.size = pb.sizes[id];
    bt.T_master_tag = toTransform(pb.tags[id]);
    bt.observations = per_tag[id].first;
    bt.rms_px = std::sqrt(per_tag[id].second / (4.0 * std::max(1, per_tag[id].first)));
    const int slot = pb.tag_slot.at(id);
    if (slot >= 0) {
      for (int a = 0; a < 6; ++a) {
        for (int b = 0; b < 6; ++b) {
          bt.covariance[static_cast<size_t>(6 * a + b)] =
              sigma2 * 0.5 * (Hinv(slot + a, slot + b) + Hinv(slot + b, slot + a));
        }
      }
    }
    res->tags.push_back(bt);
  }
  for (size_t f = 0; f < usable.size(); ++f) {
    if (pb.camera_slot[f] < 0) continue;
    res->frames_used.push_back(usable[f]);
    res->T_camera_master.push_back(toTransform(pb.cameras[f]));
  }
  res->master_id = pb.master;
  res->observations_used = static_cast<int>(index.size());
  res->observations_rejected = static_cast<int>(obs.size() - index.size());
  res->rms_residual_px = std::sqrt(r.squaredNorm() / static_cast<double>(r.size() / 2));
  return Status::Ok();
}

}  // namespace

Status calibrateBundle(const std::vector<std::vector<Detection>>& frames, const CameraIntrinsics& intrinsics,
                       const BundleCalibrationOptions& options, BundleCalibrationResult* out) {
  if (out == nullptr) return invalid("calibrateBundle: null output");
  const BundleCalibrationOptions& o = options;
  if (!std::isfinite(o.max_observation_rms_px) || !(o.max_observation_rms_px > 0) ||
      !std::isfinite(o.corner_sigma_px) || !(o.corner_sigma_px > 0) || o.max_iterations < 1 ||
      o.min_tags_per_frame < 2 || !std::isfinite(o.default_tag_size)) {
    return invalid("calibrateBundle: invalid options (thresholds and sigma > 0, iterations >= 1, "
                   "min_tags_per_frame >= 2)");
  }
  for (const auto& kv : o.tag_sizes) {
    if (!std::isfinite(kv.second) || !(kv.second > 0)) {
      return invalid("calibrateBundle: tag size of id " + std::to_string(kv.first) + " must be finite and > 0");
    }
  }
  const double intr[4] = {intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy};
  bool finite = std::all_of(intr, intr + 4, [](double v) { return std::isfinite(v); }) &&
                std::all_of(intrinsics.dist.begin(), intrinsics.dist.end(), [](double v) { return std::isfinite(v); });
  if (!finite || !intrinsics.valid()) return invalid("calibrateBundle: invalid intrinsics");

  BundleCalibrationResult res;
  try {
    Camera cam;
    cam.K = cv::Matx33d(intrinsics.fx, 0, intrinsics.cx, 0, intrinsics.fy, intrinsics.cy, 0, 0, 1);
    cam.D = cv::Mat(1, 5, CV_64F);
    for (int i = 0; i < 5; ++i) cam.D.at<double>(0, i) = intrinsics.dist[static_cast<size_t>(i)];

    std::vector<Observation> obs;
    std::vector<size_t> usable;
    usableObservations(frames, intrinsics, o, &obs, &usable);
    if (usable.empty() || obs.empty()) {
      return invalid("calibrateBundle: no frame sees two or more sized tags with finite corners");
    }

    std::set<int> ids;
    for (const Observation& ob : obs) ids.insert(ob.id);
    Problem pb;
    pb.master = o.master_id >= 0 ? o.master_id : *ids.begin();
    if (!ids.count(pb.master)) {
      return invalid("calibrateBundle: master tag " + std::to_string(pb.master) +
                     " is not seen in any frame with another tag");
    }
    for (int id : ids) pb.sizes[id] = tagSizeOf(o, id);

    std::map<size_t, std::vector<const Observation*>> by_frame;
    for (const Observation& ob : obs) by_frame[ob.frame].push_back(&ob);
    Status s = initialLayout(by_frame, ids, &pb);
    if (s.ok()) s = initialCameras(by_frame, usable.size(), intrinsics, &pb, &obs);
    int iterations = 0;
    if (s.ok()) s = adjustRounds(cam, o, ids, &obs, &pb, &iterations);
    if (s.ok()) s = layoutResult(obs, cam, o, ids, usable, &pb, &res);
    if (!s.ok()) return s;
    res.iterations = iterations;
  } catch (const cv::Exception&) {
    return invalid("calibrateBundle: OpenCV error in the projection");
  } catch (const std::exception&) {
    return invalid("calibrateBundle: error in the adjustment");
  }
  *out = std::move(res);
  return Status::Ok();
}

std::string bundleLayoutYaml(const std::string& name, const BundleCalibrationResult& result) {
  std::string quoted;
  for (char c : name) quoted += c == '\'' ? std::string("''") : std::string(1, c);
  std::ostringstream s;
  s << "# Tag bundle layout: each tag's pose in the master tag's frame (apriltag_ros tag frames:\n"
       "# x right, y up, z out of the tag), from ravven_tag's bundle calibration.\n"
    << "# master: " << result.master_id << ", observations " << result.observations_used << " used, "
    << result.observations_rejected << " rejected, RMS residual " << result.rms_residual_px << " px\n"
    << "tag_bundles:\n  [\n    {\n      name: '" << quoted << "',\n      layout:\n        [\n";
  char line[512];
  for (size_t i = 0; i < result.tags.size(); ++i) {
    const BundleTag& t = result.tags[i];
    const std::array<double, 4> q = rotationToQuaternion(t.T_master_tag.R);  // x, y, z, w
    std::snprintf(line, sizeof(line),
                  "          {id: %d, size: %.9f, x: %.6f, y: %.6f, z: %.6f, qw: %.8f, qx: %.8f, qy: %.8f, "
                  "qz: %.8f}%s\n",
                  t.id, t.size, t.T_master_tag.t[0], t.T_master_tag.t[1], t.T_master_tag.t[2], q[3], q[0], q[1],
                  q[2], i + 1 < result.tags.size() ? "," : "");
    s << line;
  }
  s << "        ]\n    }\n  ]\n";
  return s.str();
}

}  // namespace ravven_tag
