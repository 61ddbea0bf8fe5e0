// The synthetic flight as a rosbag (flight_bag.h): writing with rosbag::Bag, reading back the
// frames and the ground truth tf.
#include "ros_tools/flight_bag.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <boost/make_shared.hpp>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <tf2_msgs/TFMessage.h>

namespace ravven_tag {
namespace flight {
namespace {

geometry_msgs::TransformStamped transformMsg(const Eigen::Isometry3d& pose, const std::string& parent,
                                             const std::string& child, const ros::Time& stamp) {
  geometry_msgs::TransformStamped t;
  t.header.stamp = stamp;
  t.header.frame_id = parent;
  t.child_frame_id = child;
  t.transform.translation.x = pose.translation().x();
  t.transform.translation.y = pose.translation().y();
  t.transform.translation.z = pose.translation().z();
  const Eigen::Quaterniond q(pose.linear());
  t.transform.rotation.x = q.x();
  t.transform.rotation.y = q.y();
  t.transform.rotation.z = q.z();
  t.transform.rotation.w = q.w();
  return t;
}

Eigen::Isometry3d poseOf(const geometry_msgs::Transform& t) {
  Eigen::Isometry3d p = Eigen::Isometry3d::Identity();
  p.linear() = Eigen::Quaterniond(t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z)
                   .normalized()
                   .toRotationMatrix();
  p.translation() = Eigen::Vector3d(t.translation.x, t.translation.y, t.translation.z);
  return p;
}

// "tag_<id>" -> id, or -1.
int tagIdOf(const std::string& frame) {
  const std::string prefix = "tag_";
  if (frame.compare(0, prefix.size(), prefix) != 0 || frame.size() == prefix.size()) return -1;
  int id = 0;
  for (size_t i = prefix.size(); i < frame.size(); ++i) {
    if (frame[i] < '0' || frame[i] > '9' || id > 1000000) return -1;
    id = id * 10 + (frame[i] - '0');
  }
  return id;
}

}  // namespace

sensor_msgs::CameraInfo cameraInfoMsg(const FlightSpec& spec, double stamp_s) {
  sensor_msgs::CameraInfo info;
  info.header.stamp = ros::Time(stamp_s);
  info.header.frame_id = kCameraFrame;
  info.width = static_cast<uint32_t>(spec.camera.width);
  info.height = static_cast<uint32_t>(spec.camera.height);
  info.distortion_model = "plumb_bob";
  info.D = {0.0, 0.0, 0.0, 0.0, 0.0};
  info.K = {spec.camera.fx, 0.0, spec.camera.cx, 0.0, spec.camera.fy, spec.camera.cy, 0.0, 0.0, 1.0};
  info.R = {1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0};
  info.P = {spec.camera.fx, 0.0, spec.camera.cx, 0.0, 0.0, spec.camera.fy, spec.camera.cy, 0.0,
            0.0, 0.0, 1.0, 0.0};
  return info;
}

sensor_msgs::ImagePtr imageMsg(const cv::Mat& image, double stamp_s) {
  auto msg = boost::make_shared<sensor_msgs::Image>();
  msg->header.stamp = ros::Time(stamp_s);
  msg->header.frame_id = kCameraFrame;
  msg->width = static_cast<uint32_t>(image.cols);
  msg->height = static_cast<uint32_t>(image.rows);
  msg->encoding = "mono8";
  msg->is_bigendian = 0;
  msg->step = static_cast<uint32_t>(image.cols);
  msg->data.resize(static_cast<size_t>(image.cols) * image.rows);
  for (int y = 0; y < image.rows; ++y) {
    std::copy(image.ptr<uint8_t>(y), image.ptr<uint8_t>(y) + image.cols,
              msg->data.begin() + static_cast<size_t>(y) * image.cols);
  }
  return msg;
}

Status writeFlightBag(const FlightSpec& spec, const std::string& path, bool compress,
                      const std::function<void(const FrameTruth&, const cv::Mat& image, int frames)>& progress) {
  try {
    rosbag::Bag bag;
    bag.open(path, rosbag::bagmode::Write);
    if (compress) bag.setCompression(rosbag::compression::LZ4);

    // /tf_static as a latched connection, so `rosbag play` republishes it latched, as
    // static_transform_publisher would.
    const ros::Time t0(spec.stamp0_s);
    tf2_msgs::TFMessage statics;
    for (const FlightTag& tag : flightTags(spec)) {
      statics.transforms.push_back(
          transformMsg(tag.map_from_tag, kMapFrame, "tag_" + std::to_string(tag.id), t0));
    }
    // (A connection header given to write() replaces the default one whole: type, md5sum and
    // definition must be in it.)
    auto latched = boost::make_shared<ros::M_string>();
    (*latched)["type"] = ros::message_traits::datatype(statics);
    (*latched)["md5sum"] = ros::message_traits::md5sum(statics);
    (*latched)["message_definition"] = ros::message_traits::definition(statics);
    (*latched)["latching"] = "1";
    (*latched)["callerid"] = "/make_flight_bag";
    bag.write("/tf_static", t0, statics, latched);

    const int frames = frameCount(spec);
    for (int i = 0; i < frames; ++i) {
      cv::Mat image;
      FrameTruth truth;
      Status st = renderFrame(spec, i, &image, &truth);
      if (!st.ok()) return st;
      const ros::Time stamp(truth.stamp_s);
      bag.write(kImageTopic, stamp, imageMsg(image, truth.stamp_s));
      bag.write(kCameraInfoTopic, stamp, cameraInfoMsg(spec, truth.stamp_s));
      tf2_msgs::TFMessage tf;
      tf.transforms.push_back(transformMsg(truth.map_from_camera, kMapFrame, kCameraFrame, stamp));
      bag.write("/tf", stamp, tf);
      if (progress) progress(truth, image, frames);
    }
    bag.close();
  } catch (const std::exception& e) {
    return Status::Error(StatusCode::kIoError, "writing " + path + ": " + e.what());
  }
  return Status::Ok();
}

Status readFlightBag(const std::string& path, const std::string& image_topic, bool load_images,
                     FlightBag* out) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "null output");
  *out = FlightBag();
  try {
    rosbag::Bag bag;
    bag.open(path, rosbag::bagmode::Read);
    // Pick the topics: the image topic named, else the first Image topic; its CameraInfo is the
    // one in the same namespace (or, failing that, the first CameraInfo topic).
    rosbag::View all(bag);
    std::vector<std::string> images, infos;
    for (const rosbag::ConnectionInfo* c : all.getConnections()) {
      if (c->datatype == "sensor_msgs/Image") images.push_back(c->topic);
      if (c->datatype == "sensor_msgs/CameraInfo") infos.push_back(c->topic);
    }
    if (!image_topic.empty()) {
      if (std::find(images.begin(), images.end(), image_topic) == images.end()) {
        return Status::Error(StatusCode::kInvalidArgument,
                             path + ": no sensor_msgs/Image topic '" + image_topic + "'");
      }
      out->image_topic = image_topic;
    } else if (!images.empty()) {
      std::sort(images.begin(), images.end());
      out->image_topic = images.front();
    } else {
      return Status::Error(StatusCode::kInvalidArgument, path + ": no sensor_msgs/Image topic");
    }
    const std::string ns = out->image_topic.substr(0, out->image_topic.rfind('/') + 1);
    for (const std::string& t : infos) {
      if (out->info_topic.empty() || t.compare(0, ns.size(), ns) == 0) out->info_topic = t;
    }

    std::map<int64_t, Eigen::Isometry3d, std::less<int64_t>,
             Eigen::aligned_allocator<std::pair<const int64_t, Eigen::Isometry3d>>> camera_truth;
    sensor_msgs::CameraInfoConstPtr last_info;
    std::vector<int64_t> image_ns;  // exact stamps (a double loses nanoseconds at 1.6e9 s)
    rosbag::View view(bag);
    for (const rosbag::MessageInstance& m : view) {
      const std::string& topic = m.getTopic();
      if (topic == out->image_topic) {
        auto img = m.instantiate<sensor_msgs::Image>();
        if (!img) continue;
        out->stamps_s.push_back(img->header.stamp.toSec());
        image_ns.push_back(static_cast<int64_t>(img->header.stamp.toNSec()));
        out->stamps.push_back(img->header.stamp);
        out->infos.push_back(last_info);
        if (load_images) out->images.push_back(img);
      } else if (topic == out->info_topic) {
        last_info = m.instantiate<sensor_msgs::CameraInfo>();
        // An info written just after its image (as make_flight_bag does) belongs to it.
        if (last_info && !out->stamps_s.empty() && !out->infos.back() &&
            std::abs(out->stamps_s.back() - last_info->header.stamp.toSec()) < 1e-6) {
          out->infos.back() = last_info;
        }
      } else if (topic == "/tf" || topic == "/tf_static") {
        auto tf = m.instantiate<tf2_msgs::TFMessage>();
        if (!tf) continue;
        for (const geometry_msgs::TransformStamped& t : tf->transforms) {
          if (t.header.frame_id != kMapFrame) continue;
          const int id = tagIdOf(t.child_frame_id);
          if (id >= 0) {
            out->map_from_tag[id] = poseOf(t.transform);
          } else if (t.child_frame_id == kCameraFrame) {
            camera_truth[static_cast<int64_t>(t.header.stamp.toNSec())] = poseOf(t.transform);
          }
        }
      }
    }
    bag.close();
    if (out->stamps_s.empty()) {
      return Status::Error(StatusCode::kInvalidArgument, path + ": no frames on " + out->image_topic);
    }
    out->has_truth.assign(out->stamps_s.size(), false);
    out->map_from_camera.assign(out->stamps_s.size(), Eigen::Isometry3d::Identity());
    for (size_t i = 0; i < out->stamps_s.size(); ++i) {
      auto it = camera_truth.find(image_ns[i]);
      if (it != camera_truth.end()) {
        out->has_truth[i] = true;
        out->map_from_camera[i] = it->second;
      }
    }
    std::vector<double> dt;
    for (size_t i = 1; i < out->stamps_s.size(); ++i) dt.push_back(out->stamps_s[i] - out->stamps_s[i - 1]);
    if (!dt.empty()) {
      std::nth_element(dt.begin(), dt.begin() + dt.size() / 2, dt.end());
      if (dt[dt.size() / 2] > 0.0) out->rate_hz = 1.0 / dt[dt.size() / 2];
    }
  } catch (const std::exception& e) {
    return Status::Error(StatusCode::kIoError, "reading " + path + ": " + e.what());
  }
  return Status::Ok();
}

