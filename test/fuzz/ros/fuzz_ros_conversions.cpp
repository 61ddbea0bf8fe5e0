// Fuzz harness: the ROS message conversions every nodelet runs on what arrives from other
// processes (nodelets/common/ros_conversions.h): sensor_msgs/Image into an image view (camera
// images: mono8 / rgb8 / bgr8) or a plane view (the chain's stacked planes), sensor_msgs/CameraInfo
// into intrinsics, ravven_tag/SegmentArray into segment lists, each built field by field as a
// subscriber gets it: wrong and odd encodings, steps shorter or longer than a row, data shorter
// than step * height, huge declared sizes over little data, broken K and D, segment counts that
// do not add up, directions out of order, coordinates outside the frame. (Not the wire bytes:
// roscpp's deserializer sizes a vector from its declared length before it checks the bytes, and
// hands the nodelets a complete message or none.)
//
// Properties: a refused message is a Status with a reason; an accepted image view lies inside the
// message's data, is as large as the message says and goes through the Detector (frames up to
// 160x120, unless mode & 0x40: the checks alone, faster); accepted intrinsics have finite focal
// lengths > 0; accepted segment lists lie inside the message's frame, go back to the same
// message, and through the back end.
//
// Input: a mode byte (mode & 3: image, planes, camera_info, segments), then the fields
// (FuzzInput), the rest as pixel data.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>

#include "common/ros_conversions.h"
#include "fuzz_input.h"
#include "ravven_tag/SegmentArray.h"
#include "ravven_tag/detector.h"

using namespace ravven_tag;
using ravven_tag::fuzz::FuzzInput;

