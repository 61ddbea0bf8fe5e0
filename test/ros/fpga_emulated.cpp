// rostest fpga_emulated (fpga_emulated.test): the fpga backend (fpga_emulator -> emulated device
// file -> FpgaFrontend -> QuadDecodePose) gives the CPU chain's detections on the same frames,
// with the same stamps (the FPGA's one frame later: the list of frame N rides in frame N+1), and
// a dynamic_reconfigure change of FpgaFrontend reaches the control registers of the device and
// changes what the emulator produces.
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <dynamic_reconfigure/DoubleParameter.h>
#include <dynamic_reconfigure/Reconfigure.h>
#include <gtest/gtest.h>
#include <ros/ros.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>

#include <opencv2/core.hpp>

#include "ros_test_util.h"
#include "ravven_tag/SegmentArray.h"
#include "ravven_tag/TagDetectionArray.h"
#include "ravven_tag/detection.h"
#include "ravven_tag/fpga/frame_source.h"
#include "ravven_tag/fpga/register_map.h"
#include "ravven_tag/sim/dataset.h"

namespace {

using ravven_tag::rostest_util::waitFor;

using ravven_tag::SegmentArray;
using ravven_tag::TagDetectionArray;

class FpgaEmulatedTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ravven_tag::sim::DatasetSpec spec;
    spec.seed = 77;
    spec.frames_per_bin = 1;
    spec.distractors_per_kind = 0;
    spec.max_distance_m = 3.0;
    spec.max_tilt_deg = 60.0;
    const auto set = ravven_tag::sim::makeSyntheticSet(spec);
    for (std::size_t i = 0; i < set.size() && frames_.size() < 8; i += 2) {
      ravven_tag::sim::RenderedScene scene;
      ASSERT_TRUE(ravven_tag::sim::renderFrame(set[i], &scene).ok());
      frames_.push_back(scene.image.clone());
      camera_ = set[i].intrinsics;
    }
    ASSERT_GE(frames_.size(), 4u);
    image_pub_ = nh_.advertise<sensor_msgs::Image>("/camera/image", 5);
    info_pub_ = nh_.advertise<sensor_msgs::CameraInfo>("/camera/camera_info", 5, true);
    chain_sub_ = nh_.subscribe<TagDetectionArray>("/chain/tag_detections", 50,
                                                  [this](const TagDetectionArray::ConstPtr& m) { chain_[m->header.stamp] = m; });
    fpga_sub_ = nh_.subscribe<TagDetectionArray>("/fpga/tag_detections", 50,
                                                 [this](const TagDetectionArray::ConstPtr& m) { fpga_[m->header.stamp] = m; });
    segments_sub_ = nh_.subscribe<SegmentArray>("/fpga/segmenter/segments", 50,
                                                [this](const SegmentArray::ConstPtr& m) { segments_[m->header.stamp] = m; });
    nh_.param<std::string>("device_file", device_file_, "/tmp/ravven_fpga_rostest_emulated");
    // Stamps move forward across the tests of this file (one launch for all of them).
    stamp_ = ros::Time::now();
  }

  void publishFrame(int i, const ros::Time& stamp) {
    sensor_msgs::CameraInfo info;
    info.header.stamp = stamp;
    info.header.frame_id = "camera";
    info.width = frames_[i].cols;
    info.height = frames_[i].rows;
    info.distortion_model = "plumb_bob";
    info.D.assign(5, 0.0);
    info.K = {camera_.fx, 0, camera_.cx, 0, camera_.fy, camera_.cy, 0, 0, 1};
    info_pub_.publish(info);
    sensor_msgs::Image img;
    img.header = info.header;
    img.width = frames_[i].cols;
    img.height = frames_[i].rows;
    img.encoding = "mono8";
    img.step = img.width;
    img.data.assign(frames_[i].data, frames_[i].data + img.step * img.height);
    image_pub_.publish(img);
  }

  // Both backends connected and producing: frame 0 repeated (the same image, so the previous
  // frame's statistics agree whichever frames each side saw first).
  void warmUp() {
    ASSERT_TRUE(waitFor([&] { return chain_sub_.getNumPublishers() > 0 && fpga_sub_.getNumPublishers() > 0; }, 60));
    ASSERT_TRUE(waitFor([&] { return image_pub_.getNumSubscribers() >= 2; }, 60)) << "chain + emulator";
    for (int k = 0; k < 200; ++k) {
      publishFrame(0, nextStamp());
      waitFor([] { return false; }, 0.1);
      if (chain_.size() >= 3 && fpga_.size() >= 3) return;
    }
    FAIL() << "no output: chain " << chain_.size() << ", fpga " << fpga_.size();
  }

  ros::Time nextStamp() {
    stamp_ += ros::Duration(0.05);
    return stamp_;
  }

  static bool sameDetections(const TagDetectionArray& a, const TagDetectionArray& b, std::string* why) {
    if (a.detections.size() != b.detections.size()) {
      *why = std::to_string(a.detections.size()) + " vs " + std::to_string(b.detections.size()) + " detections";
      return false;
    }
    for (std::size_t i = 0; i < a.detections.size(); ++i) {
      const auto& x = a.detections[i];
      const auto& y = b.detections[i];
      if (x.id != y.id || x.hamming != y.hamming || x.corners != y.corners || x.decision_margin != y.decision_margin ||
          x.pose.pose.pose.position.x != y.pose.pose.pose.position.x) {
        *why = "detection " + std::to_string(i) + " differs";
        return false;
      }
    }
    return true;
  }

  ros::NodeHandle nh_;
  std::vector<cv::Mat> frames_;
  ravven_tag::CameraIntrinsics camera_;
  ros::Publisher image_pub_, info_pub_;
  ros::Subscriber chain_sub_, fpga_sub_, segments_sub_;
  std::map<ros::Time, TagDetectionArray::ConstPtr> chain_, fpga_;
  std::map<ros::Time, SegmentArray::ConstPtr> segments_;
  ros::Time stamp_;
  std::string device_file_;
};

