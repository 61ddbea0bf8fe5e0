// Stage 9 `localize`: the camera's pose in `map` from every visible map tag at once (docs/design.md
// "Localize"; the thesis's ch. 1 goal: absolute positioning of the UAV from fiducials).
//
// Frames (tag_map.h): `map` the world; tags in apriltag_ros's frame; camera optical frame x right,
// y down, z forward. The result is T_map_camera (the camera's pose in map); the ROS layer
// composes it with camera -> base_link from tf.
//
// Method, per frame:
//  1. Hypotheses: every detection whose id is a map tag with a pose gives two camera poses, its
//     two IPPE-square solutions (pose.h) chained with the tag's map pose.
//  2. The hypothesis that explains the most corners best wins: score = sum over the observed
//     tags of min(rms_px^2, init_gate_px^2) (a truncated quadratic, so a moved or misdetected tag
//     costs a fixed amount instead of dragging the choice).
//  3. Levenberg-Marquardt over the 6-dof camera pose and ALL corners of the tags within the gate,
//     on the distorted image (OpenCV's plumb-bob model, cv::projectPoints).
//  4. Outliers: after each fit, the tag with the largest RMS residual above max_tag_rms_px is
//     dropped and the rest refitted; tags back under the threshold are re-admitted. A tag that is
//     misdetected or has moved leaves the fit; its id is reported in tags_rejected.
//  5. Ambiguity: the other IPPE branch of the winning tag is refitted over the same tags too. If
//     it lands in a different minimum (typically one small or face-on tag, or coplanar tags far
//     away: the Necker reversal of a tilted square), the two are tracked over frames rather than
//     decided per frame, so that the pose does not flip between the IPPE solutions from one frame
//     to the next on noise. The minimum closer to the previous frame's pose continues its branch;
//     the evidence for it is the log-likelihood ratio of the two minima under Gaussian corner
//     noise, (sum r_other^2 - sum r_this^2) / (2 sigma^2), accumulated with a decay (and
//     capped); the other minimum takes over only when the accumulated evidence falls below
//     -branch_switch_evidence (one frame with a clear answer does that at once; a run of
//     slightly better frames does it after a while). Without a recent previous pose the lower
//     residual wins. This previous pose and evidence are the per-camera state: one Localizer per
//     camera, nothing shared.
//  6. Covariance of the fit: sigma^2 (J^T J)^-1, J the (8 n) x 6 Jacobian of the reprojections
//     of the tags used. sigma is corner_sigma_px, or with sigma_from_residual (the default) the
//     a-posteriori estimate that blends it with the fit's own residuals, sigma^2 =
//     (nu0 corner_sigma_px^2 + sum r^2) / (nu0 + m - 6) over the m residual coordinates
//     (nu0 = sigma_prior_dof): a blurred or badly lit frame, whose corners are worse than the
//     detector's nominal noise, reports a wider covariance, and a clean frame with many tags
//     a narrower one.
#pragma once

#include <array>
#include <memory>
#include <vector>

#include "ravven_tag/detection.h"
#include "ravven_tag/status.h"
#include "ravven_tag/tag_map.h"

