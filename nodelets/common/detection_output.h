// The outputs shared by the three detecting nodelets (QuadDecodePose, Detector,
// AprilTag3Detector), stage 8 `pose` and after (docs/design.md "ROS layer"): tag sizes and frame names
// from parameters, the camera_info cache, and publishing of `tag_detections`, tf and the lazy
// `tag_detections_image`. One code path, so the backends are interchangeable.
//
// Parameters (private):
//   ~families          comma-separated libapriltag names (default tag36h11)
//   ~tag_size          default tag edge in metres (outer edge of the black border), 0 = unknown
//   ~standalone_tags   apriltag_ros format: [{id: 3, size: 0.16, name: pad}, ...]; name = child
//   frame ~tag_frame_prefix  child frame of a tag without a name: <prefix><id> (default tag_)
//   ~publish_tf        broadcast camera -> tag (default true)
//   ~invert_tf         broadcast tag -> camera instead (several cameras seeing one tag; default
//   false)
// A detection of unknown size is published with size 0 and pose_valid false, gets no tf and sets a
// WARN diagnostic.
#pragma once

#include <sensor_msgs/CameraInfo.h>

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "common/stage_nodelet.h"
#include "ravven_tag/TagDetectionArray.h"
#include "ravven_tag/detector.h"
#include "ravven_tag/image.h"

namespace ravven_tag {

struct TagParams {
  std::vector<std::string> families = {"tag36h11"};
  double default_size_m = 0.0;
  std::map<int, double> sizes_m;
  std::map<int, std::string> names;
  std::string frame_prefix = "tag_";
  bool publish_tf = true;
  bool invert_tf = false;

  double sizeOf(int id) const;
  std::string frameOf(int id) const;
};

// Reads the parameters above; an error names the bad one (the defaults stay in place for it).
Status readTagParams(const ros::NodeHandle& pnh, TagParams* params);
// "tag36h11, tag25h9" -> {"tag36h11", "tag25h9"} (empty entries dropped).
std::vector<std::string> splitFamilies(const std::string& text);

// The latest camera_info (thread-safe).
class CameraInfoCache {
 public:
  void set(const sensor_msgs::CameraInfoConstPtr& info);
  sensor_msgs::CameraInfoConstPtr get() const;

 private:
  mutable std::mutex mutex_;
  sensor_msgs::CameraInfoConstPtr info_;
};

class DetectionOutput {
 public:
  // Advertises tag_detections, tag_detections_image (lazy) through `owner`, and /tf (as
  // tf2_ros::TransformBroadcaster does: tf2_msgs/TFMessage, queue 100). `params` are the owner's
  // (read once in onInit).
  void init(StageNodelet* owner, const TagParams& params);

  // Intrinsics for an image of width x height from the cache: null with a WARN when none was
  // received yet, null with an ERROR (reported, frame kept) when it is broken.
  const CameraIntrinsics* camera(const CameraInfoCache& cache, int width, int height,
                                 CameraIntrinsics* storage);

  // Publishes the detections (header = the image's), then tf for every valid pose, then the
  // annotated image when it has subscribers (drawn on `gray`). tf goes out as a shared message,
  // not through tf2_ros::TransformBroadcaster::sendTransform, which publishes by reference: roscpp
  // then serializes it even for a subscriber in the same process and that subscriber deserializes
  // it (40-60 us a frame here, on the publishing thread, before the detections went out).
  void publish(const DetectionResult& result, const std_msgs::Header& header,
               ImageView<const uint8_t> gray);

  bool wantsImage() const { return StageNodelet::wanted(image_pub_); }

 private:
  void publishTf(const TagDetectionArray& msg);
  void publishImage(const TagDetectionArray& msg, ImageView<const uint8_t> gray);

  StageNodelet* owner_ = nullptr;
  TagParams params_;
  ros::Publisher detections_pub_, image_pub_;
  ros::Publisher tf_pub_;
};

}  // namespace ravven_tag
