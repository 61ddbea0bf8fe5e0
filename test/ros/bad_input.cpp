// rostest bad_input (bad_input.test): every nodelet, fed directly, refuses bad input with an
// ERROR diagnostic (wrong encoding, empty image, step mismatch, frames of two sizes, a broken
// SegmentArray, zero camera_info), reports a missing camera_info or an unknown tag size with a
// WARN, keeps running and handles the next good frame. The good frames of the stage nodelets
// must also give exactly what FrontEnd::process gives (the chain is the front end, bit for bit).
#include <diagnostic_msgs/DiagnosticArray.h>
#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>
#include <ros/ros.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <tf2_msgs/TFMessage.h>

#include <cstring>
#include <map>
#include <string>

#include "ros_test_util.h"
#include "common/ros_conversions.h"
#include "ravven_tag/SegmentArray.h"
#include "ravven_tag/TagDetectionArray.h"
#include "ravven_tag/front_end.h"
#include "ravven_tag/sim/scene.h"

namespace {

using ravven_tag::rostest_util::diagnosticValue;
using ravven_tag::rostest_util::waitFor;

using namespace ravven_tag;
using diagnostic_msgs::DiagnosticStatus;

// Everything the tests share: the demo scene through the core's front end (the expected planes),
// the latest diagnostic status per nodelet, the latest message per output topic.
class Harness {
 public:
  Harness() {
    const sim::SceneSpec spec = sim::defaultDemoScene();
    camera_ = spec.camera;
    if (!sim::renderScene(spec, &scene_).ok()) ADD_FAILURE() << "renderScene failed";
    const cv::Mat& g = scene_.image;
    FrontEnd fe;
    if (!fe.process(ImageView<const uint8_t>(g.data, g.cols, g.rows,
                                             static_cast<std::ptrdiff_t>(g.step)),
                    PixelFormat::kMono8, &frame_)
             .ok())
      ADD_FAILURE() << "FrontEnd::process failed";
    diag_sub_ = nh_.subscribe<diagnostic_msgs::DiagnosticArray>(
        "/diagnostics", 100, [this](const diagnostic_msgs::DiagnosticArray::ConstPtr& m) {
          for (const auto& s : m->status) diagnostics_[s.name.substr(0, s.name.find(':'))] = s;
        });
    tf_sub_ = nh_.subscribe<tf2_msgs::TFMessage>(
        "/tf", 100, [this](const tf2_msgs::TFMessage::ConstPtr& m) {
          for (const auto& t : m->transforms) tf_children_[t.child_frame_id] = t.header.frame_id;
        });
  }

  template <typename M>
  ros::Publisher advertise(const std::string& topic) {
    return nh_.advertise<M>(topic, 10);
  }
  void listenImage(const std::string& topic) {
    subs_.push_back(nh_.subscribe<sensor_msgs::Image>(
        topic, 10, [this, topic](const sensor_msgs::ImageConstPtr& m) { images_[topic] = m; }));
  }
  void listenSegments(const std::string& topic) {
    subs_.push_back(nh_.subscribe<SegmentArray>(
        topic, 10, [this, topic](const SegmentArrayConstPtr& m) { segments_[topic] = m; }));
  }
  void listenDetections(const std::string& topic) {
    subs_.push_back(nh_.subscribe<TagDetectionArray>(
        topic, 10, [this, topic](const TagDetectionArrayConstPtr& m) { detections_[topic] = m; }));
  }
  static bool connected(const ros::Publisher& p) {
    return waitFor([&] { return p.getNumSubscribers() > 0; }, 20);
  }

