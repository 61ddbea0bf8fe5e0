// Outputs of the detecting nodelets: tag_detections, tf, tag_detections_image (detection_output.h).
#include "common/detection_output.h"

#include <geometry_msgs/TransformStamped.h>
#include <sensor_msgs/image_encodings.h>
#include <tf2/LinearMath/Transform.h>
#include <tf2_msgs/TFMessage.h>
#include <tf2_geometry_msgs/tf2_geometry_msgs.h>

#include <opencv2/imgproc.hpp>
#include <set>
#include <sstream>

#include "common/ros_conversions.h"

namespace ravven_tag {

double TagParams::sizeOf(int id) const {
  const auto it = sizes_m.find(id);
  return it != sizes_m.end() ? it->second : default_size_m;
}

std::string TagParams::frameOf(int id) const {
  const auto it = names.find(id);
  return it != names.end() && !it->second.empty() ? it->second : frame_prefix + std::to_string(id);
}

std::vector<std::string> splitFamilies(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    const auto b = item.find_first_not_of(" \t");
    const auto e = item.find_last_not_of(" \t");
    if (b != std::string::npos) out.push_back(item.substr(b, e - b + 1));
  }
  return out;
}

namespace {

bool numberOf(const XmlRpc::XmlRpcValue& v, double* out) {
  if (v.getType() == XmlRpc::XmlRpcValue::TypeDouble) {
    *out = static_cast<double>(const_cast<XmlRpc::XmlRpcValue&>(v));
    return true;
  }
  if (v.getType() == XmlRpc::XmlRpcValue::TypeInt) {
    *out = static_cast<int>(const_cast<XmlRpc::XmlRpcValue&>(v));
    return true;
  }
  return false;
}

}  // namespace

Status readTagParams(const ros::NodeHandle& pnh, TagParams* p) {
  std::string families;
  if (pnh.getParam("families", families)) {
    std::vector<std::string> f = splitFamilies(families);
    if (f.empty()) return Status::Error(StatusCode::kInvalidArgument, "~families is empty");
    p->families = f;
  }
  pnh.param("tag_size", p->default_size_m, p->default_size_m);
  pnh.param("tag_frame_prefix", p->frame_prefix, p->frame_prefix);
  pnh.param("publish_tf", p->publish_tf, p->publish_tf);
  pnh.param("invert_tf", p->invert_tf, p->invert_tf);
  if (!std::isfinite(p->default_size_m) || p->default_size_m < 0)
    return Status::Error(StatusCode::kInvalidArgument, "~tag_size must be >= 0 (0 = unknown)");

  XmlRpc::XmlRpcValue tags;
  if (!pnh.getParam("standalone_tags", tags)) return Status::Ok();
  if (tags.getType() != XmlRpc::XmlRpcValue::TypeArray)
    return Status::Error(StatusCode::kInvalidArgument,
                         "~standalone_tags must be a list of {id, size, name}");
  for (int i = 0; i < tags.size(); ++i) {
    XmlRpc::XmlRpcValue& t = tags[i];
    const std::string where = "~standalone_tags[" + std::to_string(i) + "]";
    if (t.getType() != XmlRpc::XmlRpcValue::TypeStruct || !t.hasMember("id") ||
        t["id"].getType() != XmlRpc::XmlRpcValue::TypeInt)
      return Status::Error(StatusCode::kInvalidArgument, where + " needs an integer id");
    const int id = static_cast<int>(t["id"]);
    double size = 0;
    if (!t.hasMember("size") || !numberOf(t["size"], &size) || !std::isfinite(size) || size <= 0)
      return Status::Error(StatusCode::kInvalidArgument, where + " needs a size > 0 (metres)");
    p->sizes_m[id] = size;
    if (t.hasMember("name")) {
      if (t["name"].getType() != XmlRpc::XmlRpcValue::TypeString)
        return Status::Error(StatusCode::kInvalidArgument, where + ": name must be a string");
      p->names[id] = static_cast<std::string>(t["name"]);
    }
  }
  return Status::Ok();
}

void CameraInfoCache::set(const sensor_msgs::CameraInfoConstPtr& info) {
  std::lock_guard<std::mutex> lock(mutex_);
  info_ = info;
}

sensor_msgs::CameraInfoConstPtr CameraInfoCache::get() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return info_;
}

void DetectionOutput::init(StageNodelet* owner, const TagParams& params) {
  owner_ = owner;
  params_ = params;
  detections_pub_ = owner->advertiseLazy<TagDetectionArray>("tag_detections", 10);
  image_pub_ = owner->advertiseLazy<sensor_msgs::Image>("tag_detections_image", 2);
  ros::NodeHandle nh;
  tf_pub_ = nh.advertise<tf2_msgs::TFMessage>("/tf", 100);
}