namespace {

// Encodings: the accepted ones, the chain's, ROS's others and a few broken spellings.
const char* const kEncodings[] = {"mono8", "rgb8", "bgr8", "16SC1", "16UC1", "mono16", "rgba8", "bgra8",
                                  "bayer_rggb8", "yuv422", "32FC1", "8UC3", "MONO8", "mono8 ", "", "rgb"};

Detector* detector() {
  static std::unique_ptr<Detector> d = [] {
    std::unique_ptr<Detector> p;
    DetectorOptions o;
    o.default_tag_size_m = 0.16;
    Detector::create(o, &p);
    return p;
  }();
  return d.get();
}

std::string encodingFrom(FuzzInput* in) {
  const uint8_t e = in->u8();
  if (e < 0xF0) return kEncodings[e % (sizeof(kEncodings) / sizeof(kEncodings[0]))];
  const std::vector<uint8_t> raw = in->bytes(e & 15);  // an arbitrary short string
  return std::string(raw.begin(), raw.end());
}

// A declared size: mostly small, sometimes the edges of the type.
uint32_t sizeFrom(FuzzInput* in) {
  const uint8_t k = in->u8();
  switch (k >> 6) {
    case 0: return k & 63;               // 0 .. 63
    case 1: return in->u8() + (k & 63);  // up to ~320
    case 2: return in->u16();            // up to 65535
    default: {
      const uint32_t edges[] = {2047, 2048, 2049, 4096, 16385, 0x7FFFFFFFu, 0x80000000u, 0xFFFFFFFFu};
      return edges[k & 7];
    }
  }
}

void checkImageView(const sensor_msgs::Image& msg, bool front_end_limits, bool with_detector) {
  PixelFormat format;
  ImageView<const uint8_t> view;
  const Status st = imageView(msg, &format, &view, front_end_limits);
  if (!st.ok()) {
    if (st.message.empty()) __builtin_trap();
    return;
  }
  const std::size_t bpp = format == PixelFormat::kMono8 ? 1 : 3;
  if (view.width != static_cast<int>(msg.width) || view.height != static_cast<int>(msg.height)) __builtin_trap();
  if (view.width < kMinImageSide || view.height < kMinImageSide) __builtin_trap();
  if (view.stride < static_cast<std::ptrdiff_t>(view.width * bpp)) __builtin_trap();
  const std::size_t last = static_cast<std::size_t>(view.height - 1) * static_cast<std::size_t>(view.stride) +
                           static_cast<std::size_t>(view.width) * bpp;
  if (view.data != msg.data.data() || last > msg.data.size()) __builtin_trap();
  // Touch the first and last byte of the view (ASan: inside the buffer).
  volatile uint8_t sink = view.data[0] ^ view.data[last - 1];
  (void)sink;
  if (with_detector && static_cast<long>(view.width) * view.height <= 160L * 120L) {
    if (Detector* det = detector()) {
      DetectionResult r;
      det->detect(view, format, nullptr, &r);
    }
  }
}

template <typename T>
void checkPlanes(sensor_msgs::Image& msg, int planes) {
  for (int p = -1; p <= planes; ++p) {
    ImageView<const T> view;
    const Status st = planeView<T>(static_cast<const sensor_msgs::Image&>(msg), planes, p, &view);
    ImageView<T> mut;
    const Status st_mut = planeView<T>(msg, planes, p, &mut);
    if (st.ok() != st_mut.ok()) __builtin_trap();
    if (!st.ok()) continue;
    if (p < 0 || p >= planes) __builtin_trap();
    const std::size_t bytes = static_cast<std::size_t>(view.height) * view.stride * sizeof(T);
    const uint8_t* begin = reinterpret_cast<const uint8_t*>(view.data);
    if (begin < msg.data.data() || begin + bytes > msg.data.data() + msg.data.size()) __builtin_trap();
    if (view.height * planes != static_cast<int>(msg.height)) __builtin_trap();
    mut.data[static_cast<std::size_t>(mut.height - 1) * mut.stride + mut.width - 1] = T(1);  // writable, inside
  }
}

sensor_msgs::Image imageFromFields(FuzzInput* in) {
  sensor_msgs::Image msg;
  msg.encoding = encodingFrom(in);
  msg.width = sizeFrom(in);
  msg.height = sizeFrom(in);
  const uint8_t s = in->u8();
  const uint64_t row = static_cast<uint64_t>(msg.width) * (s & 0x80 ? 3 : 1) * (s & 0x40 ? 2 : 1);
  // step: the row, the row +- a little, or arbitrary
  uint64_t step = (s & 0x20) ? in->u32() : row + static_cast<int8_t>(in->u8());
  msg.step = static_cast<uint32_t>(step);
  msg.is_bigendian = in->u8() & 1;
  // data: step * height (capped), minus or plus a little, filled from the rest
  const uint8_t d = in->u8();
  uint64_t want = static_cast<uint64_t>(msg.step) * msg.height;
  if (want > (1u << 20)) want = d & 0x80 ? (1u << 20) : in->u16();
  int64_t n = static_cast<int64_t>(want) + static_cast<int8_t>(in->u8()) * ((d & 0x40) ? 1 : 0);
  if (n < 0) n = 0;
  msg.data.resize(static_cast<std::size_t>(n));
  fuzz::tile(in->rest(), in->remaining(), msg.data.data(), msg.data.size());
  return msg;
}

sensor_msgs::CameraInfo infoFromFields(FuzzInput* in) {
  sensor_msgs::CameraInfo info;
  info.width = in->flag() ? sizeFrom(in) : 0;
  info.height = in->flag() ? sizeFrom(in) : 0;
  for (double& k : info.K) k = in->flag() ? in->real(-10, 2000) : 0.0;
  const char* const models[] = {"plumb_bob", "rational_polynomial", "equidistant", "", "Plumb_Bob", "none"};
  info.distortion_model = models[in->u8() % 6];
  info.D.resize(in->u8() % 16);
  for (double& v : info.D) v = in->flag() ? in->real(-2, 2) : 0.0;
  return info;
}

void checkCamera(const sensor_msgs::CameraInfo& info, int w, int h) {
  CameraIntrinsics camera;
  const Status st = cameraFromInfo(info, w, h, &camera);
  if (!st.ok()) {
    if (st.message.empty()) __builtin_trap();
    return;
  }
  if (!(std::isfinite(camera.fx) && camera.fx > 0 && std::isfinite(camera.fy) && camera.fy > 0)) __builtin_trap();
  if (!std::isfinite(camera.cx) || !std::isfinite(camera.cy)) __builtin_trap();
  for (double v : camera.dist)
    if (!std::isfinite(v)) __builtin_trap();
}

SegmentArray segmentsFromFields(FuzzInput* in) {
  SegmentArray msg;
  msg.width = static_cast<uint16_t>(sizeFrom(in));
  msg.height = static_cast<uint16_t>(sizeFrom(in));
  const uint8_t flags = in->u8();
  msg.segments.resize(in->u8() % 64);
  for (auto& c : msg.segment_count) c = in->u8() % 24;
  if (flags & 1) {  // counts that add up, directions in order (the checks behind the first)
    std::size_t left = msg.segments.size();
    for (int d = 0; d < 4; ++d) {
      msg.segment_count[d] = d == 3 ? static_cast<uint32_t>(left) : std::min<uint32_t>(msg.segment_count[d], left);
      left -= msg.segment_count[d];
    }
  }
  for (int d = 0; d < 4; ++d) {
    msg.segment_overflow[d] = in->u8();
    msg.dropped_pixels[d] = in->u8();
  }
  std::size_t k = 0;
  for (int d = 0; d < 4; ++d) {
    for (uint32_t i = 0; i < msg.segment_count[d] && k < msg.segments.size(); ++i, ++k) {
      ravven_tag::Segment& s = msg.segments[k];
      s.direction = (flags & 2) ? in->u8() : static_cast<uint8_t>(d);
      const uint16_t wspan = msg.width ? msg.width : 1, hspan = msg.height ? msg.height : 1;
      s.x0 = (flags & 4) ? in->u16() : in->u16() % wspan;
      s.y0 = in->u16() % hspan;
      s.x1 = in->u16() % wspan;
      s.y1 = (flags & 4) ? in->u16() : in->u16() % hspan;
      s.theta_q13 = static_cast<int16_t>(in->u16());
      s.has_features = (flags & 8) ? in->flag() : (flags & 16) != 0;
      if (s.has_features) {
        for (int j = 0; j < 8; ++j) {
          s.feature_x[j] = in->u16() % wspan;
          s.feature_y[j] = in->u16() % hspan;
          s.feature_theta_q13[j] = static_cast<int16_t>(in->u16());
        }
        s.pixel_count = in->u16();
      }
    }
  }
  return msg;
}

void checkSegments(const SegmentArray& msg) {
  std::array<SegmentList, kNumDirections> lists;
  const Status st = segmentsFromMsg(msg, &lists);
  if (!st.ok()) {
    if (st.message.empty()) __builtin_trap();
    return;
  }
  std::size_t total = 0;
  for (int d = 0; d < kNumDirections; ++d) {
    for (const LineSegment& s : lists[d].segments) {
      if (s.x0 >= msg.width || s.x1 >= msg.width || s.y0 >= msg.height || s.y1 >= msg.height) __builtin_trap();
      if (static_cast<int>(s.direction) != d) __builtin_trap();
    }
    if (!lists[d].features.empty() && lists[d].features.size() != lists[d].segments.size()) __builtin_trap();
    total += lists[d].segments.size();
  }
  if (total != msg.segments.size()) __builtin_trap();
  // Back to a message: the same segments and counts.
  SegmentArray again;
  segmentsToMsg(lists, msg.width, msg.height, &again);
  if (again.segments.size() != msg.segments.size() || again.segment_count != msg.segment_count) __builtin_trap();
  for (std::size_t i = 0; i < msg.segments.size(); ++i) {
    const auto &a = again.segments[i], &b = msg.segments[i];
    if (a.x0 != b.x0 || a.y0 != b.y0 || a.x1 != b.x1 || a.y1 != b.y1 || a.theta_q13 != b.theta_q13 ||
        a.direction != b.direction)
      __builtin_trap();
  }
  // The back end on them, over a flat gray of the message's size (the quads stage's input).
  if (msg.width >= kMinImageSide && msg.height >= kMinImageSide && msg.width <= 320 && msg.height <= 240) {
    if (Detector* det = detector()) {
      std::vector<uint8_t> gray(static_cast<std::size_t>(msg.width) * msg.height, 128);
      DetectionResult r;
      det->detectFromSegments(lists, ImageView<const uint8_t>(gray.data(), msg.width, msg.height, msg.width),
                              nullptr, &r);
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  if (size > (1u << 20)) return 0;
  FuzzInput in(data, size);
  const uint8_t mode = in.u8();
  switch (mode & 3) {
    case 0: {  // a camera image, field by field
      sensor_msgs::Image msg = imageFromFields(&in);
      checkImageView(msg, (mode & 0x80) != 0, (mode & 0x40) == 0);
      return 0;
    }
    case 1: {  // stacked planes, field by field
      sensor_msgs::Image msg = imageFromFields(&in);
      const int planes = static_cast<int>((mode >> 3) & 7) - 1;  // -1 .. 6
      checkPlanes<uint8_t>(msg, planes);
      checkPlanes<int16_t>(msg, planes);
      checkPlanes<uint16_t>(msg, planes);
      return 0;
    }
    case 2: {  // camera_info, field by field, against an image size
      const sensor_msgs::CameraInfo info = infoFromFields(&in);
      const int w = static_cast<int>(in.u16()) - 1, h = static_cast<int>(in.u16()) - 1;
      checkCamera(info, w, h);
      return 0;
    }
    default: {  // segments, field by field
      checkSegments(segmentsFromFields(&in));
      return 0;
    }
  }
}