TEST_F(FpgaEmulatedTest, DetectionsEqualTheChainFrameForFrame) {
  warmUp();
  std::vector<ros::Time> stamps;
  int detections = 0;
  for (std::size_t i = 1; i <= frames_.size(); ++i) {
    // The last round repeats frame 0: it carries the list of the last real frame.
    const int frame = i < frames_.size() ? static_cast<int>(i) : 0;
    const ros::Time t = nextStamp();
    publishFrame(frame, t);
    stamps.push_back(t);
    const ros::Time prev = stamps.size() >= 2 ? stamps[stamps.size() - 2] : ros::Time();
    ASSERT_TRUE(waitFor([&] { return chain_.count(t) && (prev.isZero() || fpga_.count(prev)); }, 20))
        << "frame " << i << ": chain " << chain_.count(t) << ", fpga (previous frame) " << fpga_.count(prev);
  }
  stamps.pop_back();  // the flush frame
  for (const ros::Time& t : stamps) {
    std::string why;
    ASSERT_TRUE(fpga_.count(t)) << t;
    EXPECT_TRUE(sameDetections(*chain_[t], *fpga_[t], &why)) << "stamp " << t << ": " << why;
    ASSERT_TRUE(segments_.count(t));
    // The FPGA's segments carry the blob features (extended records).
    for (const auto& s : segments_[t]->segments) EXPECT_TRUE(s.has_features);
    detections += static_cast<int>(chain_[t]->detections.size());
  }
  EXPECT_GT(detections, static_cast<int>(stamps.size()));  // the frames have tags
}

TEST_F(FpgaEmulatedTest, ReconfigureReachesTheRegistersAndChangesTheOutput) {
  warmUp();
  // The same frame repeated: its segment count with the default thresholds.
  auto segmentsOf = [&](int frame) -> long {
    ros::Time last;
    for (int k = 0; k < 4; ++k) {
      last = nextStamp();
      publishFrame(frame, last);
      waitFor([] { return false; }, 0.05);
    }
    const ros::Time flush = nextStamp();
    publishFrame(frame, flush);
    if (!waitFor([&] { return segments_.count(last) > 0; }, 20)) return -1;
    return static_cast<long>(segments_[last]->segments.size());
  };
  const long before = segmentsOf(1);
  ASSERT_GT(before, 0);

  dynamic_reconfigure::Reconfigure srv;
  dynamic_reconfigure::DoubleParameter k_lo, k_hi;
  k_lo.name = "k_lo";
  k_lo.value = 6.0;
  k_hi.name = "k_hi";
  k_hi.value = 12.0;
  srv.request.config.doubles = {k_lo, k_hi};
  ASSERT_TRUE(ros::service::waitForService("/fpga/fpga_frontend/set_parameters", 30000));
  ASSERT_TRUE(ros::service::call("/fpga/fpga_frontend/set_parameters", srv));

  // The registers of the device, read through the same FrameSource code as the nodelet's.
  ravven_tag::fpga::FrameSourceConfig cfg;
  cfg.kind = ravven_tag::fpga::FrameSourceKind::kFile;
  cfg.path = device_file_;
  std::unique_ptr<ravven_tag::fpga::FrameSource> source;
  ASSERT_TRUE(ravven_tag::fpga::openFrameSource(cfg, &source).ok());
  uint32_t k_lo_q8 = 0, k_hi_q8 = 0, commit = 0, applied = 0;
  ASSERT_TRUE(waitFor([&] {
    source->readRegister(ravven_tag::fpga::kRegKLoQ8, &k_lo_q8);
    source->readRegister(ravven_tag::fpga::kRegKHiQ8, &k_hi_q8);
    return k_lo_q8 == 6u * 256 && k_hi_q8 == 12u * 256;
  }, 10)) << "K_LO_Q8 " << k_lo_q8 << ", K_HI_Q8 " << k_hi_q8;

  const long after = segmentsOf(1);
  source->readRegister(ravven_tag::fpga::kRegConfigCommit, &commit);
  source->readRegister(ravven_tag::fpga::kRegConfigApplied, &applied);
  EXPECT_EQ(commit, applied) << "the device latched the commit";
  ASSERT_GE(after, 0);
  // Higher thresholds keep fewer edge pixels: fewer blobs.
  EXPECT_LT(after, before) << "segments of the same frame before / after k_lo 3 -> 6, k_hi 7 -> 12";
}

}  // namespace

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "rostest_fpga_emulated");
  ros::NodeHandle nh;
  return RUN_ALL_TESTS();
}
