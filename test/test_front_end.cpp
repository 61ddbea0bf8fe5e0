// The front end (stages 1-5) as one model: sizes and encodings, bit-exact determinism, the
// previous-frame statistics lag, per-stage timing names, and that the core stays ROS-free.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <dirent.h>
#include <fstream>
#include <random>
#include <regex>
#include <string>
#include <vector>

#include "ravven_tag/front_end.h"
#include "ravven_tag/stage_names.h"
#include "support/simd_targets.h"

using namespace ravven_tag;

RAVVEN_TEST_EVERY_SIMD_TARGET();  // every test, once per compiled SIMD target

namespace {

std::vector<uint8_t> syntheticFrame(int w, int h, int channels, uint32_t seed) {
  std::mt19937 rng(seed);
  std::vector<uint8_t> img(static_cast<std::size_t>(w) * h * channels);
  // Dark squares on a bright, noisy background: edges in every direction.
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const bool dark = ((x / 24) + (y / 24)) % 3 == 0 && (x % 24) > 4 && (y % 24) > 4;
      const int v = (dark ? 40 : 200) + static_cast<int>(rng() % 9) - 4;
      for (int c = 0; c < channels; ++c) img[(static_cast<std::size_t>(y) * w + x) * channels + c] = static_cast<uint8_t>(v);
    }
  return img;
}

}  // namespace

TEST(FrontEnd, RejectsBadSizesWithoutCrashing) {
  FrontEnd fe;
  FrontEndFrame f;
  std::vector<uint8_t> buf(5000 * 5000);
  const int sizes[][2] = {{0, 0}, {1, 1}, {3, 3}, {7, 100}, {4000, 3000}, {2049, 8}};
  for (const auto& s : sizes) {
    const Status st = fe.process(ImageView<const uint8_t>(buf.data(), s[0], s[1], s[0]), PixelFormat::kMono8, &f);
    EXPECT_FALSE(st.ok()) << s[0] << "x" << s[1];
    EXPECT_FALSE(st.message.empty());
  }
  EXPECT_FALSE(fe.process(ImageView<const uint8_t>(nullptr, 64, 64, 64), PixelFormat::kMono8, &f).ok());
  // stride too short for the encoding
  EXPECT_FALSE(fe.process(ImageView<const uint8_t>(buf.data(), 64, 64, 64), PixelFormat::kRgb8, &f).ok());
  EXPECT_FALSE(fe.process(ImageView<const uint8_t>(buf.data(), 64, 64, 64), PixelFormat::kMono8, nullptr).ok());
}

TEST(FrontEnd, OddSizesAndEncodingsWork) {
  const int sizes[][2] = {{8, 8}, {9, 13}, {751, 479}, {752, 480}, {2048, 16}};
  for (const auto& s : sizes) {
    for (int channels : {1, 3}) {
      auto img = syntheticFrame(s[0], s[1], channels, 1);
      FrontEnd fe;
      FrontEndFrame f;
      const Status st = fe.process(ImageView<const uint8_t>(img.data(), s[0], s[1], s[0] * channels),
                                   channels == 1 ? PixelFormat::kMono8 : PixelFormat::kBgr8, &f);
      ASSERT_TRUE(st.ok()) << st.toString();
      EXPECT_EQ(f.gray.width(), s[0]);
      EXPECT_EQ(f.binary[3].height(), s[1]);
    }
  }
}

