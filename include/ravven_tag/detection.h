// Types shared by the back end (stages 6-8: `quads`, `decode`, `pose`) and the tools.
//
// Conventions (the same as AprilTag 3's apriltag_detection_t, except the pixel origin):
//  * Pixels: OpenCV's convention, the centre of pixel (i, j) is at (x, y) = (i, j). AprilTag 3
//    puts it at (i + 0.5, j + 0.5); tools that print AprilTag-compatible corners add 0.5.
//  * Tag coordinates: the outer edge of the black border is the square [-1, 1]^2; x to the right
//    and y down when the tag is read upright (libapriltag's bit_x / bit_y grow the same way).
//  * Corner order: p[0] = tag (-1, +1) (bottom-left when upright), p[1] = (+1, +1), p[2] = (+1, -1),
//    p[3] = (-1, -1): counter-clockwise on the screen, as AprilTag 3.
//  * Homography H (row-major 3x3): pixel ~ H * (tag_x, tag_y, 1).
#pragma once

#include <array>
#include <cstdint>
#include <string>

namespace ravven_tag {

struct Point2d {
  double x = 0;
  double y = 0;
};

// A candidate quadrilateral from the `quads` stage, corners in the order above.
struct Quad {
  std::array<Point2d, 4> p;
  // The border's polarity seen from inside the quad: false for a dark inside and light outside
  // (the outer edge of the classic layouts' black border), true for a light inside and dark
  // outside (the inner edge of the dark ring of tagStandard*, tagCircle*, tagCustom*).
  bool light_inside = false;
};

struct Detection {
  std::string family;            // e.g. "tag36h11"
  int id = -1;
  int hamming = 0;               // bits corrected
  double decision_margin = 0;    // as AprilTag 3: how far the weakest bit is from its threshold
  std::array<Point2d, 4> p;      // corners, order and pixel convention above
  Point2d c;                     // centre: H * (0, 0, 1)
  std::array<double, 9> H{};     // homography, tag -> pixel
};

// Pinhole intrinsics with OpenCV's plumb-bob distortion (k1, k2, p1, p2, k3).
struct CameraIntrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  std::array<double, 5> dist{};
  bool valid() const { return fx > 0 && fy > 0; }
};

// Pose of the tag frame in the camera frame (camera: x right, y down, z forward).
struct TagPose {
  std::array<double, 9> R{};  // rotation tag -> camera, row-major
  std::array<double, 3> t{};  // tag centre in the camera frame, metres
  double reprojection_error = 0;         // RMS over the 4 corners, pixels
  std::array<double, 9> R_alt{};         // the other IPPE solution
  std::array<double, 3> t_alt{};
  double reprojection_error_alt = 0;
  // error / error_alt: near 1 means the two solutions are ambiguous (face-on, small tags).
  double ambiguity = 0;
  // 6x6 row-major covariance of (rx, ry, rz, tx, ty, tz) (rotation as a small-angle perturbation
  // on the camera side, radians; translation metres) from the reprojection Jacobian.
  std::array<double, 36> covariance{};
};

}  // namespace ravven_tag
