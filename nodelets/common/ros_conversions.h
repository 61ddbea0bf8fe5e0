// Conversions between the ROS messages and the ROS-free core, shared by every nodelet and ROS
// program of the package. Nothing here runs an algorithm: checks, views and field copies only.
//
// Zero copy: imageView() is a view over the message's own buffer, planeView() over one plane of a
// stacked-planes message that a stage allocated once and writes in place.
//
// Stacked planes (the chain's intermediate images): a sensor_msgs/Image whose height is
// `planes * frame_height`, plane p in rows [p * frame_height, (p + 1) * frame_height), one
// encoding for all planes (mono8 or 16SC1, step = width * element size). The chain uses
//   preprocess/smoothed   16SC1, 1 plane : Gaussian-smoothed gray, Q13
//   gradient/planes       16SC1, 2 planes: magnitude Q13, theta Q13
//   binarize/planes       mono8, 4 planes: the binary planes N, NW, W, SW (0 background)
#pragma once
#include <array>
#include <functional>
#include <string>

#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>

#include "ravven_tag/StageTimings.h"
#include "ravven_tag/SegmentArray.h"
#include "ravven_tag/TagDetectionArray.h"
#include "ravven_tag/detector.h"
#include "ravven_tag/image.h"
#include "ravven_tag/preprocess.h"
#include "ravven_tag/segmenter.h"
#include "ravven_tag/status.h"

namespace ravven_tag {

// A camera image (mono8, rgb8, bgr8; anything else, or a size/step/data mismatch, or a size the
// front end refuses, is an error naming the problem). `view.width` is in pixels.
// front_end_limits: refuse images beyond the front end's 2048 x 2048 (the stage nodelets); false
// checks only the minimum (the fused Detector decimates larger images, libapriltag has no limit).
Status imageView(const sensor_msgs::Image& msg, PixelFormat* format, ImageView<const uint8_t>* view,
                 bool front_end_limits = true);

// Allocates a stacked-planes message (see above) for `planes` planes of width x frame_height,
// header copied from `header`. The buffer is sized once here; the caller writes it in place.
template <typename T>
void allocatePlanes(const std_msgs::Header& header, int width, int frame_height, int planes,
                    sensor_msgs::Image* msg);

// Plane `p` of a stacked-planes message, mutable or const. Checks encoding, sizes and step;
// `frame_height` is msg.height / planes.
template <typename T>
Status planeView(sensor_msgs::Image& msg, int planes, int p, ImageView<T>* view);
template <typename T>
Status planeView(const sensor_msgs::Image& msg, int planes, int p, ImageView<const T>* view);

// Segments of the four directions <-> SegmentArray (features included when present).
void segmentsToMsg(const std::array<SegmentList, kNumDirections>& lists, int width, int height,
                   SegmentArray* msg);
// Checks direction order, counts, coordinates inside width x height; error names the problem.
Status segmentsFromMsg(const SegmentArray& msg, std::array<SegmentList, kNumDirections>* lists);

// Intrinsics from camera_info: K and, for plumb_bob / rational_polynomial (first five), D.
// Missing (all-zero K), non-finite or non-positive focal lengths, a size that disagrees with the
// image (when image_width/height are given) and unknown distortion models are errors.
Status cameraFromInfo(const sensor_msgs::CameraInfo& info, int image_width, int image_height,
                      CameraIntrinsics* camera);

// Detections (and poses when result.poses is filled) into a TagDetectionArray. Poses are in
// apriltag_ros's tag frame (pose.h toApriltagRosFrame), covariance reordered to ROS's
// (x, y, z, rx, ry, rz). `size_of(id)` gives the tag size used (0 unknown).
void detectionsToMsg(const DetectionResult& result, const std_msgs::Header& header,
                     const std::function<double(int)>& size_of, TagDetectionArray* msg);

// Stage timings into a StageTimings message.
void timingsToMsg(const std::vector<StageTiming>& timings, const std_msgs::Header& header,
                  StageTimings* msg);

// ROS image encoding of the element type of a stacked-planes message.
template <typename T>
const char* planeEncoding();

}  // namespace ravven_tag