TEST(FrontEnd, BitExactAndDeterministic) {
  auto img = syntheticFrame(752, 480, 1, 2);
  FrontEnd a, b;
  FrontEndFrame fa, fb;
  ASSERT_TRUE(a.process(ImageView<const uint8_t>(img.data(), 752, 480, 752), PixelFormat::kMono8, &fa).ok());
  ASSERT_TRUE(b.process(ImageView<const uint8_t>(img.data(), 752, 480, 752), PixelFormat::kMono8, &fb).ok());
  // The same object again, reusing its buffers.
  ASSERT_TRUE(b.process(ImageView<const uint8_t>(img.data(), 752, 480, 752), PixelFormat::kMono8, &fb).ok());
  auto same = [](const auto& x, const auto& y) {
    return std::equal(x.data(), x.data() + x.width() * x.height(), y.data());
  };
  EXPECT_TRUE(same(fa.smoothed_q13, fb.smoothed_q13));
  EXPECT_TRUE(same(fa.theta_q13, fb.theta_q13));
  size_t total = 0;
  for (int d = 0; d < kNumDirections; ++d) {
    EXPECT_TRUE(same(fa.kirsch[d], fb.kirsch[d]));
    EXPECT_TRUE(same(fa.binary[d], fb.binary[d]));
    EXPECT_EQ(fa.segments[d].segments, fb.segments[d].segments);
    total += fa.segments[d].segments.size();
  }
  EXPECT_GT(total, 50u);  // the squares' edges do give segments
  ASSERT_EQ(fa.timings.size(), 5u);
  EXPECT_STREQ(fa.timings[0].stage, kStagePreprocess);
  EXPECT_STREQ(fa.timings[1].stage, kStageGradient);
  EXPECT_STREQ(fa.timings[2].stage, kStageKirsch);
  EXPECT_STREQ(fa.timings[3].stage, kStageBinarize);
  EXPECT_STREQ(fa.timings[4].stage, kStageSegmenter);
}

// Row bands on several threads (FrontEndOptions::threads) give the same planes, statistics and
// segments as one thread, on sizes that do not divide evenly, down to the smallest frame.
TEST(FrontEnd, ThreadsGiveTheSameOutput) {
  for (const auto& size : std::vector<std::pair<int, int>>{{752, 480}, {333, 97}, {8, 8}, {9, 13}}) {
    auto img = syntheticFrame(size.first, size.second, 1, 5);
    const ImageView<const uint8_t> view(img.data(), size.first, size.second, size.first);
    FrontEnd one;
    FrontEndFrame f1;
    ASSERT_TRUE(one.process(view, PixelFormat::kMono8, &f1).ok());
    for (int threads : {2, 3, 8}) {
      FrontEndOptions o;
      o.threads = threads;
      FrontEnd many(o);
      FrontEndFrame fn;
      ASSERT_TRUE(many.process(view, PixelFormat::kMono8, &fn).ok());
      auto same = [](const auto& x, const auto& y) {
        return std::equal(x.data(), x.data() + x.width() * x.height(), y.data());
      };
      const std::string at = std::to_string(size.first) + "x" + std::to_string(size.second) + ", " +
                             std::to_string(threads) + " threads";
      EXPECT_TRUE(same(f1.smoothed_q13, fn.smoothed_q13)) << at;
      EXPECT_TRUE(same(f1.magnitude_q13, fn.magnitude_q13)) << at;
      EXPECT_TRUE(same(f1.theta_q13, fn.theta_q13)) << at;
      for (int d = 0; d < kNumDirections; ++d) {
        EXPECT_TRUE(same(f1.kirsch[d], fn.kirsch[d])) << at;
        EXPECT_TRUE(same(f1.binary[d], fn.binary[d])) << at;
        EXPECT_EQ(f1.segments[d].segments, fn.segments[d].segments) << at;
        EXPECT_EQ(f1.statistics.direction[d].mean_q4, fn.statistics.direction[d].mean_q4) << at;
        EXPECT_EQ(f1.statistics.direction[d].sigma_q4, fn.statistics.direction[d].sigma_q4) << at;
      }
    }
  }
  FrontEndOptions bad;
  bad.threads = 0;
  FrontEnd none(bad);
  FrontEndFrame f;
  auto img = syntheticFrame(64, 64, 1, 1);
  EXPECT_FALSE(none.process(ImageView<const uint8_t>(img.data(), 64, 64, 64), PixelFormat::kMono8, &f).ok());
}

