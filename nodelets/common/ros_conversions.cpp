// Conversions between the ROS messages and the core (see ros_conversions.h).
#include "common/ros_conversions.h"

#include <cmath>
#include <cstring>

#include <sensor_msgs/image_encodings.h>

#include "ravven_tag/pose.h"

namespace ravven_tag {

namespace enc = sensor_msgs::image_encodings;

Status imageView(const sensor_msgs::Image& msg, PixelFormat* format, ImageView<const uint8_t>* view,
                 bool front_end_limits) {
  if (!parsePixelFormat(msg.encoding.c_str(), format))
    return Status::Error(StatusCode::kUnsupportedEncoding,
                         "encoding '" + msg.encoding + "' not supported (mono8, rgb8, bgr8)");
  if (msg.width == 0 || msg.height == 0 || msg.data.empty())
    return Status::Error(StatusCode::kInvalidArgument, "empty image (" + std::to_string(msg.width) + "x" +
                                                           std::to_string(msg.height) + ")");
  Status st = checkFrameSize(static_cast<int>(msg.width), static_cast<int>(msg.height), front_end_limits);
  if (!st.ok()) return st;
  const std::size_t bpp = *format == PixelFormat::kMono8 ? 1 : 3;
  if (msg.step < msg.width * bpp)
    return Status::Error(StatusCode::kInvalidArgument, "step " + std::to_string(msg.step) + " < width * " +
                                                           std::to_string(bpp) + " bytes");
  if (msg.data.size() < static_cast<std::size_t>(msg.step) * msg.height)
    return Status::Error(StatusCode::kInvalidArgument, "data holds " + std::to_string(msg.data.size()) +
                                                           " bytes, step * height = " +
                                                           std::to_string(std::size_t(msg.step) * msg.height));
  *view = ImageView<const uint8_t>(msg.data.data(), static_cast<int>(msg.width), static_cast<int>(msg.height),
                                   static_cast<std::ptrdiff_t>(msg.step));
  return Status::Ok();
}

template <>
const char* planeEncoding<uint8_t>() {
  return "mono8";
}
template <>
const char* planeEncoding<int16_t>() {
  return "16SC1";
}
template <>
const char* planeEncoding<uint16_t>() {
  return "16UC1";
}

template <typename T>
void allocatePlanes(const std_msgs::Header& header, int width, int frame_height, int planes,
                    sensor_msgs::Image* msg) {
  msg->header = header;
  msg->width = static_cast<uint32_t>(width);
  msg->height = static_cast<uint32_t>(frame_height * planes);
  msg->encoding = planeEncoding<T>();
  msg->is_bigendian = 0;
  msg->step = static_cast<uint32_t>(width * sizeof(T));
  msg->data.resize(static_cast<std::size_t>(msg->step) * msg->height);
}

namespace {
template <typename T>
Status checkPlanes(const sensor_msgs::Image& msg, int planes, int p) {
  if (msg.encoding != planeEncoding<T>())
    return Status::Error(StatusCode::kUnsupportedEncoding, "planes encoding '" + msg.encoding + "', expected " +
                                                               planeEncoding<T>());
  if (planes <= 0 || p < 0 || p >= planes || msg.height % static_cast<uint32_t>(planes) != 0)
    return Status::Error(StatusCode::kInvalidArgument, "height " + std::to_string(msg.height) + " is not " +
                                                           std::to_string(planes) + " planes");
  if (msg.step != msg.width * sizeof(T) || msg.data.size() < std::size_t(msg.step) * msg.height)
    return Status::Error(StatusCode::kInvalidArgument, "planes step/data size mismatch");
  Status st = checkFrameSize(static_cast<int>(msg.width), static_cast<int>(msg.height / planes));
  if (!st.ok()) return st;
  if (msg.is_bigendian && sizeof(T) > 1)
    return Status::Error(StatusCode::kUnsupportedEncoding, "big-endian planes not supported");
  return Status::Ok();
}
}  // namespace

template <typename T>
Status planeView(sensor_msgs::Image& msg, int planes, int p, ImageView<T>* view) {
  Status st = checkPlanes<T>(msg, planes, p);
  if (!st.ok()) return st;
  const int h = static_cast<int>(msg.height) / planes;
  T* base = reinterpret_cast<T*>(msg.data.data());
  *view = ImageView<T>(base + static_cast<std::ptrdiff_t>(p) * h * msg.width, static_cast<int>(msg.width), h,
                       static_cast<std::ptrdiff_t>(msg.width));
  return Status::Ok();
}

template <typename T>
Status planeView(const sensor_msgs::Image& msg, int planes, int p, ImageView<const T>* view) {
  Status st = checkPlanes<T>(msg, planes, p);
  if (!st.ok()) return st;
  const int h = static_cast<int>(msg.height) / planes;
  const T* base = reinterpret_cast<const T*>(msg.data.data());
  *view = ImageView<const T>(base + static_cast<std::ptrdiff_t>(p) * h * msg.width, static_cast<int>(msg.width),
                             h, static_cast<std::ptrdiff_t>(msg.width));
  return Status::Ok();
}

template void allocatePlanes<uint8_t>(const std_msgs::Header&, int, int, int, sensor_msgs::Image*);
template void allocatePlanes<int16_t>(const std_msgs::Header&, int, int, int, sensor_msgs::Image*);
template void allocatePlanes<uint16_t>(const std_msgs::Header&, int, int, int, sensor_msgs::Image*);
template Status planeView<uint8_t>(sensor_msgs::Image&, int, int, ImageView<uint8_t>*);
template Status planeView<int16_t>(sensor_msgs::Image&, int, int, ImageView<int16_t>*);
template Status planeView<uint16_t>(sensor_msgs::Image&, int, int, ImageView<uint16_t>*);
template Status planeView<uint8_t>(const sensor_msgs::Image&, int, int, ImageView<const uint8_t>*);
template Status planeView<int16_t>(const sensor_msgs::Image&, int, int, ImageView<const int16_t>*);
template Status planeView<uint16_t>(const sensor_msgs::Image&, int, int, ImageView<const uint16_t>*);

namespace {
FeaturePoint BlobFeatures::*const kFeatureOrder[8] = {
    &BlobFeatures::min_x,   &BlobFeatures::max_x,   &BlobFeatures::min_y,    &BlobFeatures::max_y,
    &BlobFeatures::min_sum, &BlobFeatures::max_sum, &BlobFeatures::min_diff, &BlobFeatures::max_diff};
}  // namespace

void segmentsToMsg(const std::array<SegmentList, kNumDirections>& lists, int width, int height,
                   SegmentArray* msg) {
  msg->width = static_cast<uint16_t>(width);
  msg->height = static_cast<uint16_t>(height);
  std::size_t total = 0;
  for (const auto& l : lists) total += l.segments.size();
  msg->segments.resize(total);
  std::size_t k = 0;
  for (int d = 0; d < kNumDirections; ++d) {
    const SegmentList& l = lists[d];
    msg->segment_count[d] = static_cast<uint32_t>(l.segments.size());
    msg->segment_overflow[d] = l.segment_overflow;
    msg->dropped_pixels[d] = l.dropped_pixels;
    const bool has_features = l.features.size() == l.segments.size();
    for (std::size_t i = 0; i < l.segments.size(); ++i, ++k) {
      const LineSegment& s = l.segments[i];
      ravven_tag::Segment& m = msg->segments[k];
      m.x0 = s.x0;
      m.y0 = s.y0;
      m.x1 = s.x1;
      m.y1 = s.y1;
      m.theta_q13 = s.theta_q13;
      m.direction = static_cast<uint8_t>(s.direction);
      m.has_features = has_features;
      if (has_features) {
        const BlobFeatures& f = l.features[i];
        for (int j = 0; j < 8; ++j) {
          const FeaturePoint& fp = f.*kFeatureOrder[j];
          m.feature_x[j] = fp.x;
          m.feature_y[j] = fp.y;
          m.feature_theta_q13[j] = fp.theta_q13;
        }
        m.pixel_count = f.pixel_count;
      } else {
        m.feature_x.fill(0);
        m.feature_y.fill(0);
        m.feature_theta_q13.fill(0);
        m.pixel_count = 0;
      }
    }
  }
}

Status segmentsFromMsg(const SegmentArray& msg, std::array<SegmentList, kNumDirections>* lists) {
  std::size_t total = 0;
  for (int d = 0; d < kNumDirections; ++d) total += msg.segment_count[d];
  if (total != msg.segments.size())
    return Status::Error(StatusCode::kInvalidArgument, "segment_count adds up to " + std::to_string(total) +
                                                           ", message holds " +
                                                           std::to_string(msg.segments.size()));
  std::size_t k = 0;
  for (int d = 0; d < kNumDirections; ++d) {
    SegmentList& l = (*lists)[d];
    l.clear();
    l.segment_overflow = msg.segment_overflow[d];
    l.dropped_pixels = msg.dropped_pixels[d];
    const std::size_t n = msg.segment_count[d];
    l.segments.resize(n);
    bool all_features = n > 0;
    for (std::size_t i = 0; i < n; ++i) all_features = all_features && msg.segments[k + i].has_features;
    if (all_features) l.features.resize(n);
    for (std::size_t i = 0; i < n; ++i, ++k) {
      const ravven_tag::Segment& m = msg.segments[k];
      if (m.direction != d)
        return Status::Error(StatusCode::kInvalidArgument, "segment " + std::to_string(k) + " has direction " +
                                                               std::to_string(m.direction) + ", expected " +
                                                               std::to_string(d));
      if (m.x0 >= msg.width || m.x1 >= msg.width || m.y0 >= msg.height || m.y1 >= msg.height)
        return Status::Error(StatusCode::kInvalidArgument, "segment " + std::to_string(k) + " outside the " +
                                                               std::to_string(msg.width) + "x" +
                                                               std::to_string(msg.height) + " frame");
      LineSegment& s = l.segments[i];
      s.x0 = m.x0;
      s.y0 = m.y0;
      s.x1 = m.x1;
      s.y1 = m.y1;
      s.theta_q13 = m.theta_q13;
      s.direction = static_cast<Direction>(d);
      if (all_features) {
        BlobFeatures& f = l.features[i];
        for (int j = 0; j < 8; ++j) {
          FeaturePoint& fp = f.*kFeatureOrder[j];
          fp.x = m.feature_x[j];
          fp.y = m.feature_y[j];
          fp.theta_q13 = m.feature_theta_q13[j];
        }
        f.pixel_count = m.pixel_count;
      }
    }
  }
  return Status::Ok();
}

Status cameraFromInfo(const sensor_msgs::CameraInfo& info, int image_width, int image_height,
                      CameraIntrinsics* camera) {
  const auto& K = info.K;
  for (double v : K)
    if (!std::isfinite(v)) return Status::Error(StatusCode::kInvalidArgument, "camera_info K is not finite");
  if (K[0] == 0 && K[4] == 0) return Status::Error(StatusCode::kInvalidArgument, "camera_info K is zero (uncalibrated)");
  if (!(K[0] > 0) || !(K[4] > 0))
    return Status::Error(StatusCode::kInvalidArgument, "camera_info focal lengths must be > 0");
  if (image_width > 0 && info.width != 0 &&
      (info.width != static_cast<uint32_t>(image_width) || info.height != static_cast<uint32_t>(image_height)))
    return Status::Error(StatusCode::kInvalidArgument,
                         "camera_info is for " + std::to_string(info.width) + "x" + std::to_string(info.height) +
                             ", image is " + std::to_string(image_width) + "x" + std::to_string(image_height));
  CameraIntrinsics c;
  c.fx = K[0];
  c.fy = K[4];
  c.cx = K[2];
  c.cy = K[5];
  if (!info.D.empty()) {
    if (info.distortion_model != "plumb_bob" && info.distortion_model != "rational_polynomial")
      return Status::Error(StatusCode::kInvalidArgument,
                           "distortion model '" + info.distortion_model + "' not supported (plumb_bob)");
    for (std::size_t i = 0; i < info.D.size() && i < 5; ++i) {
      if (!std::isfinite(info.D[i])) return Status::Error(StatusCode::kInvalidArgument, "camera_info D is not finite");
      c.dist[i] = info.D[i];
    }
    if (info.distortion_model == "rational_polynomial")
      for (std::size_t i = 5; i < info.D.size(); ++i)
        if (info.D[i] != 0)
          return Status::Error(StatusCode::kInvalidArgument, "rational_polynomial with k4..k6 != 0 not supported");
  }
  *camera = c;
  return Status::Ok();
}

void detectionsToMsg(const DetectionResult& result, const std_msgs::Header& header,
                     const std::function<double(int)>& size_of, TagDetectionArray* msg) {
  msg->header = header;
  msg->detections.resize(result.detections.size());
  for (std::size_t i = 0; i < result.detections.size(); ++i) {
    const Detection& d = result.detections[i];
    ravven_tag::TagDetection& m = msg->detections[i];
    m.id.assign(1, d.id);
    m.size.assign(1, size_of ? size_of(d.id) : 0.0);
    m.family = d.family;
    m.hamming = d.hamming;
    m.decision_margin = static_cast<float>(d.decision_margin);
    for (int j = 0; j < 4; ++j) {
      m.corners[2 * j] = d.p[j].x;
      m.corners[2 * j + 1] = d.p[j].y;
    }
    m.centre[0] = d.c.x;
    m.centre[1] = d.c.y;
    std::copy(d.H.begin(), d.H.end(), m.homography.begin());
    m.pose.header = header;
    const bool have_pose = i < result.poses.size() && i < result.pose_status.size() && result.pose_status[i].ok();
    m.pose_valid = have_pose;
    auto& p = m.pose.pose;
    if (!have_pose) {
      p.pose.position.x = p.pose.position.y = p.pose.position.z = 0;
      p.pose.orientation.x = p.pose.orientation.y = p.pose.orientation.z = 0;
      p.pose.orientation.w = 1;
      p.covariance.fill(0);
      m.reprojection_error = m.reprojection_error_alt = m.ambiguity = 0;
      continue;
    }
    const TagPose pose = toApriltagRosFrame(result.poses[i]);
    p.pose.position.x = pose.t[0];
    p.pose.position.y = pose.t[1];
    p.pose.position.z = pose.t[2];
    const auto q = rotationToQuaternion(pose.R);
    p.pose.orientation.x = q[0];
    p.pose.orientation.y = q[1];
    p.pose.orientation.z = q[2];
    p.pose.orientation.w = q[3];
    // core order (rx, ry, rz, tx, ty, tz) -> ROS (x, y, z, rx, ry, rz)
    static const int kRosFromCore[6] = {3, 4, 5, 0, 1, 2};
    for (int r = 0; r < 6; ++r)
      for (int c = 0; c < 6; ++c) p.covariance[r * 6 + c] = pose.covariance[kRosFromCore[r] * 6 + kRosFromCore[c]];
    m.reprojection_error = pose.reprojection_error;
    m.reprojection_error_alt = pose.reprojection_error_alt;
    m.ambiguity = pose.ambiguity;
  }
}

void timingsToMsg(const std::vector<StageTiming>& timings, const std_msgs::Header& header,
                  StageTimings* msg) {
  msg->header = header;
  msg->stage.resize(timings.size());
  msg->ms.resize(timings.size());
  double total = 0;
  for (std::size_t i = 0; i < timings.size(); ++i) {
    msg->stage[i] = timings[i].stage;
    msg->ms[i] = timings[i].ms;
    total += timings[i].ms;
  }
  msg->total_ms = total;
}

}  // namespace ravven_tag
