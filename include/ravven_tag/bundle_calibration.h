// Stage 9 `localize`, offline: calibration of a tag bundle's layout from images in which its tags
// are seen together (docs/design.md "Localize"; the layout apriltag_ros's `tag_bundles` takes, and
// the map's bundles in tag_map.h).
//
// Each tag's pose is estimated relative to a master tag (frames as tag_map.h: apriltag_ros's tag
// frame; the master's frame is the bundle frame, so the master's own pose is the identity):
//  1. Per frame and tag, the single-tag IPPE pose (pose.h), converted to apriltag_ros's frame.
//  2. Initial layout, tag by tag outwards from the master over the co-visibility graph: each
//     frame that sees a new tag with an already placed one gives an estimate of the new tag's
//     pose; the medoid of those estimates (the one with the smallest summed distance to the
//     others) is taken, so that a frame where IPPE picked the wrong branch cannot pull it.
//  3. Initial camera poses: a Localizer (localizer.h) on the initial layout, per frame.
//  4. Bundle adjustment: Levenberg-Marquardt over every camera pose (6 each) and every tag pose
//     but the master's (6 each), minimising all corner reprojection errors on the distorted
//     image, with dense normal equations (a few hundred unknowns at most). The master fixes the
//     gauge; the tag sizes fix the scale.
//  5. Observations whose RMS residual exceeds max_observation_rms_px (a misdetection, a tag
//     that moved during the recording) are dropped and the adjustment is run again.
// The tag covariances are the corresponding blocks of sigma^2 (J^T J)^-1.
#pragma once

#include <array>
#include <map>
#include <string>
#include <vector>

#include "ravven_tag/detection.h"
#include "ravven_tag/status.h"
#include "ravven_tag/tag_map.h"

namespace ravven_tag {

struct BundleCalibrationOptions {
  // The master tag: -1 for the lowest id seen in the frames.
  int master_id = -1;
  // Tag sizes (outer black border edge, metres) by id; ids not listed get default_tag_size, or
  // are ignored when that is <= 0.
  std::map<int, double> tag_sizes;
  double default_tag_size = 0;
  // Frames with fewer bundle tags than this are skipped (one tag says nothing about the layout).
  int min_tags_per_frame = 2;
  // Observations (one tag in one frame) above this RMS residual after the adjustment are dropped.
  double max_observation_rms_px = 2.0;
  // Corner noise for the covariance, pixels.
  double corner_sigma_px = 0.5;
  int max_iterations = 100;
};

struct BundleTag {
  int id = -1;
  double size = 0;
  RigidTransform T_master_tag;  // the tag's (apriltag_ros) frame in the master's
  int observations = 0;         // frames it was used in
  double rms_px = 0;            // RMS corner residual over those
  // 6x6 row-major covariance, order (x, y, z, rx, ry, rz) as localizer.h: t' = t + dt,
  // R' = exp([dr]x) R, in master axes. Zero for the master.
  std::array<double, 36> covariance{};
};

struct BundleCalibrationResult {
  int master_id = -1;
  std::vector<BundleTag> tags;            // ascending id (the master included, identity)
  std::vector<size_t> frames_used;        // indices into the input frames
  std::vector<RigidTransform> T_camera_master;  // per used frame, parallel to frames_used
  int observations_used = 0;
  int observations_rejected = 0;
  double rms_residual_px = 0;             // over every corner used
  int iterations = 0;
};

// frames[i]: the detections of one image (only ids with a size take part; ids seen in no frame
// with another bundle tag are left out of the result). Errors (kInvalidArgument, out untouched):
// bad options or intrinsics, no usable frame, the master not seen, a tag that no chain of frames
// connects to the master, or the adjustment failing.
Status calibrateBundle(const std::vector<std::vector<Detection>>& frames, const CameraIntrinsics& cam,
                       const BundleCalibrationOptions& options, BundleCalibrationResult* out);

// apriltag_ros's tags.yaml `tag_bundles` with one bundle named `name` (loadTagMap reads it back;
// so does apriltag_ros). Positions in metres with 6 decimals, quaternions with 8.
std::string bundleLayoutYaml(const std::string& name, const BundleCalibrationResult& result);

}  // namespace ravven_tag
