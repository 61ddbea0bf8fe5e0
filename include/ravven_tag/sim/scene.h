// Synthetic camera scenes of AprilTags with exact ground truth (tests, demo, benchmarks).
//
// ROS-free; OpenCV + libapriltag. A scene is a pinhole camera looking at flat printed tags. Each
// tag's ideal image is built from libapriltag's code book (`apriltag_family_t`: codes, bit_x,
// bit_y, width_at_border, total_width; nothing retyped) and warped into the image with
// cv::warpPerspective through the homography K [r1 r2 t], on a supersampled canvas that is then
// box-downsampled (clean, antialiased edges). Then lighting, blur and noise, all seeded, so the
// same SceneSpec renders the same bytes every time.
//
// Conventions (the same for the input poses and the ground truth):
//  * Camera frame: x right, y down, z forward (OpenCV).
//  * Tag frame (as AprilTag 3; apriltag_ros turns it 180 degrees about x, see pose.h): origin at the tag centre, x right and y down as
//    seen when the tag is read upright, z into the tag (away from its printed face). So the
//    identity rotation is a tag facing the camera, upright.
//  * Tag size: the edge of the square at the outer edge of the border (libapriltag's
//    width_at_border cells; for tag36h11 the black 8x8-cell square), as AprilTag 3's tagsize.
//  * Pixel coordinates: OpenCV's; the centre of pixel (i, j) is at (x, y) = (i, j), so the image
//    spans [-0.5, width - 0.5] x [-0.5, height - 0.5]. (AprilTag 3 puts centres at +0.5.)
//  * Corner order: AprilTag 3's, counter-clockwise on the screen for a tag facing the camera:
//    corners[0] = tag (-s/2, +s/2) bottom-left, [1] = (+s/2, +s/2) bottom-right,
//    [2] = (+s/2, -s/2) top-right, [3] = (-s/2, -s/2) top-left.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "ravven_tag/status.h"

namespace ravven_tag {
namespace sim {

// Pinhole camera without distortion.
struct CameraModel {
  int width = 752;
  int height = 480;
  double fx = 600.0;
  double fy = 600.0;
  double cx = 376.0;
  double cy = 240.0;
};

struct TagPlacement {
  int id = 0;
  std::string family = "tag36h11";  // any of TagFamily::knownNames()
  double size_m = 0.16;             // see "Tag size" above
  cv::Vec3d rvec{0.0, 0.0, 0.0};    // Rodrigues vector, tag frame -> camera frame
  cv::Vec3d tvec{0.0, 0.0, 1.0};    // tag centre in the camera frame, metres
};

// A flat rectangle in front of everything (a hand, a pole): image pixels x .. x+w-1,
// y .. y+h-1, before blur.
struct Occluder {
  bool enabled = false;
  cv::Rect rect;
  double gray = 60.0;  // gray level before the lighting gain
};

struct SceneSpec {
  CameraModel camera;
  std::vector<TagPlacement> tags;  // drawn far to near, so a nearer tag covers a farther one

  // Surface levels in gray units before the lighting gain.
  double background_gray = 120.0;  // the wall / floor behind the tags
  double paper_gray = 215.0;       // white cells and the quiet zone
  double ink_gray = 28.0;          // black cells
  // White paper beyond libapriltag's total_width (whose outer ring is already one white cell),
  // in cells. 0 leaves only the family's own white ring.
  int quiet_zone_cells = 1;
  // Low-frequency texture of the background (amplitude in gray levels, 0 = flat) and its
  // feature size in pixels.
  double texture_amplitude = 0.0;
  double texture_scale_px = 40.0;

  // Lighting: a gain that varies linearly across the image, gain_start at the image's corner
  // opposite to the direction, gain_end at the corner the direction points to.
  double gain_start = 1.0;
  double gain_end = 1.0;
  double gain_direction_deg = 0.0;  // 0: left -> right, 90: top -> bottom

  Occluder occluder;

  // A drawn background behind the tags (a patterned floor, a wall of text: sim/dataset.h's
  // clutter), CV_32FC1 gray levels at the supersampled canvas size (camera.height * supersample
  // rows, camera.width * supersample columns), before the lighting gain; empty = the flat
  // background_gray. The texture above is added to it.
  cv::Mat background;

  double blur_sigma_px = 0.0;   // Gaussian blur after downsampling (lens / focus), 0 = none
  double noise_sigma = 0.0;     // additive Gaussian sensor noise, gray levels, 0 = none
  int supersample = 3;          // canvas scale before box-downsampling, 1 .. 8 (1 = aliased)
  int pixels_per_cell = 0;      // ideal tag image resolution, 0 = auto (from the projected size)
  uint64_t seed = 1;            // texture and noise
};

struct TagGroundTruth {
  int id = 0;
  std::string family;
  double size_m = 0.0;
  std::array<cv::Point2d, 4> corners;  // order and pixel convention: see the top of this file
  cv::Point2d centre;                  // projection of the tag centre
  cv::Vec3d rvec;                      // as TagPlacement
  cv::Vec3d tvec;
  bool fully_visible = false;  // all four corners at least 1 px inside the image
  bool occluded = false;       // the occluder overlaps the tag's corner bounding box
};

struct RenderedScene {
  cv::Mat image;  // CV_8UC1, camera.width x camera.height
  std::vector<TagGroundTruth> truth;  // in the order of SceneSpec::tags
};

// Renders `spec`. Errors (kInvalidArgument): unknown family, id out of the code book, size <= 0,
// a tag not entirely in front of the camera, bad camera or effect parameters. Never throws.
Status renderScene(const SceneSpec& spec, RenderedScene* out);

// 752x480 (MT9V034), fx = fy = 600, six tag36h11 tags of 0.16 m at 0.6 .. 2.5 m on a wall, seen
// at 0 .. 60 degrees with in-plane rotations, blur 0.8 px, noise 2 gray levels, light falling off
// towards the top left.
SceneSpec defaultDemoScene();

// Rotation (Rodrigues) R = Ry(yaw) * Rx(pitch) * Rz(roll) about the camera axes, radians.
// (0, 0, 0) faces the camera upright; roll turns the tag in its plane (positive: clockwise on
// the screen), pitch about the horizontal axis (positive: the bottom edge moves away; a tag on
// the floor ahead of the camera has a negative pitch), yaw about the vertical axis (positive: the
// right edge moves towards the camera).
cv::Vec3d rvecFromRollPitchYaw(double roll, double pitch, double yaw);

// Projects a point of the camera frame (z > 0) with `camera` (OpenCV pixel convention).
cv::Point2d projectPoint(const CameraModel& camera, const cv::Vec3d& p_camera);

// The ground truth as text: a comment header with the conventions, then one line per tag
// `family id size_m x0 y0 x1 y1 x2 y2 x3 y3 rx ry rz tx ty tz fully_visible occluded`.
std::string formatGroundTruth(const SceneSpec& spec, const RenderedScene& scene);

// Families renderScene knows (the names accepted in TagPlacement::family).
std::vector<std::string> knownFamilies();

}  // namespace sim
}  // namespace ravven_tag