  uint64_t errorsOf(const std::string& node) {
    ros::spinOnce();
    const auto it = diagnostics_.find(node);
    return it == diagnostics_.end() ? 0 : std::stoull("0" + diagnosticValue(it->second, "errors"));
  }
  // Waits for an ERROR status of `node` that counts more errors than `errors_before`.
  ::testing::AssertionResult errorReported(const std::string& node, uint64_t errors_before,
                                           const std::string& what) {
    const bool ok = waitFor(
        [&] {
          const auto it = diagnostics_.find(node);
          return it != diagnostics_.end() && it->second.level == DiagnosticStatus::ERROR &&
                 std::stoull("0" + diagnosticValue(it->second, "errors")) > errors_before;
        },
        8);
    if (ok) return ::testing::AssertionSuccess() << diagnostics_[node].message;
    return ::testing::AssertionFailure() << node << ": no ERROR diagnostic for " << what
                                         << " (last: '" << diagnostics_[node].message << "')";
  }
  // Waits for a WARN status of `node` whose message contains `text`.
  ::testing::AssertionResult warnReported(const std::string& node, const std::string& text) {
    const bool ok = waitFor(
        [&] {
          const auto it = diagnostics_.find(node);
          return it != diagnostics_.end() && it->second.level == DiagnosticStatus::WARN &&
                 it->second.message.find(text) != std::string::npos;
        },
        8);
    if (ok) return ::testing::AssertionSuccess();
    return ::testing::AssertionFailure()
           << node << ": no WARN containing '" << text << "' (last: level "
           << int(diagnostics_[node].level) << " '" << diagnostics_[node].message << "')";
  }

  // ---- messages --------------------------------------------------------------------------------
  std_msgs::Header header() {
    std_msgs::Header h;
    // Distinct stamps: the synchronized nodelets match inputs by exact time.
    h.stamp = ros::Time::now();
    if (h.stamp <= last_stamp_) h.stamp = last_stamp_ + ros::Duration(0, 1000);
    last_stamp_ = h.stamp;
    h.frame_id = "camera";
    return h;
  }
  sensor_msgs::ImagePtr grayMsg(const std_msgs::Header& h) {
    sensor_msgs::ImagePtr m = boost::make_shared<sensor_msgs::Image>();
    m->header = h;
    m->width = scene_.image.cols;
    m->height = scene_.image.rows;
    m->encoding = "mono8";
    m->step = m->width;
    m->data.assign(scene_.image.data, scene_.image.data + m->step * m->height);
    return m;
  }
  template <typename T, std::size_t N>
  sensor_msgs::ImagePtr planesMsg(const std_msgs::Header& h,
                                  const std::array<const Image<T>*, N>& planes) {
    sensor_msgs::ImagePtr m = boost::make_shared<sensor_msgs::Image>();
    const int w = planes[0]->width(), ht = planes[0]->height();
    allocatePlanes<T>(h, w, ht, static_cast<int>(N), m.get());
    for (std::size_t p = 0; p < N; ++p)
      std::memcpy(m->data.data() + p * w * ht * sizeof(T), planes[p]->data(), w * ht * sizeof(T));
    return m;
  }
  sensor_msgs::ImagePtr smoothedMsg(const std_msgs::Header& h) {
    return planesMsg<int16_t, 1>(h, {&frame_.smoothed_q13});
  }
  sensor_msgs::ImagePtr gradientMsg(const std_msgs::Header& h) {
    return planesMsg<int16_t, 2>(h, {&frame_.magnitude_q13, &frame_.theta_q13});
  }
  sensor_msgs::ImagePtr binaryMsg(const std_msgs::Header& h) {
    return planesMsg<uint8_t, 4>(
        h, {&frame_.binary[0], &frame_.binary[1], &frame_.binary[2], &frame_.binary[3]});
  }
  SegmentArrayPtr segmentsMsg(const std_msgs::Header& h) {
    SegmentArrayPtr m = boost::make_shared<SegmentArray>();
    m->header = h;
    segmentsToMsg(frame_.segments, frame_.gray.width(), frame_.gray.height(), m.get());
    return m;
  }
  sensor_msgs::CameraInfoPtr cameraInfo(const std_msgs::Header& h, bool zero) {
    sensor_msgs::CameraInfoPtr m = boost::make_shared<sensor_msgs::CameraInfo>();
    m->header = h;
    m->width = camera_.width;
    m->height = camera_.height;
    m->distortion_model = "plumb_bob";
    m->D.assign(5, 0.0);
    if (!zero) m->K = {camera_.fx, 0, camera_.cx, 0, camera_.fy, camera_.cy, 0, 0, 1};
    return m;
  }