const CameraIntrinsics* DetectionOutput::camera(const CameraInfoCache& cache, int width, int height,
                                                CameraIntrinsics* storage) {
  const sensor_msgs::CameraInfoConstPtr info = cache.get();
  if (!info) {
    owner_->setWarning("camera_info", "no camera_info received: detections without pose");
    return nullptr;
  }
  owner_->noteInput("camera_info", bufferOf(*info));
  const Status st = cameraFromInfo(*info, width, height, storage);
  if (!st.ok()) {
    owner_->setWarning("camera_info", "broken camera_info: detections without pose");
    owner_->reportError("camera_info: " + st.message + " (detections without pose)");
    return nullptr;
  }
  owner_->setWarning("camera_info", "");
  return storage;
}

void DetectionOutput::publish(const DetectionResult& result, const std_msgs::Header& header,
                              ImageView<const uint8_t> gray) {
  TagDetectionArray::Ptr msg = boost::make_shared<TagDetectionArray>();
  detectionsToMsg(
      result, header, [this](int id) { return params_.sizeOf(id); }, msg.get());

  // Unknown sizes: only a problem when a pose was asked for (a camera was given).
  std::set<int> unknown;
  if (!result.pose_status.empty())
    for (const Detection& d : result.detections)
      if (!(params_.sizeOf(d.id) > 0)) unknown.insert(d.id);
  std::string text;
  for (int id : unknown) text += (text.empty() ? "" : ", ") + std::to_string(id);
  owner_->setWarning("tag size",
                     unknown.empty() ? "" : "unknown size of tag(s) " + text + ": no pose, no tf");

  owner_->publishShared(detections_pub_, msg);
  if (params_.publish_tf) publishTf(*msg);
  if (wantsImage()) publishImage(*msg, gray);
}

void DetectionOutput::publishTf(const TagDetectionArray& msg) {
  if (msg.header.frame_id.empty()) {
    bool any = false;
    for (const auto& d : msg.detections) any = any || d.pose_valid;
    owner_->setWarning("frame_id", any ? "image has no frame_id: no tf" : "");
    return;
  }
  owner_->setWarning("frame_id", "");
  tf2_msgs::TFMessage::Ptr out = boost::make_shared<tf2_msgs::TFMessage>();
  std::vector<geometry_msgs::TransformStamped>& transforms = out->transforms;
  std::set<std::string> seen;
  for (const auto& d : msg.detections) {
    if (!d.pose_valid || d.id.empty()) continue;
    const std::string child = params_.frameOf(d.id[0]);
    // Two detections of one id (two printed copies): one transform per frame name, the first.
    if (!seen.insert(child).second) continue;
    tf2::Transform camera_from_tag;
    tf2::fromMsg(d.pose.pose.pose, camera_from_tag);
    geometry_msgs::TransformStamped t;
    t.header.stamp = msg.header.stamp;
    if (params_.invert_tf) {
      t.header.frame_id = child;
      t.child_frame_id = msg.header.frame_id;
      t.transform = tf2::toMsg(camera_from_tag.inverse());
    } else {
      t.header.frame_id = msg.header.frame_id;
      t.child_frame_id = child;
      t.transform = tf2::toMsg(camera_from_tag);
    }
    transforms.push_back(std::move(t));
  }
  if (!transforms.empty()) tf_pub_.publish(out);
}

void DetectionOutput::publishImage(const TagDetectionArray& msg, ImageView<const uint8_t> gray) {
  if (gray.empty()) return;
  sensor_msgs::Image::Ptr out = boost::make_shared<sensor_msgs::Image>();
  out->header = msg.header;
  out->width = static_cast<uint32_t>(gray.width);
  out->height = static_cast<uint32_t>(gray.height);
  out->encoding = sensor_msgs::image_encodings::BGR8;
  out->step = out->width * 3;
  out->data.resize(static_cast<std::size_t>(out->step) * out->height);
  // Drawn in place in the message's buffer.
  cv::Mat bgr(gray.height, gray.width, CV_8UC3, out->data.data(), out->step);
  const cv::Mat g(gray.height, gray.width, CV_8UC1, const_cast<uint8_t*>(gray.data),
                  static_cast<std::size_t>(gray.stride));
  cv::cvtColor(g, bgr, cv::COLOR_GRAY2BGR);
  for (const auto& d : msg.detections) {
    cv::Point2d p[4];
    for (int j = 0; j < 4; ++j) p[j] = cv::Point2d(d.corners[2 * j], d.corners[2 * j + 1]);
    // Edge colours as AprilTag's demo: the bottom edge (p0 -> p1) red, the right one green.
    const cv::Scalar colours[4] = {cv::Scalar(0, 0, 255), cv::Scalar(0, 255, 0),
                                   cv::Scalar(255, 0, 0), cv::Scalar(255, 0, 255)};
    for (int j = 0; j < 4; ++j) cv::line(bgr, p[j], p[(j + 1) % 4], colours[j], 2, cv::LINE_AA);
    const std::string label =
        std::to_string(d.id.empty() ? -1 : d.id[0]) + (d.pose_valid ? "" : "?");
    cv::putText(bgr, label, cv::Point2d(d.centre[0] - 8, d.centre[1] + 6), cv::FONT_HERSHEY_SIMPLEX,
                0.7, cv::Scalar(0, 255, 255), 2, cv::LINE_AA);
  }
  owner_->publishShared(image_pub_, out);
}

}  // namespace ravven_tag