// keep_kirsch = false (kirschSums, then kirschBinarize on rows computed as needed) gives the
// statistics, binary planes and segments of the kept-planes path bit for bit: the defaults
// (polarity split, orientation gate, shadow compensation), symmetric masks, all three off, a
// narrower gate with a lower shadow floor in the previous-frame mode (two frames), odd sizes and
// several thread counts; the planes stay empty.
TEST(FrontEnd, StreamedKirschRowsGiveTheKeptPlanesOutput) {
  for (const auto& size : std::vector<std::pair<int, int>>{{752, 480}, {333, 97}, {8, 8}, {9, 13}}) {
    for (int variant = 0; variant < 4; ++variant) {
      FrontEndOptions kept;
      kept.kirsch.symmetric = variant == 1 || variant == 3;
      if (variant == 2) {  // no polarity split, no orientation gate, no shadow compensation
        kept.binarize.split_polarity = false;
        kept.binarize.orientation_gate_q13 = 0;
        kept.binarize.shadow_floor_q8 = 256;
      }
      if (variant == 3) {
        kept.binarize.orientation_gate_q13 = kQ13HalfPi / 3;
        kept.binarize.shadow_floor_q8 = 96;
        kept.binarize.statistics_mode = StatisticsMode::kPreviousFrame;
      }
      for (int threads : {1, 2, 3}) {
        kept.threads = threads;
        FrontEndOptions streamed = kept;
        streamed.keep_kirsch = false;
        FrontEnd a(kept), b(streamed);
        for (uint32_t seed : {3u, 4u}) {  // two frames: the previous-frame mode uses the first's statistics
          auto img = syntheticFrame(size.first, size.second, 1, seed);
          const ImageView<const uint8_t> view(img.data(), size.first, size.second, size.first);
          FrontEndFrame fa, fb;
          ASSERT_TRUE(a.process(view, PixelFormat::kMono8, &fa).ok());
          ASSERT_TRUE(b.process(view, PixelFormat::kMono8, &fb).ok());
          const std::string at = std::to_string(size.first) + "x" + std::to_string(size.second) + ", variant " +
                                 std::to_string(variant) + ", " + std::to_string(threads) + " threads, seed " +
                                 std::to_string(seed);
          for (int d = 0; d < kNumDirections; ++d) {
            EXPECT_EQ(fb.kirsch[d].width(), 0) << at;
            EXPECT_TRUE(std::equal(fa.binary[d].data(), fa.binary[d].data() + fa.binary[d].width() * fa.binary[d].height(),
                                   fb.binary[d].data()))
                << at << ", direction " << d;
            EXPECT_EQ(fa.segments[d].segments, fb.segments[d].segments) << at;
            EXPECT_EQ(fa.statistics.direction[d].mean_q4, fb.statistics.direction[d].mean_q4) << at;
            EXPECT_EQ(fa.statistics.direction[d].sigma_q4, fb.statistics.direction[d].sigma_q4) << at;
            EXPECT_EQ(fa.thresholds_from.direction[d].sigma_q4, fb.thresholds_from.direction[d].sigma_q4) << at;
          }
        }
      }
    }
  }
}

TEST(FrontEnd, PreviousFrameStatisticsLagOneFrame) {
  FrontEndOptions o;
  o.binarize.statistics_mode = StatisticsMode::kPreviousFrame;
  FrontEnd fe(o);
  auto bright = syntheticFrame(64, 48, 1, 3);
  std::vector<uint8_t> flat(64 * 48, 128);
  FrontEndFrame f;
  ASSERT_TRUE(fe.process(ImageView<const uint8_t>(bright.data(), 64, 48, 64), PixelFormat::kMono8, &f).ok());
  EXPECT_FALSE(f.thresholds_from.valid);  // first frame after reset: no statistics yet
  for (int d = 0; d < kNumDirections; ++d) EXPECT_TRUE(f.segments[d].segments.empty());
  const FrameStatistics first = f.statistics;
  ASSERT_TRUE(fe.process(ImageView<const uint8_t>(flat.data(), 64, 48, 64), PixelFormat::kMono8, &f).ok());
  ASSERT_TRUE(f.thresholds_from.valid);
  EXPECT_EQ(f.thresholds_from.direction[0].mean_q4, first.direction[0].mean_q4);
  // The shadow compensation's tiles lag with the statistics (the hardware keeps one byte per tile).
  EXPECT_EQ(f.thresholds_from.tile_white, first.tile_white);
  EXPECT_EQ(f.thresholds_from.gray_max, first.gray_max);
  EXPECT_EQ(f.statistics.gray_max, 128);
  EXPECT_EQ(f.statistics.tile_white, std::vector<uint8_t>(4 * 3, 128));
  EXPECT_EQ(f.statistics.direction[0].mean_q4, 0u);  // flat frame
  fe.reset();
  ASSERT_TRUE(fe.process(ImageView<const uint8_t>(bright.data(), 64, 48, 64), PixelFormat::kMono8, &f).ok());
  EXPECT_FALSE(f.thresholds_from.valid);
}

