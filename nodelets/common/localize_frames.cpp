// Stage 9 `localize`, ROS side: frame algebra and map markers (localize_frames.h).
#include "common/localize_frames.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>

namespace ravven_tag {
namespace {

Eigen::Matrix3d rotationOf(const RigidTransform& T) {
  Eigen::Matrix3d R;
  R << T.R[0], T.R[1], T.R[2], T.R[3], T.R[4], T.R[5], T.R[6], T.R[7], T.R[8];
  return R;
}

Eigen::Quaterniond quaternionOf(const RigidTransform& T) {
  Eigen::Quaterniond q(rotationOf(T));
  q.normalize();
  return q;
}

}  // namespace

RigidTransform transformFromMsg(const geometry_msgs::Transform& m) {
  const auto& q = m.rotation;
  if (q.w == 0 && q.x == 0 && q.y == 0 && q.z == 0)
    return transformFromQuaternion(m.translation.x, m.translation.y, m.translation.z, 1, 0, 0, 0);
  return transformFromQuaternion(m.translation.x, m.translation.y, m.translation.z, q.w, q.x, q.y, q.z);
}

geometry_msgs::Transform transformToMsg(const RigidTransform& T) {
  geometry_msgs::Transform m;
  m.translation.x = T.t[0];
  m.translation.y = T.t[1];
  m.translation.z = T.t[2];
  const Eigen::Quaterniond q = quaternionOf(T);
  m.rotation.w = q.w();
  m.rotation.x = q.x();
  m.rotation.y = q.y();
  m.rotation.z = q.z();
  return m;
}

geometry_msgs::Pose poseToMsg(const RigidTransform& T) {
  const geometry_msgs::Transform t = transformToMsg(T);
  geometry_msgs::Pose p;
  p.position.x = t.translation.x;
  p.position.y = t.translation.y;
  p.position.z = t.translation.z;
  p.orientation = t.rotation;
  return p;
}

Covariance6 baseCovariance(const Covariance6& camera_cov, const RigidTransform& T_map_camera,
                           const RigidTransform& T_camera_base) {
  using Mat6 = Eigen::Matrix<double, 6, 6>;
  const Eigen::Vector3d a =
      rotationOf(T_map_camera) * Eigen::Vector3d(T_camera_base.t[0], T_camera_base.t[1], T_camera_base.t[2]);
  Eigen::Matrix3d a_x;
  a_x << 0, -a.z(), a.y(), a.z(), 0, -a.x(), -a.y(), a.x(), 0;
  Mat6 J = Mat6::Identity();
  J.block<3, 3>(0, 3) = -a_x;
  Mat6 C;
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) C(r, c) = camera_cov[static_cast<size_t>(6 * r + c)];
  Mat6 out = J * C * J.transpose();
  // Symmetrise: the product is symmetric up to rounding, and consumers (EKFs) check it.
  out = 0.5 * (out + out.transpose()).eval();
  Covariance6 result;
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) result[static_cast<size_t>(6 * r + c)] = out(r, c);
  return result;
}

visualization_msgs::MarkerArray mapMarkers(const TagMap& map, const std::string& frame_id,
                                           const ros::Time& stamp) {
  constexpr double kThickness = 0.01;
  visualization_msgs::MarkerArray array;
  for (const MapTag& tag : map.tags) {
    if (!tag.has_pose) continue;
    const Eigen::Matrix3d R = rotationOf(tag.T_map_tag);
    const Eigen::Vector3d t(tag.T_map_tag.t[0], tag.T_map_tag.t[1], tag.T_map_tag.t[2]);
    visualization_msgs::Marker m;
    m.header.frame_id = frame_id;
    m.header.stamp = stamp;
    m.action = visualization_msgs::Marker::ADD;
    m.frame_locked = true;

    // The cube sits behind the printed face (tag z <= 0), so the face is the tag's z = 0 plane.
    m.ns = "tags";
    m.id = tag.id;
    m.type = visualization_msgs::Marker::CUBE;
    RigidTransform body = tag.T_map_tag;
    const Eigen::Vector3d centre = t - R.col(2) * (kThickness / 2);
    body.t = {centre.x(), centre.y(), centre.z()};
    m.pose = poseToMsg(body);
    m.scale.x = m.scale.y = tag.size;
    m.scale.z = kThickness;
    m.color.r = m.color.g = m.color.b = 0.1f;
    m.color.a = 1.0f;
    array.markers.push_back(m);

    // A white strip along the top edge (tag +y), just in front of the face: which way is up.
    m.ns = "tag_up";
    m.type = visualization_msgs::Marker::CUBE;
    const Eigen::Vector3d strip = t + R.col(1) * (0.4 * tag.size) + R.col(2) * 0.002;
    body.t = {strip.x(), strip.y(), strip.z()};
    m.pose = poseToMsg(body);
    m.scale.x = tag.size;
    m.scale.y = 0.2 * tag.size;
    m.scale.z = 0.002;
    m.color.r = m.color.g = m.color.b = 1.0f;
    array.markers.push_back(m);

    m.ns = "tag_ids";
    m.type = visualization_msgs::Marker::TEXT_VIEW_FACING;
    const Eigen::Vector3d label = t + R.col(2) * (0.5 * tag.size);
    m.pose = geometry_msgs::Pose();
    m.pose.position.x = label.x();
    m.pose.position.y = label.y();
    m.pose.position.z = label.z();
    m.pose.orientation.w = 1.0;
    m.scale.x = m.scale.y = 0;
    m.scale.z = std::max(0.05, 0.4 * tag.size);
    m.color.r = 1.0f;
    m.color.g = 0.6f;
    m.color.b = 0.0f;
    m.text = std::to_string(tag.id);
    array.markers.push_back(m);
  }
  return array;
}

}  // namespace ravven_tag
