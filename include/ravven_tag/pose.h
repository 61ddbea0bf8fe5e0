// Stage 8 `pose`: the pose of one tag from its four corners (docs/design.md "Pose").
//
// The corners are undistorted with the intrinsics (cv::undistortPoints to a tight tolerance,
// polished by Newton steps on OpenCV's forward model, then back to pixels with P = K), solved by
// IPPE-square (cv::solvePnPGeneric, SOLVEPNP_IPPE_SQUARE), which gives the two poses a square's
// image admits; both are scored by their RMS reprojection error on the original (distorted)
// image, the lower one is the answer, the other is kept, with the ratio of the errors as the
// ambiguity. The covariance is the linearised one of a least-squares fit to the corners:
// sigma^2 (J^T J)^-1, J the 8x6 Jacobian of the distorted reprojections.
//
// Accuracy (test/test_pose.cpp): noise-free corners give the pose to ~1e-8 rad / 1e-11
// (relative), with or without strong distortion and at any roll (OpenCV's IPPE loses ~1e-4 rad
// near 180 degrees through its Rodrigues output; pose.cpp solves in a frame turned by quarter
// turns to stay clear of it). With 0.3 px corner noise and tilts of 20-70 degrees the NEES of
// the covariance averages 6.1-6.2 (6 is exact). Near face-on (tilt < ~20 degrees) the two
// branches lie within a few sigma of each other, the error is not Gaussian and the covariance is
// optimistic (NEES ~8.5, and 15% of the time the wrong branch wins at 0.3 px): the ambiguity,
// near 1 there, is the flag to look at.
//
// Tag frame (the same as AprilTag 3's estimate_tag_pose and sim/scene.h): origin at the tag
// centre, x to the right and y down as the tag is read upright, z into the tag (away from the
// printed face). The identity rotation is a tag facing the camera, upright. Tag size s is the
// edge of the outer black border (AprilTag 3's tagsize):
//
//                  seen from the camera, tag upright
//
//        p[3] (-s/2,-s/2) +-----------------+ p[2] (+s/2,-s/2)
//                         |                 |
//                         |        O---------> x
//                         |        |        |        z: into the page, away from the camera
//                         |        |        |           (x right, y down, z forward: the same
//                         |        v y      |            axes as the camera when facing it)
//        p[0] (-s/2,+s/2) +-----------------+ p[1] (+s/2,+s/2)
//
// p[i] are Detection's corners (detection.h): tag coordinates (-1,+1), (+1,+1), (+1,-1),
// (-1,-1) times s/2, which is also the object point order cv::SOLVEPNP_IPPE_SQUARE requires.
//
// apriltag_ros's tag frame is this one turned 180 degrees about x: x right, y UP, z OUT of the
// tag towards the camera. (apriltag_ros solves its own PnP with object points (-s,-s), (s,-s),
// (s,s), (-s,s) for AprilTag's p[0..3] (its common_functions.cpp, "y negated because AprilTag's
// frame has y down"), i.e. our y negated, hence z negated to stay right-handed.) So
//   R_apriltag_ros = R * diag(1, -1, -1)  (columns 1 and 2 negated),  t unchanged,
// which toApriltagRosFrame() applies. The covariance needs no change: its rotation part is a
// perturbation on the camera side (R' = exp([dtheta]x) R), which a change of the tag frame
// (a right multiplication) leaves alone.
//
// ViSP's vpDetectorAprilTag (the ../shared/peer-data/visp-apriltag ground truth) reports the
// apriltag_ros frame too: its published poses equal ours turned 180 degrees about x, same
// translation (worked out from the numbers in test/test_pose.cpp, VispPhotoGroundTruth).
#pragma once

#include <array>

#include "ravven_tag/detection.h"
#include "ravven_tag/status.h"

namespace ravven_tag {

struct PoseOptions {
  // Standard deviation of each corner coordinate, pixels, for the covariance. 0.5 px is a
  // deliberately conservative figure for AprilTag corners (edge-refined corners on sharp images
  // are ~0.1-0.3 px; blur, noise and motion make them worse): an over-confident covariance is
  // worse for a filter than a cautious one. Must be > 0.
  double corner_sigma_px = 0.5;
  // Estimate sigma from the residual instead: sigma^2 = sum(r^2) / (8 - 6). Two degrees of
  // freedom make this estimate very noisy (chi-square with 2 dof: it is below 0.1 sigma one time
  // in 100), so it is floored at min_sigma_px.
  bool sigma_from_residual = false;
  double min_sigma_px = 0.05;
  // Levenberg-Marquardt refinement (cv::solvePnPRefineLM) of the best IPPE solution on the
  // original, distorted corners: the least-squares fit the covariance describes. Off by default:
  // measured over 2000 noisy poses (test/test_pose.cpp) it lowers the RMS rotation error by ~1%
  // (NEES 6.13 -> 6.03) for ~4x the time (17 -> 74 us a tag). The second solution is left as
  // IPPE gave it (refined, it often slides into the first one's basin and would read as a
  // perfect ambiguity).
  bool refine = false;
  int refine_max_iterations = 20;
};

// Pose of the tag in the camera frame (detection.h's TagPose; frames above). tag_size_m: see
// above. Errors (kInvalidArgument, `out` untouched): null `out`, size <= 0 or not finite, fx or
// fy <= 0 or any intrinsic not finite, corners not finite, degenerate (repeated, collinear,
// area < 1 px^2) or not a convex quadrilateral after undistortion, or the solver failing (no
// solution, a solution behind the camera, a singular Jacobian). Never throws.
//
// TagPose fields: R, t the solution with the lower reprojection error; R_alt, t_alt the other
// one; the errors are RMS over the 4 corners on the distorted image, pixels; ambiguity =
// (err + eps) / (err_alt + eps), eps = 1e-6 px (so two perfect fits of a face-on tag read 1);
// covariance 6x6 row-major of (rx, ry, rz, tx, ty, tz): R' = exp([r]x) R (radians, camera
// axes), t' = t + dt (metres). Note ROS's PoseWithCovariance orders (x, y, z, rx, ry, rz).
Status estimateTagPose(const Detection& det, const CameraIntrinsics& cam, double tag_size_m,
                       const PoseOptions& opt, TagPose* out);

// Unit quaternion (x, y, z, w), w >= 0, of a rotation matrix (row-major). A matrix that is not
// quite orthonormal gives the quaternion of its nearest rotation, roughly; garbage in (NaN)
// gives NaN out.
std::array<double, 4> rotationToQuaternion(const std::array<double, 9>& R);

// Rotation matrix (row-major) of a Rodrigues vector (axis * angle, radians).
std::array<double, 9> rodriguesToRotation(const std::array<double, 3>& r);

// The same pose in apriltag_ros's tag frame (R and R_alt with columns 1 and 2 negated; t,
// errors, ambiguity and covariance unchanged: see the top of this file). Applying it twice gives
// the original.
TagPose toApriltagRosFrame(const TagPose& pose);

}  // namespace ravven_tag