Eigen::Isometry3d detectionPose(const TagDetection& det) {
  const geometry_msgs::Pose& p = det.pose.pose.pose;
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = Eigen::Quaterniond(p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z)
                   .normalized()
                   .toRotationMatrix();
  t.translation() = Eigen::Vector3d(p.position.x, p.position.y, p.position.z);
  return t;
}

bool poseError(const FlightBag& bag, int frame, int tag_id, const Eigen::Isometry3d& camera_from_tag,
               PoseError* err) {
  if (frame < 0 || frame >= static_cast<int>(bag.has_truth.size()) || !bag.has_truth[frame]) return false;
  auto it = bag.map_from_tag.find(tag_id);
  if (it == bag.map_from_tag.end()) return false;
  const Eigen::Isometry3d truth = bag.map_from_camera[frame].inverse() * it->second;
  err->true_camera_from_tag = truth.translation();
  err->est_camera_from_tag = camera_from_tag.translation();
  err->position_m = (truth.translation() - camera_from_tag.translation()).norm();
  err->rotation_deg =
      Eigen::AngleAxisd(truth.linear().transpose() * camera_from_tag.linear()).angle() * 180.0 / M_PI;
  err->distance_m = truth.translation().norm();
  return true;
}

bool poseError(const FlightBag& bag, int frame, const TagDetection& det, PoseError* err) {
  if (!det.pose_valid || det.id.size() != 1) return false;
  return poseError(bag, frame, det.id[0], detectionPose(det), err);
}

