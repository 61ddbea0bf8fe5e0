// The front end on real photos (test/data/apriltag-test, and ViSP's when present): the
// streaming segmenter equals the two-pass oracle on every binary plane of every photo, in both
// statistics modes, and each frame's Table 7.1 stream decodes to what was encoded.
#include <gtest/gtest.h>

#include <dirent.h>

#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "ravven_tag/fpga/stream_format.h"
#include "ravven_tag/front_end.h"
#include "support/segment_oracle.h"

using namespace ravven_tag;

namespace {

// The photos of one folder (.jpg, .png, .jpeg), sorted; none when the folder is absent.
std::vector<std::string> imagesIn(const std::string& dir) {
  std::vector<std::string> out;
  DIR* d = opendir(dir.c_str());
  if (!d) return out;
  while (dirent* f = readdir(d)) {
    const std::string name = f->d_name;
    const auto dot = name.rfind('.');
    const std::string ext = dot == std::string::npos ? "" : name.substr(dot);
    if (ext == ".jpg" || ext == ".png" || ext == ".jpeg") out.push_back(dir + "/" + name);
  }
  closedir(d);
  std::sort(out.begin(), out.end());
  return out;
}

// AprilTag 3's regression photos (in the repository, test/data/apriltag-test), then ViSP's photo
// when it is beside the checkout (GPL-2, not in the repository; left out with a message).
std::vector<std::string> peerImages() {
  std::vector<std::string> out = imagesIn(std::string(RAVVEN_SOURCE_DIR) + "/test/data/apriltag-test");
  const std::string visp = std::string(RAVVEN_SHARED_DIR) + "/peer-data/visp-apriltag";
  const std::vector<std::string> more = imagesIn(visp);
  if (more.empty())
    std::printf("[peer] optional ViSP photo (GPL-2, not in the repository) not found at %s: left out\n", visp.c_str());
  out.insert(out.end(), more.begin(), more.end());
  return out;
}

}  // namespace

TEST(PeerData, SegmenterEqualsTwoPassOracleOnEveryPlane) {
  const auto images = peerImages();
  ASSERT_FALSE(images.empty()) << "test data missing from the checkout: " RAVVEN_SOURCE_DIR "/test/data/apriltag-test";
  int planes = 0;
  size_t segments = 0;
  for (const auto& path : images) {
    const cv::Mat bgr = cv::imread(path, cv::IMREAD_COLOR);
    ASSERT_FALSE(bgr.empty()) << path;
    for (StatisticsMode mode : {StatisticsMode::kCurrentFrame, StatisticsMode::kPreviousFrame}) {
      for (GrayMode gray_mode : {GrayMode::kShiftAdd, GrayMode::kBt601}) {
        FrontEndOptions o;
        o.binarize.statistics_mode = mode;
        o.preprocess.gray_mode = gray_mode;
        FrontEnd fe(o);
        FrontEndFrame f;
        // Twice, so the previous-frame mode has statistics on the second frame.
        for (int rep = 0; rep < 2; ++rep) {
          const Status st = fe.process(ImageView<const uint8_t>(bgr.data, bgr.cols, bgr.rows, bgr.step),
                                       PixelFormat::kBgr8, &f);
          ASSERT_TRUE(st.ok()) << path << ": " << st.toString();
        }
        for (int d = 0; d < kNumDirections; ++d) {
          const SegmentList want = oracle::segment(f.binary[d].cview(), f.theta_q13.cview(),
                                                   static_cast<Direction>(d), o.segmenter);
          const std::string diff = oracle::difference(f.segments[d], want);
          EXPECT_TRUE(diff.empty()) << path << " direction " << d << ": " << diff;
          segments += want.segments.size();
          ++planes;
        }
      }
    }
  }
  std::printf("[peer] %zu photos, %d binary planes, %zu segments: streaming == two-pass oracle\n",
              images.size(), planes, segments);
}

TEST(PeerData, StreamRoundTripOnEveryPhoto) {
  const auto images = peerImages();
  ASSERT_FALSE(images.empty()) << "test data missing from the checkout: " RAVVEN_SOURCE_DIR "/test/data/apriltag-test";
  for (const auto& path : images) {
    const cv::Mat gray = cv::imread(path, cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(gray.empty()) << path;
    FrontEnd fe;
    FrontEndFrame prev, cur;
    ASSERT_TRUE(fe.process(ImageView<const uint8_t>(gray.data, gray.cols, gray.rows, gray.step), PixelFormat::kMono8, &prev).ok());
    ASSERT_TRUE(fe.process(ImageView<const uint8_t>(gray.data, gray.cols, gray.rows, gray.step), PixelFormat::kMono8, &cur).ok());
    std::vector<uint64_t> words;
    fpga::EncodeReport rep;
    ASSERT_TRUE(fpga::encodeFrame(cur, prev.segments, &words, &rep).ok()) << path;
    fpga::DecodedFrame dec;
    ASSERT_TRUE(fpga::decodeFrame(words.data(), gray.cols, gray.rows, &dec).ok()) << path;
    for (int y = 0; y < gray.rows; ++y)
      for (int x = 0; x < gray.cols; ++x) {
        ASSERT_EQ(dec.gray.at(x, y), cur.gray.at(x, y));
        for (int d = 0; d < kNumDirections; ++d)
          ASSERT_EQ(dec.kirsch[d].at(x, y), fpga::kirschByte(cur.kirsch[d].at(x, y)));
      }
    for (int d = 0; d < kNumDirections; ++d) {
      const auto& want = prev.segments[d].segments;
      const auto& got = dec.segments[d].segments;
      ASSERT_EQ(got.size(), want.size() - rep.segments_dropped[d]) << path;
      for (size_t i = 0; i < got.size(); ++i) {
        EXPECT_EQ(got[i].x0, want[i].x0);
        EXPECT_EQ(got[i].y0, want[i].y0);
        EXPECT_EQ(got[i].x1, want[i].x1);
        EXPECT_EQ(got[i].y1, want[i].y1);
        EXPECT_EQ(got[i].theta_q13, theta11ToThetaQ13(thetaQ13ToTheta11(want[i].theta_q13)));
      }
    }
  }
}
