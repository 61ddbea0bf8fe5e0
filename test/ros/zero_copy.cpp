// rostest zero_copy (zero_copy.test): the chain Preprocess -> Gradient -> KirschBinarize ->
// Segmenter -> QuadDecodePose in one nodelet manager passes every message as a shared pointer
// (the buffer address a producer published equals the one its consumer received, on every link),
// and the chain gives the same detections as the fused Detector on the demo scene (bit for bit:
// the same corners, the same poses).
#include <diagnostic_msgs/DiagnosticArray.h>
#include <gtest/gtest.h>
#include <ros/ros.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>

#include <map>
#include <string>

#include "ros_test_util.h"
#include "ravven_tag/TagDetectionArray.h"
#include "ravven_tag/sim/scene.h"

namespace {

using ravven_tag::rostest_util::waitFor;
using ravven_tag::rostest_util::diagnosticValue;

using ravven_tag::TagDetectionArray;

class ZeroCopyTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(ravven_tag::sim::renderScene(ravven_tag::sim::defaultDemoScene(), &scene_).ok());
    image_pub_ = nh_.advertise<sensor_msgs::Image>("/camera/image", 5);
    info_pub_ = nh_.advertise<sensor_msgs::CameraInfo>("/camera/camera_info", 5);
    chain_sub_ = nh_.subscribe<TagDetectionArray>(
        "/chain/tag_detections", 20,
        [this](const TagDetectionArray::ConstPtr& m) { chain_[m->header.stamp] = m; });
    fused_sub_ = nh_.subscribe<TagDetectionArray>(
        "/fused/tag_detections", 20,
        [this](const TagDetectionArray::ConstPtr& m) { fused_[m->header.stamp] = m; });
    diag_sub_ = nh_.subscribe<diagnostic_msgs::DiagnosticArray>(
        "/diagnostics", 50, [this](const diagnostic_msgs::DiagnosticArray::ConstPtr& m) {
          for (const auto& s : m->status) diagnostics_[s.name.substr(0, s.name.find(':'))] = s;
        });
  }

  void publishFrame(const ros::Time& stamp) {
    const ravven_tag::sim::CameraModel cam = ravven_tag::sim::defaultDemoScene().camera;
    sensor_msgs::CameraInfo info;
    info.header.stamp = stamp;
    info.header.frame_id = "camera";
    info.width = cam.width;
    info.height = cam.height;
    info.distortion_model = "plumb_bob";
    info.D.assign(5, 0.0);
    info.K = {cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1};
    info_pub_.publish(info);
    sensor_msgs::Image img;
    img.header = info.header;
    img.width = scene_.image.cols;
    img.height = scene_.image.rows;
    img.encoding = "mono8";
    img.step = img.width;
    img.data.assign(scene_.image.data, scene_.image.data + img.step * img.height);
    image_pub_.publish(img);
  }

  ros::NodeHandle nh_;
  ravven_tag::sim::RenderedScene scene_;
  ros::Publisher image_pub_, info_pub_;
  ros::Subscriber chain_sub_, fused_sub_, diag_sub_;
  std::map<ros::Time, TagDetectionArray::ConstPtr> chain_, fused_;
  std::map<std::string, diagnostic_msgs::DiagnosticStatus> diagnostics_;
};

