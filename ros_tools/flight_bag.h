// The synthetic flight (flight_scenario.h) as a rosbag, and read back with its ground truth:
// what make_flight_bag writes and bag_bench, demo_flight.sh and the flight rostests read.
//
// Bag layout (docs/flight_bag.md):
//   /camera/image_raw    sensor_msgs/Image mono8, 752x480, frame_id `camera`, one per frame
//   /camera/camera_info  sensor_msgs/CameraInfo, same stamp, plumb_bob with D = 0
//   /tf                  map -> camera at every frame's stamp (the ground truth)
//   /tf_static           map -> tag_<id> for every floor tag, one latched message
// Bag time = header stamp; frame i is stamped stamp0 + i / rate.
#pragma once

#include <functional>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>

#include "ros_tools/flight_scenario.h"
#include "ravven_tag/TagDetection.h"
#include "ravven_tag/status.h"

namespace ravven_tag {
namespace flight {

constexpr const char* kImageTopic = "/camera/image_raw";
constexpr const char* kCameraInfoTopic = "/camera/camera_info";
constexpr const char* kMapFrame = "map";
constexpr const char* kCameraFrame = "camera";

// CameraInfo of the flight's camera (no distortion), stamped.
sensor_msgs::CameraInfo cameraInfoMsg(const FlightSpec& spec, double stamp_s);
// A mono8 image message over a copy of `image` (CV_8UC1).
sensor_msgs::ImagePtr imageMsg(const cv::Mat& image, double stamp_s);

// Renders the whole flight into `path` (LZ4-compressed chunks unless !compress). `progress` is
// called after every frame. Errors: rendering, or the bag cannot be written (the message says
// which). Never throws.
Status writeFlightBag(const FlightSpec& spec, const std::string& path, bool compress,
                      const std::function<void(const FrameTruth&, const cv::Mat& image, int frames)>& progress);

// The flight's tag map (tag_map.h native format: frame_id map, one `tags:` entry per floor tag
// with its exact map -> tag_<id> pose in apriltag_ros's tag frame, as in /tf_static), the map
// the Localizer needs to fly the bag. flightMapPath: where make_flight_bag writes it beside a bag
// (OUT.bag -> OUT_map.yaml). Errors: the file cannot be written. Never throws.
std::string flightMapYaml(const FlightSpec& spec);
std::string flightMapPath(const std::string& bag_path);
Status writeFlightMap(const FlightSpec& spec, const std::string& path);

struct FlightBag {
  std::vector<sensor_msgs::ImageConstPtr> images;       // in bag order (empty if not loaded)
  std::vector<sensor_msgs::CameraInfoConstPtr> infos;   // the latest info at each image
  std::vector<double> stamps_s;                         // each image's header stamp
  std::vector<ros::Time> stamps;                        // the same, exact
  // Ground truth, where the bag has it: map -> camera at each image's stamp, map -> tag_<id>.
  std::vector<bool> has_truth;
  std::vector<Eigen::Isometry3d, Eigen::aligned_allocator<Eigen::Isometry3d>> map_from_camera;
  std::map<int, Eigen::Isometry3d, std::less<int>,
           Eigen::aligned_allocator<std::pair<const int, Eigen::Isometry3d>>> map_from_tag;
  std::string image_topic, info_topic;
  double rate_hz = 0.0;  // from the median stamp difference
};

// Reads a bag: the first sensor_msgs/Image topic (or `image_topic` when not empty), the
// CameraInfo topic beside it, and the ground truth from /tf and /tf_static when present (a bag
// without them reads fine: has_truth all false). load_images = false keeps only stamps and
// truth. Errors: unreadable bag, no image topic, no frames. Never throws.
Status readFlightBag(const std::string& path, const std::string& image_topic, bool load_images,
                     FlightBag* out);

// Error of one detection's pose against the truth of frame `frame`: position error (metres),
// rotation error (degrees), true distance camera -> tag (metres). False when there is no truth
// for that frame or tag, or the detection has no valid pose.
struct PoseError {
  double position_m = 0.0;
  double rotation_deg = 0.0;
  double distance_m = 0.0;
  Eigen::Vector3d true_camera_from_tag = Eigen::Vector3d::Zero();
  Eigen::Vector3d est_camera_from_tag = Eigen::Vector3d::Zero();
};
bool poseError(const FlightBag& bag, int frame, const TagDetection& det, PoseError* err);
bool poseError(const FlightBag& bag, int frame, int tag_id, const Eigen::Isometry3d& camera_from_tag,
               PoseError* err);

// The camera's position in the map implied by one tag's estimate (map_from_tag * inverse of the
// estimated camera_from_tag): what the plot draws against the true track.
bool cameraPositionFromTag(const FlightBag& bag, int tag_id, const Eigen::Isometry3d& camera_from_tag,
                           Eigen::Vector3d* map_position);

// A TagDetection's pose as an isometry.
Eigen::Isometry3d detectionPose(const TagDetection& det);

}  // namespace flight
}  // namespace ravven_tag
