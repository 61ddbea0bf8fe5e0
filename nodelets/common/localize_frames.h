// Stage 9 `localize`, ROS side (docs/design.md "Localize"): the frame algebra between the core
// Localizer's camera pose and what a flight controller wants (base_link in map, REP-103/105), and
// the map's RViz markers. Used by the Localizer nodelet (nodelets/localizer_nodelet.cpp); no
// algorithm here beyond composing transforms and moving a covariance between frames.
//
// Covariance convention (the core's, localizer.h): 6x6 row-major, order (x, y, z, rx, ry, rz),
// t' = t + dt (metres, map axes) and R' = exp([dr]x) R (radians, map axes). The base_link
// covariance keeps exactly this convention, so the camera -> base_link change is the adjoint of
// the extrinsic in it (see baseCovariance()).
#pragma once

#include <geometry_msgs/Pose.h>
#include <geometry_msgs/Transform.h>
#include <ros/time.h>
#include <visualization_msgs/MarkerArray.h>

#include <array>
#include <string>

#include "ravven_tag/tag_map.h"

namespace ravven_tag {

using Covariance6 = std::array<double, 36>;

// geometry_msgs <-> RigidTransform (a non-unit quaternion is normalised; a zero one is identity).
RigidTransform transformFromMsg(const geometry_msgs::Transform& m);
geometry_msgs::Transform transformToMsg(const RigidTransform& T);
geometry_msgs::Pose poseToMsg(const RigidTransform& T);

// The covariance of T_map_base = T_map_camera * T_camera_base from that of T_map_camera, both in
// the convention above. A rotation dr of the camera (about map axes) rotates base_link by the same
// dr and swings its origin on the lever arm a = R_map_camera * t_camera_base (the base origin
// seen from the camera centre, map axes): dt_base = dt_cam - [a]x dr. Hence
// J = [[I, -[a]x], [0, I]] and cov_base = J cov_cam J^T.
Covariance6 baseCovariance(const Covariance6& camera_cov, const RigidTransform& T_map_camera,
                           const RigidTransform& T_camera_base);

// The map's tags for RViz, in `frame_id`: per placed tag a thin cube (size x size x 1 cm, black,
// its face at the tag's z = 0, sunk behind it), a small white plane marking its top edge (so the
// tag's "up" is visible), and a text marker "<id>" in front of its face. Namespaces "tags",
// "tag_up", "tag_ids"; marker id = tag id.
visualization_msgs::MarkerArray mapMarkers(const TagMap& map, const std::string& frame_id,
                                           const ros::Time& stamp);

}  // namespace ravven_tag