namespace ravven_tag {

struct LocalizerOptions {
  // Standard deviation of each corner coordinate, pixels, for the covariance (as PoseOptions:
  // 0.5 px is cautious for edge-refined corners, which are ~0.1-0.3 px on sharp images; set it
  // to the detector's measured corner noise). Must be > 0.
  double corner_sigma_px = 0.5;
  // Step 6: scale the covariance by the residuals of the joint fit, corner_sigma_px being the
  // prior worth sigma_prior_dof residual coordinates (8: one tag's corners). Default on; the
  // dof must be >= 0 (0: the residuals alone, which needs more than 6 residual coordinates).
  bool sigma_from_residual = true;
  double sigma_prior_dof = 8.0;
  // A tag whose RMS corner residual after the joint fit exceeds this is rejected (moved,
  // misdetected). Several times the corner noise; a tag moved by d metres at range z shows
  // ~f d / z px, so 2 px at f = 600 px catches a 1 cm move at 3 m. Must be > 0.
  double max_tag_rms_px = 2.0;
  // Truncation of the hypothesis score and gate of the first fit, pixels: generous, since a
  // single small tag's pose predicts the others to a few pixels only. Must be >= max_tag_rms_px.
  double init_gate_px = 20.0;
  // Step 5: the accumulated log-likelihood ratio (natural log, with corner_sigma_px as the noise)
  // against the current branch at which the other minimum takes over (5: ~150 times likelier),
  // and the factor that ages the evidence each frame ([0, 1); 0: decide per frame).
  double branch_switch_evidence = 5.0;
  double branch_evidence_decay = 0.9;
  // The previous pose is forgotten after this long (seconds of frame stamps) or when the stamps
  // go backwards (a bag loop). <= 0: no limit.
  double prior_max_age_s = 1.0;
  // Levenberg-Marquardt iterations per fit (>= 1).
  int max_iterations = 30;
};

// What the joint fit says about one observed map tag.
struct LocalizedTag {
  int id = -1;
  size_t detection_index = 0;  // into the detections given to localize()
  double rms_px = 0;           // RMS corner residual at the final pose (infinite: behind the camera)
  bool used = false;
};

struct LocalizerResult {
  // T_map_camera: R rotates camera axes into map axes (row-major), t is the camera centre in map.
  std::array<double, 9> R{1, 0, 0, 0, 1, 0, 0, 0, 1};
  std::array<double, 3> t{};
  // 6x6 row-major covariance in ROS's PoseWithCovariance order (x, y, z, rx, ry, rz): t' = t + dt
  // (metres, map axes), R' = exp([dr]x) R (radians, map axes).
  std::array<double, 36> covariance{};
  std::vector<int> tags_used;      // ids, ascending
  std::vector<int> tags_rejected;  // map tags seen but left out of the fit (outliers), ascending
  std::vector<int> tags_unknown;   // detected ids that the map lacks or cannot place, ascending
  std::vector<LocalizedTag> tags;  // every observation of a placed map tag
  double rms_residual_px = 0;      // RMS over the corners of the tags used
  double sigma_px = 0;             // the corner sigma the covariance was computed with (step 6)
  // rms_lower / rms_higher of the two minima of step 5; 0 when the other branch found no distinct
  // minimum (the usual multi-tag case). R_alt, t_alt: the minimum not returned (when ambiguity > 0).
  double ambiguity = 0;
  std::array<double, 9> R_alt{1, 0, 0, 0, 1, 0, 0, 0, 1};
  std::array<double, 3> t_alt{};
  bool chosen_by_previous_pose = false;  // step 5 kept the minimum with the higher residual
  int iterations = 0;                    // LM iterations, all fits together
};

class Localizer {
 public:
  // Checks the options; the map needs at least one tag with a pose. `out` is replaced.
  static Status create(const TagMap& map, const LocalizerOptions& options, std::unique_ptr<Localizer>* out);

  // The camera pose from one frame's detections (any family; ids not in the map are ignored).
  // stamp_s: the frame's time, seconds, for the previous-pose logic (NaN: no age check).
  // Errors (out untouched, state kept): null out, invalid intrinsics, no detection of a placed map
  // tag, every tag rejected, or the fit failing. On success the pose becomes the previous pose.
  Status localize(const std::vector<Detection>& detections, const CameraIntrinsics& cam, double stamp_s,
                  LocalizerResult* out);

  // Forget the previous pose (e.g. after a jump in time or a relocalization elsewhere).
  void reset();

  const TagMap& map() const { return map_; }
  const LocalizerOptions& options() const { return options_; }

 private:
  Localizer(const TagMap& map, const LocalizerOptions& options) : map_(map), options_(options) {}

  TagMap map_;
  LocalizerOptions options_;
  // Per-camera state: the last pose returned, its stamp, and the evidence for its branch.
  bool has_previous_ = false;
  RigidTransform previous_;
  double previous_stamp_s_ = 0;
  double branch_evidence_ = 0;
};

}  // namespace ravven_tag
