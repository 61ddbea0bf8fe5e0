// Stage 9 `localize` measured on the flight bag (docs/design.md "Localize" and "Measuring"; thesis ch. 1,
// absolute positioning): the bag's frames played through a backend's real nodelets and the
// ravven_tag/Localizer nodelet, the published ~pose compared with the bag's ground truth. Used by
// localize_bench (ros_tools/localize_bench_main.cpp) and the rostest localize_flight.
//
// What is compared: the Localizer runs with ~assume_camera_is_base, so its ~pose is the camera
// OPTICAL frame (x right, y down, z forward) in `map`, the same frame as the bag's ground truth
// /tf map -> camera. Errors are taken in map axes, as the published covariance is (localizer.h):
//   position error  dt = t_est - t_true (metres)
//   rotation error  dr = log(R_est R_true^T) (radians, a rotation vector about map axes);
//                   yaw error = dr_z (about map z, the vertical), roll/pitch (tilt) error =
//                   |(dr_x, dr_y)|.
//   NEES            [dt; dr]^T Sigma^-1 [dt; dr] with Sigma the published 6x6 covariance
//                   (order x, y, z, rx, ry, rz); chi-square with 6 degrees of freedom, mean 6,
//                   if the estimate is unbiased and Sigma is right.
//   distance        per frame, the mean true distance from the camera to the centres of the map
//                   tags detected in that frame (the tags the fit can use), averaged over the
//                   frames with a pose; the position RMS is given as a percentage of it.
//   flip            a frame-to-frame rotation of the estimate by more than kFlipDeg while the
//                   truth turns by less than kFlipTruthDeg (an IPPE branch change, localizer.h
//                   step 5), counted on the face-on segment (the first face_on_s seconds) and on
//                   the whole flight.
#pragma once

#include <map>
#include <set>
#include <string>
#include <vector>

#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <nodelet/loader.h>

#include "ros_tools/flight_bag.h"
#include "ravven_tag/TagDetectionArray.h"
#include "ravven_tag/status.h"

namespace ravven_tag {
namespace flight {

constexpr double kFlipDeg = 5.0;
constexpr double kFlipTruthDeg = 1.0;

struct LocalizeBenchOptions {
  std::string map_file;
  std::string ns_prefix = "/localize_bench";  // each backend runs in <ns_prefix>/<backend>
  std::string families = "tag36h11";
  double tag_size = 0.16;
  int first_frame = 0;
  int frames = 0;                 // 0: all
  double frame_timeout_s = 5.0;   // lockstep: the longest wait for one frame's detections
  // Localizer parameters (docs/localization.md); <= 0 keeps the nodelet's default.
  double corner_sigma_px = 0.0;
  double max_tag_rms_px = 0.0;
  // < 0 keeps the nodelet's default (residual-scaled sigma, localizer.h step 6); 0 .. inf sets
  // sigma_prior_dof; fixed_sigma turns the residual scaling off (sigma = corner_sigma_px).
  double sigma_prior_dof = -1.0;
  bool fixed_sigma = false;
};

struct LocalizeFrame {
  bool detected = false;  // the backend answered
  int map_tags = 0;       // detections of map tags
  bool has_pose = false;
  geometry_msgs::PoseWithCovarianceStamped pose;
  TagDetectionArray::ConstPtr detections;
};

struct LocalizeRun {
  std::string backend;
  std::vector<LocalizeFrame> frames;  // indexed like the bag's frames
  double wall_s = 0.0;
};

// Loads the backend's detector nodelets (as pipeline.launch names them) and the Localizer into
// `loader` under <ns_prefix>/<backend>, publishes the bag's frames with their own stamps in
// lockstep (each frame after the previous one's detections and pose), collects, unloads.
// backend: chain, fused or apriltag3. Errors: unknown backend, a nodelet that does not load or
// connect. Needs a running spinner on the global queue.
Status runLocalizeBackend(const FlightBag& bag, const LocalizeBenchOptions& opt, const std::string& backend,
                          nodelet::Loader* loader, LocalizeRun* out);

struct LocalizeMetrics {
  std::string backend;
  int frames = 0, frames_with_map_tags = 0, frames_with_pose = 0;
  double mean_distance_m = 0.0, mean_nearest_m = 0.0;
  double position_rms_m = 0.0, position_rms_pct = 0.0, position_max_m = 0.0;
  double yaw_rms_deg = 0.0, tilt_rms_deg = 0.0, rotation_max_deg = 0.0;
  int face_on_frames = 0, face_on_flips = 0, flips = 0;
  int nees_frames = 0;
  double nees_mean = 0.0, nees_median = 0.0;
  // 95% bands for the mean NEES around 6: frames taken as independent (the narrowest), and from
  // the spread of the means of 30-frame batches (takes the correlation of consecutive frames in).
  double nees_band_lo = 0.0, nees_band_hi = 0.0, nees_batch_lo = 0.0, nees_batch_hi = 0.0;
  double nees_within_95 = 0.0;  // fraction of frames with NEES under chi2_6's 95% point (12.59)
  // Per frame with a pose, for the plot and the JSON.
  std::vector<int> frame;
  std::vector<double> t_s, x, y, z, yaw_deg, pos_err_m, yaw_err_deg, tilt_err_deg, nees;
  std::vector<int> worst_frames;  // the frames with the largest position error, worst first
};

// The figures above for one run. face_on_s: length of the face-on segment from the first frame.
LocalizeMetrics localizeMetrics(const FlightBag& bag, const LocalizeRun& run, double face_on_s);

// The heading used in the plot: the camera x axis (image right) projected on the map's xy plane,
// degrees in (-180, 180].
double headingDeg(const Eigen::Matrix3d& map_from_camera);

// Detections of two runs identical (ids and corners), frame by frame; the number of frames that
// differ goes to *differing.
bool sameDetections(const LocalizeRun& a, const LocalizeRun& b, int* differing);

// localize.json (metrics, per-frame errors) and localize_track.png (x, y, z, heading of every
// run's estimate against the truth over time). Errors: a file cannot be written.
Status writeLocalizeJson(const std::string& path, const std::string& bag_path, const std::string& map_path,
                         const std::vector<LocalizeMetrics>& metrics, const std::string& extra_json);
Status writeLocalizeTrack(const std::string& path, const FlightBag& bag, const std::vector<LocalizeMetrics>& metrics);

}  // namespace flight
}  // namespace ravven_tag