bool cameraPositionFromTag(const FlightBag& bag, int tag_id, const Eigen::Isometry3d& camera_from_tag,
                           Eigen::Vector3d* map_position) {
  auto it = bag.map_from_tag.find(tag_id);
  if (it == bag.map_from_tag.end()) return false;
  *map_position = (it->second * camera_from_tag.inverse()).translation();
  return true;
}

std::string flightMapYaml(const FlightSpec& spec) {
  std::string y =
      "# Tag map of the synthetic flight (make_flight_bag, docs/flight_bag.md; format: docs/tag_map.md,\n"
      "# native). Floor tags face up, apriltag_ros tag frame: map -> tag_<id> as in the bag's /tf_static.\n"
      "frame_id: map\n"
      "tags:\n";
  char line[256];
  for (const FlightTag& tag : flightTags(spec)) {
    const Eigen::Vector3d p = tag.map_from_tag.translation();
    const Eigen::Quaterniond q(tag.map_from_tag.linear());
    std::snprintf(line, sizeof(line),
                  "  - {id: %d, size: %.6f, pose: {x: %.6f, y: %.6f, z: %.6f, qw: %.9f, qx: %.9f, qy: %.9f, "
                  "qz: %.9f}}\n",
                  tag.id, tag.size_m, p.x(), p.y(), p.z(), q.w(), q.x(), q.y(), q.z());
    y += line;
  }
  return y;
}

std::string flightMapPath(const std::string& bag_path) {
  const std::string ext = ".bag";
  const bool has_ext = bag_path.size() > ext.size() &&
                       bag_path.compare(bag_path.size() - ext.size(), ext.size(), ext) == 0;
  return (has_ext ? bag_path.substr(0, bag_path.size() - ext.size()) : bag_path) + "_map.yaml";
}

Status writeFlightMap(const FlightSpec& spec, const std::string& path) {
  const std::string yaml = flightMapYaml(spec);
  FILE* f = std::fopen(path.c_str(), "w");
  if (!f) return Status::Error(StatusCode::kIoError, "cannot write the map " + path);
  const bool ok = std::fwrite(yaml.data(), 1, yaml.size(), f) == yaml.size();
  if (std::fclose(f) != 0 || !ok) return Status::Error(StatusCode::kIoError, "cannot write the map " + path);
  return Status::Ok();
}

}  // namespace flight
}  // namespace ravven_tag