TEST_F(ZeroCopyTest, BuffersArePassedAlongTheChainAndChainEqualsFused) {
  // Both detectors publish tf, so they subscribe without any other listener (one connection: the
  // subscriptions of one process to one topic share it).
  ASSERT_TRUE(waitFor(
      [&] { return image_pub_.getNumSubscribers() > 0 && info_pub_.getNumSubscribers() > 0; }, 30))
      << "chain and fused did not subscribe to /camera/image";
  ASSERT_TRUE(waitFor(
      [&] { return chain_sub_.getNumPublishers() > 0 && fused_sub_.getNumPublishers() > 0; }, 30));

  const int kFrames = 4;
  ros::Time last;
  for (int i = 0; i < kFrames; ++i) {
    last = ros::Time::now();
    publishFrame(last);
    ASSERT_TRUE(waitFor([&] { return chain_.count(last) && fused_.count(last); }, 20))
        << "no detections for frame " << i << " (chain " << chain_.count(last) << ", fused "
        << fused_.count(last) << ")";
  }

  // Chain and fused: the same code on the same pixels, so the same detections exactly.
  const TagDetectionArray& c = *chain_[last];
  const TagDetectionArray& f = *fused_[last];
  ASSERT_EQ(c.detections.size(), f.detections.size());
  EXPECT_GE(c.detections.size(), 5u) << "the demo scene has 6 tags";
  int with_pose = 0;
  for (std::size_t i = 0; i < c.detections.size(); ++i) {
    const auto& a = c.detections[i];
    const auto& b = f.detections[i];
    EXPECT_EQ(a.id, b.id);
    EXPECT_EQ(a.hamming, b.hamming);
    EXPECT_EQ(a.decision_margin, b.decision_margin);
    for (int j = 0; j < 8; ++j) EXPECT_EQ(a.corners[j], b.corners[j]) << "tag " << a.id[0];
    EXPECT_EQ(a.pose_valid, b.pose_valid);
    EXPECT_EQ(a.pose.pose.pose.position.x, b.pose.pose.pose.position.x);
    EXPECT_EQ(a.pose.pose.pose.position.z, b.pose.pose.pose.position.z);
    EXPECT_EQ(a.pose.pose.pose.orientation.w, b.pose.pose.pose.orientation.w);
    with_pose += a.pose_valid ? 1 : 0;
    EXPECT_EQ(a.size.at(0), 0.16);
  }
  EXPECT_EQ(with_pose, static_cast<int>(c.detections.size()));

  // Every chain nodelet reports the buffers of the last frame once it has processed all of them.
  const std::vector<std::string> names = {"chain/preprocess", "chain/gradient",
                                          "chain/kirsch_binarize", "chain/segmenter",
                                          "chain/quad_decode_pose"};
  diagnostics_.clear();
  ASSERT_TRUE(waitFor(
      [&] {
        for (const auto& n : names) {
          const auto it = diagnostics_.find(n);
          if (it == diagnostics_.end() || diagnosticValue(it->second, "frames") != std::to_string(kFrames))
            return false;
        }
        return true;
      },
      15))
      << "no diagnostics with frames = " << kFrames << " from every chain nodelet";
  auto value = [&](const std::string& node, const std::string& key) {
    const std::string v = diagnosticValue(diagnostics_[node], key);
    EXPECT_FALSE(v.empty()) << node << " has no '" << key << "'";
    EXPECT_NE(v, "0x0") << node << " " << key;
    return v;
  };
  for (const auto& n : names) {
    EXPECT_EQ(diagnostics_[n].level, diagnostic_msgs::DiagnosticStatus::OK)
        << n << ": " << diagnostics_[n].message;
    EXPECT_EQ(diagnosticValue(diagnostics_[n], "frames dropped"), "0") << n;
  }
  // mono8 without padding: Preprocess forwards the input message itself as preprocess/gray.
  EXPECT_EQ(value("chain/preprocess", "out preprocess/gray buffer"),
            value("chain/preprocess", "in image buffer"));
  const std::string gray = value("chain/preprocess", "out preprocess/gray buffer");
  EXPECT_EQ(gray, value("chain/kirsch_binarize", "in preprocess/gray buffer"));
  EXPECT_EQ(gray, value("chain/quad_decode_pose", "in preprocess/gray buffer"));
  EXPECT_EQ(value("chain/preprocess", "out preprocess/smoothed buffer"),
            value("chain/gradient", "in preprocess/smoothed buffer"));
  const std::string planes = value("chain/gradient", "out gradient/planes buffer");
  EXPECT_EQ(planes, value("chain/kirsch_binarize", "in gradient/planes buffer"));
  EXPECT_EQ(planes, value("chain/segmenter", "in gradient/planes buffer"));
  EXPECT_EQ(value("chain/kirsch_binarize", "out binarize/planes buffer"),
            value("chain/segmenter", "in binarize/planes buffer"));
  EXPECT_EQ(value("chain/segmenter", "out segmenter/segments buffer"),
            value("chain/quad_decode_pose", "in segmenter/segments buffer"));
}

// The lazy debug images: chain and fused draw the same pictures of the same planes (except
// segmenter/debug, which the chain's Segmenter draws without the gray image it does not receive).
TEST_F(ZeroCopyTest, DebugImagesOfChainAndFusedAgree) {
  const std::vector<std::string> topics = {"preprocess/debug", "gradient/debug", "kirsch/debug",
                                           "binarize/debug", "segmenter/debug"};
  std::map<std::string, sensor_msgs::ImageConstPtr> got;
  std::vector<ros::Subscriber> subs;
  for (const std::string& ns : {"/chain/", "/fused/"})
    for (const std::string& t : topics) {
      const std::string topic = ns + t;
      subs.push_back(nh_.subscribe<sensor_msgs::Image>(
          topic, 5, [&got, topic](const sensor_msgs::ImageConstPtr& m) { got[topic] = m; }));
    }
  ASSERT_TRUE(waitFor(
      [&] {
        for (const auto& s : subs)
          if (s.getNumPublishers() == 0) return false;
        return image_pub_.getNumSubscribers() > 0;
      },
      30));
  ros::WallDuration(0.5).sleep();  // the publishers' side of the new connections
  const ros::Time stamp = ros::Time::now();
  publishFrame(stamp);
  ASSERT_TRUE(waitFor(
      [&] {
        if (got.size() < 2 * topics.size()) return false;
        for (const auto& g : got)
          if (g.second->header.stamp != stamp) return false;
        return true;
      },
      30))
      << "debug images: " << got.size() << " of " << 2 * topics.size();
  for (const std::string& t : topics) {
    const auto& c = *got["/chain/" + t];
    const auto& f = *got["/fused/" + t];
    EXPECT_EQ(c.encoding, "bgr8");
    EXPECT_EQ(c.width, f.width) << t;
    EXPECT_EQ(c.height, f.height) << t;
    if (t != "segmenter/debug")
      EXPECT_TRUE(c.data == f.data) << t << " differs between chain and fused";
  }
}

TEST_F(ZeroCopyTest, SubscribesOnlyWhileListenedTo) {
  ros::Publisher pub = nh_.advertise<sensor_msgs::Image>("/lazy_camera/image", 1);
  // Nobody listens to /lazy/*: the detector must stay unsubscribed (checked for a bounded time).
  EXPECT_FALSE(waitFor([&] { return pub.getNumSubscribers() > 0; }, 3));
  {
    ros::Subscriber s = nh_.subscribe<TagDetectionArray>(
        "/lazy/tag_detections", 1, [this](const TagDetectionArray::ConstPtr&) {});
    EXPECT_TRUE(waitFor([&] { return pub.getNumSubscribers() > 0; }, 20))
        << "did not subscribe on demand";
  }
  EXPECT_TRUE(waitFor([&] { return pub.getNumSubscribers() == 0; }, 20))
      << "did not unsubscribe at zero";
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "zero_copy_test");
  ros::NodeHandle nh;
  return RUN_ALL_TESTS();
}