  ros::NodeHandle nh_;
  sim::CameraModel camera_;
  sim::RenderedScene scene_;
  FrontEndFrame frame_;
  ros::Subscriber diag_sub_, tf_sub_;
  std::vector<ros::Subscriber> subs_;
  std::map<std::string, DiagnosticStatus> diagnostics_;
  std::map<std::string, std::string> tf_children_;
  std::map<std::string, sensor_msgs::ImageConstPtr> images_;
  std::map<std::string, SegmentArrayConstPtr> segments_;
  std::map<std::string, TagDetectionArrayConstPtr> detections_;
  ros::Time last_stamp_;
};

Harness* harness = nullptr;

template <typename Map>
bool arrived(Map& m, const std::string& topic, const ros::Time& stamp) {
  return waitFor([&] { return m.count(topic) && m[topic]->header.stamp == stamp; }, 10);
}

TEST(BadInput, Preprocess) {
  Harness& H = *harness;
  const std::string node = "pp/preprocess";
  H.listenImage("/pp/preprocess/gray");
  H.listenImage("/pp/preprocess/smoothed");
  ros::Publisher pub = H.advertise<sensor_msgs::Image>("/pp/image");
  ASSERT_TRUE(Harness::connected(pub));

  auto bad = [&](const std::string& what, const std::function<void(sensor_msgs::Image&)>& spoil) {
    const uint64_t before = H.errorsOf(node);
    sensor_msgs::ImagePtr m = H.grayMsg(H.header());
    spoil(*m);
    pub.publish(m);
    EXPECT_TRUE(H.errorReported(node, before, what));
  };
  bad("wrong encoding", [](sensor_msgs::Image& m) { m.encoding = "yuv422"; });
  bad("empty image", [](sensor_msgs::Image& m) {
    m.width = m.height = m.step = 0;
    m.data.clear();
  });
  bad("step < width", [](sensor_msgs::Image& m) { m.step = m.width - 1; });
  bad("data shorter than step * height",
      [](sensor_msgs::Image& m) { m.data.resize(m.data.size() / 2); });
  bad("rgb8 with a mono8 step", [](sensor_msgs::Image& m) { m.encoding = "rgb8"; });
  // Beyond the front end's 2048 x 2048 (the hardware's 11-bit coordinates): refused by the stage
  // nodelets (the fused Detector decimates it instead, see checkImageDetector).
  bad("above the maximum", [](sensor_msgs::Image& m) {
    m.width = m.step = 2100;
    m.data.assign(static_cast<std::size_t>(m.step) * m.height, 128);
  });

  // Still running: a good frame gives gray (the input itself) and the smoothed plane.
  sensor_msgs::ImagePtr good = H.grayMsg(H.header());
  pub.publish(good);
  ASSERT_TRUE(arrived(H.images_, "/pp/preprocess/smoothed", good->header.stamp));
  ASSERT_TRUE(arrived(H.images_, "/pp/preprocess/gray", good->header.stamp));
  EXPECT_EQ(H.images_["/pp/preprocess/gray"]->data, good->data);
  const auto& s = *H.images_["/pp/preprocess/smoothed"];
  ASSERT_EQ(s.encoding, "16SC1");
  ASSERT_EQ(s.data.size(), H.frame_.smoothed_q13.width() * H.frame_.smoothed_q13.height() * 2u);
  EXPECT_EQ(0, std::memcmp(s.data.data(), H.frame_.smoothed_q13.data(), s.data.size()))
      << "not FrontEnd's plane";
}

TEST(BadInput, Gradient) {
  Harness& H = *harness;
  const std::string node = "gr/gradient";
  H.listenImage("/gr/gradient/planes");
  ros::Publisher pub = H.advertise<sensor_msgs::Image>("/gr/preprocess/smoothed");
  ASSERT_TRUE(Harness::connected(pub));
  auto bad = [&](const std::string& what, const std::function<void(sensor_msgs::Image&)>& spoil) {
    const uint64_t before = H.errorsOf(node);
    sensor_msgs::ImagePtr m = H.smoothedMsg(H.header());
    spoil(*m);
    pub.publish(m);
    EXPECT_TRUE(H.errorReported(node, before, what));
  };
  bad("wrong encoding", [](sensor_msgs::Image& m) { m.encoding = "mono8"; });
  bad("empty", [](sensor_msgs::Image& m) {
    m.width = m.height = m.step = 0;
    m.data.clear();
  });
  bad("step mismatch", [](sensor_msgs::Image& m) { m.step += 2; });

  sensor_msgs::ImagePtr good = H.smoothedMsg(H.header());
  pub.publish(good);
  ASSERT_TRUE(arrived(H.images_, "/gr/gradient/planes", good->header.stamp));
  const sensor_msgs::ImagePtr expected = H.gradientMsg(good->header);
  EXPECT_EQ(H.images_["/gr/gradient/planes"]->data, expected->data)
      << "not FrontEnd's magnitude / theta";
}

TEST(BadInput, KirschBinarize) {
  Harness& H = *harness;
  const std::string node = "kb/kirsch_binarize";
  H.listenImage("/kb/binarize/planes");
  ros::Publisher gray_pub = H.advertise<sensor_msgs::Image>("/kb/preprocess/gray");
  ros::Publisher grad_pub = H.advertise<sensor_msgs::Image>("/kb/gradient/planes");
  ASSERT_TRUE(Harness::connected(gray_pub) && Harness::connected(grad_pub));
  auto bad = [&](const std::string& what,
                 const std::function<void(sensor_msgs::Image&, sensor_msgs::Image&)>& spoil) {
    const uint64_t before = H.errorsOf(node);
    const std_msgs::Header h = H.header();
    sensor_msgs::ImagePtr g = H.grayMsg(h), p = H.gradientMsg(h);
    spoil(*g, *p);
    gray_pub.publish(g);
    grad_pub.publish(p);
    EXPECT_TRUE(H.errorReported(node, before, what));
  };
  bad("gray not mono8", [](sensor_msgs::Image& g, sensor_msgs::Image&) {
    g.encoding = "rgb8";
    g.step = g.width * 3;
    g.data.resize(g.step * g.height);
  });
  bad("empty gray", [](sensor_msgs::Image& g, sensor_msgs::Image&) {
    g.width = g.height = g.step = 0;
    g.data.clear();
  });
  bad("gradient planes of another size", [](sensor_msgs::Image&, sensor_msgs::Image& p) {
    p.width /= 2;
    p.step /= 2;
  });
  bad("gradient planes not 16SC1",
      [](sensor_msgs::Image&, sensor_msgs::Image& p) { p.encoding = "16UC1"; });

  const std_msgs::Header h = H.header();
  gray_pub.publish(H.grayMsg(h));
  grad_pub.publish(H.gradientMsg(h));
  ASSERT_TRUE(arrived(H.images_, "/kb/binarize/planes", h.stamp));
  EXPECT_EQ(H.images_["/kb/binarize/planes"]->data, H.binaryMsg(h)->data)
      << "not FrontEnd's binary planes";
}

TEST(BadInput, Segmenter) {
  Harness& H = *harness;
  const std::string node = "sg/segmenter";
  H.listenSegments("/sg/segmenter/segments");
  ros::Publisher bin_pub = H.advertise<sensor_msgs::Image>("/sg/binarize/planes");
  ros::Publisher grad_pub = H.advertise<sensor_msgs::Image>("/sg/gradient/planes");
  ASSERT_TRUE(Harness::connected(bin_pub) && Harness::connected(grad_pub));
  auto bad = [&](const std::string& what,
                 const std::function<void(sensor_msgs::Image&, sensor_msgs::Image&)>& spoil) {
    const uint64_t before = H.errorsOf(node);
    const std_msgs::Header h = H.header();
    sensor_msgs::ImagePtr b = H.binaryMsg(h), p = H.gradientMsg(h);
    spoil(*b, *p);
    bin_pub.publish(b);
    grad_pub.publish(p);
    EXPECT_TRUE(H.errorReported(node, before, what));
  };
  bad("binary planes not mono8",
      [](sensor_msgs::Image& b, sensor_msgs::Image&) { b.encoding = "16SC1"; });
  bad("binary planes not 4 planes", [](sensor_msgs::Image& b, sensor_msgs::Image&) {
    b.height -= 1;
    b.data.resize(b.step * b.height);
  });
  bad("empty gradient", [](sensor_msgs::Image&, sensor_msgs::Image& p) {
    p.width = p.height = p.step = 0;
    p.data.clear();
  });

  const std_msgs::Header h = H.header();
  bin_pub.publish(H.binaryMsg(h));
  grad_pub.publish(H.gradientMsg(h));
  ASSERT_TRUE(arrived(H.segments_, "/sg/segmenter/segments", h.stamp));
  const SegmentArrayPtr expected = H.segmentsMsg(h);
  const SegmentArray& got = *H.segments_["/sg/segmenter/segments"];
  EXPECT_EQ(got.segment_count, expected->segment_count);
  ASSERT_EQ(got.segments.size(), expected->segments.size());
  for (std::size_t i = 0; i < got.segments.size(); ++i) {
    EXPECT_TRUE(got.segments[i] == expected->segments[i]) << "segment " << i;
    if (!(got.segments[i] == expected->segments[i])) break;
  }
}

// The checks of a detecting nodelet once its image input is known to work: missing camera_info
// (WARN, detections without pose), zero camera_info (ERROR, detections without pose), then a good
// camera_info (poses for the tags of known size; tag 11: size 0, no pose, WARN).
void checkCameraInfoAndSizes(
    const std::string& node, const std::string& ns,
    const std::function<ros::Time(const std_msgs::Header&)>& publish_frame) {
  Harness& H = *harness;
  const std::string det_topic = "/" + ns + "/tag_detections";
  ros::Publisher info_pub = H.advertise<sensor_msgs::CameraInfo>("/" + ns + "/camera_info");
  ASSERT_TRUE(Harness::connected(info_pub));

  // No camera_info yet.
  ros::Time stamp = publish_frame(H.header());
  ASSERT_TRUE(arrived(H.detections_, det_topic, stamp));
  const auto& first = *H.detections_[det_topic];
  EXPECT_GE(first.detections.size(), 5u);
  for (const auto& d : first.detections) EXPECT_FALSE(d.pose_valid);
  EXPECT_TRUE(H.warnReported(node, "camera_info"));

  // Zero camera_info: retried because camera_info and image travel on separate connections.
  bool zero_seen = false;
  for (int attempt = 0; attempt < 5 && !zero_seen; ++attempt) {
    const uint64_t before = H.errorsOf(node);
    const std_msgs::Header h = H.header();
    info_pub.publish(H.cameraInfo(h, true));
    ros::WallDuration(0.2).sleep();
    stamp = publish_frame(h);
    ASSERT_TRUE(arrived(H.detections_, det_topic, stamp));
    zero_seen = H.errorReported(node, before, "zero camera_info");
  }
  EXPECT_TRUE(zero_seen);
  for (const auto& d : H.detections_[det_topic]->detections) EXPECT_FALSE(d.pose_valid);

  // Good camera_info.
  bool posed = false;
  for (int attempt = 0; attempt < 5 && !posed; ++attempt) {
    const std_msgs::Header h = H.header();
    info_pub.publish(H.cameraInfo(h, false));
    ros::WallDuration(0.2).sleep();
    stamp = publish_frame(h);
    ASSERT_TRUE(arrived(H.detections_, det_topic, stamp));
    for (const auto& d : H.detections_[det_topic]->detections) posed = posed || d.pose_valid;
  }
  ASSERT_TRUE(posed);
  bool saw_unknown = false;
  for (const auto& d : H.detections_[det_topic]->detections) {
    const int id = d.id.at(0);
    if (id == 11) {
      saw_unknown = true;
      EXPECT_EQ(d.size.at(0), 0.0);
      EXPECT_FALSE(d.pose_valid);
    } else {
      EXPECT_EQ(d.size.at(0), 0.16) << "tag " << id;
      EXPECT_TRUE(d.pose_valid) << "tag " << id;
    }
  }
  EXPECT_TRUE(saw_unknown) << "tag 11 (no size) was not detected";
  EXPECT_TRUE(H.warnReported(node, "unknown size"));
}

TEST(BadInput, QuadDecodePose) {
  Harness& H = *harness;
  const std::string node = "qdp/quad_decode_pose";
  H.listenDetections("/qdp/tag_detections");
  ros::Publisher gray_pub = H.advertise<sensor_msgs::Image>("/qdp/preprocess/gray");
  ros::Publisher seg_pub = H.advertise<SegmentArray>("/qdp/segmenter/segments");
  ASSERT_TRUE(Harness::connected(gray_pub) && Harness::connected(seg_pub));
  auto bad = [&](const std::string& what,
                 const std::function<void(sensor_msgs::Image&, SegmentArray&)>& spoil) {
    const uint64_t before = H.errorsOf(node);
    const std_msgs::Header h = H.header();
    sensor_msgs::ImagePtr g = H.grayMsg(h);
    SegmentArrayPtr s = H.segmentsMsg(h);
    spoil(*g, *s);
    gray_pub.publish(g);
    seg_pub.publish(s);
    EXPECT_TRUE(H.errorReported(node, before, what));
  };
  bad("segment counts do not add up",
      [](sensor_msgs::Image&, SegmentArray& s) { s.segment_count[0] += 1; });
  bad("segment outside the frame",
      [](sensor_msgs::Image&, SegmentArray& s) { s.segments.at(0).x0 = s.width + 5; });
  bad("segments for another frame size",
      [](sensor_msgs::Image&, SegmentArray& s) { s.width = 640; });
  bad("gray not mono8", [](sensor_msgs::Image& g, SegmentArray&) { g.encoding = "bgr16"; });
  bad("gray step mismatch",
      [](sensor_msgs::Image& g, SegmentArray&) { g.data.resize(g.data.size() - 1); });

  checkCameraInfoAndSizes(node, "qdp", [&](const std_msgs::Header& h) {
    gray_pub.publish(H.grayMsg(h));
    seg_pub.publish(H.segmentsMsg(h));
    return h.stamp;
  });
}

// Detector and AprilTag3Detector: image input.
void checkImageDetector(const std::string& node, const std::string& ns) {
  Harness& H = *harness;
  H.listenDetections("/" + ns + "/tag_detections");
  ros::Publisher pub = H.advertise<sensor_msgs::Image>("/" + ns + "/image");
  ASSERT_TRUE(Harness::connected(pub));
  auto bad = [&](const std::string& what, const std::function<void(sensor_msgs::Image&)>& spoil) {
    const uint64_t before = H.errorsOf(node);
    sensor_msgs::ImagePtr m = H.grayMsg(H.header());
    spoil(*m);
    pub.publish(m);
    EXPECT_TRUE(H.errorReported(node, before, what));
  };
  bad("wrong encoding", [](sensor_msgs::Image& m) { m.encoding = "32FC1"; });
  bad("empty image", [](sensor_msgs::Image& m) {
    m.width = m.height = m.step = 0;
    m.data.clear();
  });
  bad("step < width", [](sensor_msgs::Image& m) { m.step = m.width / 2; });
  bad("too small", [](sensor_msgs::Image& m) {
    m.width = m.height = m.step = 4;
    m.data.resize(16);
  });
  checkCameraInfoAndSizes(node, ns, [&](const std_msgs::Header& h) {
    pub.publish(H.grayMsg(h));
    return h.stamp;
  });
  // A photo beyond 2048 x 2048 (the scene upscaled x3, 2256 x 1440) is no error for the
  // detecting nodelets: the same tags, corners x3 (the Detector decimates its front end by 2).
  const std::string topic = "/" + ns + "/tag_detections";
  sensor_msgs::ImagePtr small = H.grayMsg(H.header());
  pub.publish(small);
  ASSERT_TRUE(arrived(H.detections_, topic, small->header.stamp));
  const auto expected = *H.detections_[topic];
  cv::Mat big;
  cv::resize(H.scene_.image, big, cv::Size(), 3, 3, cv::INTER_CUBIC);
  sensor_msgs::ImagePtr large = H.grayMsg(H.header());
  large->width = large->step = big.cols;
  large->height = big.rows;
  large->data.assign(big.data, big.data + big.total());
  pub.publish(large);
  ASSERT_TRUE(arrived(H.detections_, topic, large->header.stamp)) << node << ": no detections for a 2256x1440 image";
  const auto& got = *H.detections_[topic];
  ASSERT_EQ(got.detections.size(), expected.detections.size());
  for (const auto& e : expected.detections) {
    double off = 1e9;
    for (const auto& g : got.detections)
      if (g.id == e.id) off = std::hypot(g.centre[0] - 3 * e.centre[0] - 1, g.centre[1] - 3 * e.centre[1] - 1);
    // Pixel centres at integers: x3 maps x to 3 x + 1. Within 1 px of the scene's own pixels.
    EXPECT_LT(off, 3.0) << node << ": tag " << (e.id.empty() ? -1 : e.id[0]) << " not at x3 in the large image";
  }
}

TEST(BadInput, Detector) {
  checkImageDetector("det/detector", "det");
  // tf: camera -> the standalone tag's name, for tag 0.
  EXPECT_TRUE(waitFor([&] { return harness->tf_children_.count("tag_zero") > 0; }, 5))
      << "no tf for tag_zero";
  EXPECT_EQ(harness->tf_children_["tag_zero"], "camera");
  EXPECT_EQ(harness->tf_children_.count("tag_11"), 0u) << "tf for a tag of unknown size";
}

TEST(BadInput, AprilTag3Detector) { checkImageDetector("at3/apriltag3", "at3"); }

// A whole chain: bad camera images at its Preprocess, then a good one still gives detections.
TEST(BadInput, ChainKeepsRunning) {
  Harness& H = *harness;
  H.listenDetections("/chain/tag_detections");
  ros::Publisher pub = H.advertise<sensor_msgs::Image>("/chain/image");
  ASSERT_TRUE(Harness::connected(pub));
  for (const char* enc : {"yuv422", "mono16"}) {
    const uint64_t before = H.errorsOf("chain/preprocess");
    sensor_msgs::ImagePtr m = H.grayMsg(H.header());
    m->encoding = enc;
    pub.publish(m);
    EXPECT_TRUE(H.errorReported("chain/preprocess", before, enc));
  }
  sensor_msgs::ImagePtr good = H.grayMsg(H.header());
  pub.publish(good);
  ASSERT_TRUE(arrived(H.detections_, "/chain/tag_detections", good->header.stamp));
  EXPECT_GE(H.detections_["/chain/tag_detections"]->detections.size(), 5u);
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "bad_input_test");
  Harness h;
  harness = &h;
  const int rc = RUN_ALL_TESTS();
  harness = nullptr;
  return rc;
}
