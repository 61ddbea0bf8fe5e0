// Small Eigen helpers shared by the back end's pose code (localizer.cpp, bundle_calibration.cpp):
// row-major arrays <-> matrices and the cross-product matrix. Private to src/backend.
#pragma once

#include <array>

#include <Eigen/Dense>

namespace ravven_tag {
namespace rotation_math {

using Mat3 = Eigen::Matrix3d;
using Vec3 = Eigen::Vector3d;

// A row-major 3x3 array (detection.h, pose.h) as a matrix, and back.
inline Mat3 toMat3(const std::array<double, 9>& R) {
  Mat3 m;
  m << R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8];
  return m;
}

inline std::array<double, 9> toArray(const Mat3& R) {
  return {R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0), R(2, 1), R(2, 2)};
}

// [v]x: skew(v) * w == v.cross(w).
inline Mat3 skew(const Vec3& v) {
  Mat3 s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

}  // namespace rotation_math
}  // namespace ravven_tag