// The shadow compensation (BinarizeOptions::shadow_floor_q8): the same squares lit on the left
// and in a shadow that passes 35% of the light on the right. With the frame's thresholds the
// shadowed edges are mostly lost; with the compensation they come back, and the lit half, whose
// tiles hold the frame's whites, is thresholded exactly as before.
TEST(FrontEnd, ShadowCompensationKeepsShadowedEdges) {
  const int w = 192, h = 96;
  const auto lit = syntheticFrame(w, h, 1, 21);
  std::vector<uint8_t> img(lit);
  for (int y = 0; y < h; ++y)
    for (int x = w / 2; x < w; ++x) img[static_cast<std::size_t>(y) * w + x] = static_cast<uint8_t>(lit[static_cast<std::size_t>(y) * w + x] * 35 / 100);
  const ImageView<const uint8_t> view(img.data(), w, h, w);
  FrontEndOptions on, off;
  off.binarize.shadow_floor_q8 = 256;
  ASSERT_EQ(on.binarize.shadow_floor_q8, 128);  // the default is on
  on.segmenter.min_pixels = off.segmenter.min_pixels = 1;  // count the shadowed edges' every blob
  // The threshold cap (default 0.24) also keeps some shadowed edges: off here, to see the
  // compensation alone.
  on.binarize.threshold_cap_q8 = off.binarize.threshold_cap_q8 = 0;
  FrontEnd fe_on(on), fe_off(off);
  FrontEndFrame f_on, f_off;
  ASSERT_TRUE(fe_on.process(view, PixelFormat::kMono8, &f_on).ok());
  ASSERT_TRUE(fe_off.process(view, PixelFormat::kMono8, &f_off).ok());
  auto count = [&](const FrontEndFrame& f, int x0, int x1) {
    long n = 0;
    for (int d = 0; d < kNumDirections; ++d)
      for (int y = 0; y < h; ++y)
        for (int x = x0; x < x1; ++x) n += f.binary[d].cview().at(x, y) != 0;
    return n;
  };
  for (int d = 0; d < kNumDirections; ++d)
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w / 2 - 16; ++x) ASSERT_EQ(f_on.binary[d].cview().at(x, y), f_off.binary[d].cview().at(x, y));
  const long lit_edges = count(f_on, 8, w / 2 - 8);
  const long shadow_on = count(f_on, w / 2 + 8, w - 8), shadow_off = count(f_off, w / 2 + 8, w - 8);
  std::printf("[shadow] set pixels: lit half %ld; shadowed half %ld with the compensation, %ld without\n", lit_edges,
              shadow_on, shadow_off);
  EXPECT_LT(shadow_off, lit_edges / 4);
  EXPECT_GT(shadow_on, lit_edges / 2);
  for (int d = 0; d < kNumDirections; ++d) EXPECT_GT(f_on.segments[d].segments.size(), f_off.segments[d].segments.size());
}

// docs/design.md "ROS layer": the core (include/ravven_tag, src) never includes a ROS header.
TEST(FrontEnd, CoreIncludesNoRosHeader) {
  const std::regex ros_include("#\\s*include\\s*[<\"](ros/|sensor_msgs/|std_msgs/|cv_bridge/|nodelet/|tf2_ros/|tf2/|image_transport/|dynamic_reconfigure/|pluginlib/|rosbag/)");
  int files = 0;
  std::vector<std::string> dirs = {std::string(RAVVEN_SOURCE_DIR) + "/include/ravven_tag",
                                   std::string(RAVVEN_SOURCE_DIR) + "/src"};
  while (!dirs.empty()) {
    const std::string dir = dirs.back();
    dirs.pop_back();
    DIR* d = opendir(dir.c_str());
    ASSERT_NE(d, nullptr) << dir;
    while (dirent* e = readdir(d)) {
      const std::string name = e->d_name;
      if (name == "." || name == "..") continue;
      const std::string path = dir + "/" + name;
      if (e->d_type == DT_DIR) {
        dirs.push_back(path);
        continue;
      }
      std::ifstream in(path);
      std::string line;
      int n = 0;
      while (std::getline(in, line)) {
        ++n;
        EXPECT_FALSE(std::regex_search(line, ros_include)) << path << ":" << n << ": " << line;
      }
      ++files;
    }
    closedir(d);
  }
  EXPECT_GT(files, 10);
}
