// The synthetic flight: a camera (MT9V034 geometry, 752x480 at 60 Hz) flown over a floor of
// tag36h11 tags, with exact ground truth. Used by make_flight_bag (writes it as a rosbag),
// bag_bench (ground truth for the pose error) and the flight rostests. Frames are rendered by the
// sim library (sim/scene.h, renderScene); this file only decides where the camera is, how the
// light changes and how much the motion smears each exposure (docs/design.md "Measuring": rosbags
// through the real chain).
//
// Frames (all right-handed):
//  * `map`: the floor is the plane z = 0, z up.
//  * `camera`: the optical frame of sensor_msgs/CameraInfo (x right, y down, z forward).
//  * `tag_<id>`: apriltag_ros's tag frame (x right, y up, z out of the printed face), the frame
//    the nodelets publish. A floor tag lies face up with its axes along the map's, so
//    map -> tag_<id> is a pure translation. (The renderer takes AprilTag 3's tag frame, which is
//    this one turned 180 degrees about x: see pose.h.)
//
// Everything is a function of (spec, frame index): frame i of a flight is the same bytes whether
// it is rendered alone, in a bag, or live.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "ravven_tag/sim/scene.h"
#include "ravven_tag/status.h"

namespace ravven_tag {
namespace flight {

struct FlightTag {
  int id = 0;
  double size_m = 0.16;
  Eigen::Isometry3d map_from_tag = Eigen::Isometry3d::Identity();  // apriltag_ros tag frame
};

struct FlightSpec {
  double seconds = 15.0;      // length of the flight (after start_s)
  double start_s = 0.0;       // time into the trajectory of the first frame (tests start later)
  double rate_hz = 60.0;      // MT9V034 at full resolution
  uint64_t seed = 1;          // sensor noise
  sim::CameraModel camera{752, 480, 450.0, 450.0, 376.0, 240.0};  // ~80 degrees across
  std::string family = "tag36h11";
  double tag_size_m = 0.16;   // outer edge of the black border
  int grid_cols = 9;          // along map x
  int grid_rows = 6;          // along map y; ids row-major from (-x, -y)
  double grid_spacing_m = 0.5;
  double exposure_s = 0.008;  // motion blur: how long the shutter is open
  double noise_sigma = 2.0;   // gray levels
  double lens_blur_px = 0.6;  // Gaussian sigma
  int supersample = 2;        // renderer anti-aliasing (3 is finer and ~2x slower)
  // ROS stamp of frame 0 (a fixed time, so the same spec writes the same bag).
  double stamp0_s = 1.6e9;
};

struct FrameTruth {
  int index = 0;
  double t_s = 0.0;                  // time into the trajectory
  double stamp_s = 0.0;              // ROS stamp
  Eigen::Isometry3d map_from_camera = Eigen::Isometry3d::Identity();
  double blur_px = 0.0;              // length of the motion smear at the image centre
  double gain = 1.0;                 // mean lighting gain
  std::vector<int> visible_ids;      // tags whose four corners are inside the image
};

// The floor tags of `spec` (ids 0 .. rows*cols-1).
std::vector<FlightTag> flightTags(const FlightSpec& spec);

// Number of frames: round(seconds * rate), at least 1.
int frameCount(const FlightSpec& spec);

// Camera pose at trajectory time t (seconds from the start of the trajectory, not of the spec).
Eigen::Isometry3d cameraPoseAt(double t);

// Renders frame `index` (0 .. frameCount-1): CV_8UC1 image and its truth. Errors from the
// renderer or an index out of range (kInvalidArgument); never throws.
Status renderFrame(const FlightSpec& spec, int index, cv::Mat* image, FrameTruth* truth);

// Flags shared by every program that takes a flight spec: --seconds S --start S --seed N.
// Returns false (with a message in *error) on a malformed value; unknown flags are left alone.
bool parseFlightFlag(const std::string& flag, const std::string& value, FlightSpec* spec,
                     std::string* error);

}  // namespace flight
}  // namespace ravven_tag
