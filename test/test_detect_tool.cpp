// The `detect` tool end to end: its output format and pixel convention, the pose columns,
// --json, --annotate, and one-line errors with the right exit codes on bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <unistd.h>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/detect_tool.h"
#include "ravven_tag/sim/scene.h"
#include "support/grid_image.h"

using namespace ravven_tag;
namespace fs = std::filesystem;

namespace {

struct ToolRun {
  int code;
  std::string out, err;
};

ToolRun runTool(std::vector<std::string> args) {
  args.insert(args.begin(), "detect");
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  std::ostringstream out, err;
  const int code = tools::runDetectTool(static_cast<int>(argv.size()), argv.data(), out, err);
  return {code, out.str(), err.str()};
}

std::vector<std::string> lines(const std::string& s) {
  std::vector<std::string> v;
  std::istringstream in(s);
  std::string l;
  while (std::getline(in, l)) v.push_back(l);
  return v;
}

class DetectToolTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("ravven_detect_tool_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
    ASSERT_TRUE(sim::renderScene(sim::defaultDemoScene(), &scene_).ok());
    scene_path_ = (dir_ / "scene.png").string();
    ASSERT_TRUE(cv::imwrite(scene_path_, scene_.image));
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
  sim::RenderedScene scene_;
  std::string scene_path_;
};

}  // namespace

TEST_F(DetectToolTest, PlainOutputUsesAprilTagPixelConvention) {
  for (const char* backend : {"ravven", "apriltag3"}) {
    const ToolRun r = runTool({"--backend", backend, scene_path_});
    ASSERT_EQ(r.code, 0) << r.err;
    const auto ls = lines(r.out);
    ASSERT_EQ(ls.size(), scene_.truth.size() + 1) << r.out;
    EXPECT_EQ(ls.back().rfind("# frames 1 detections 6 mean_ms ", 0), 0u) << ls.back();
    for (std::size_t i = 0; i + 1 < ls.size(); ++i) {
      std::istringstream in(ls[i]);
      std::string file;
      int id, hamming;
      double margin, c[8];
      ASSERT_TRUE(in >> file >> id >> hamming >> margin);
      for (double& v : c) ASSERT_TRUE(in >> v);
      EXPECT_EQ(file, scene_path_);
      const sim::TagGroundTruth* t = nullptr;
      for (const auto& g : scene_.truth)
        if (g.id == id) t = &g;
      ASSERT_NE(t, nullptr) << "unexpected id " << id;
      for (int k = 0; k < 4; ++k) {
        // AprilTag 3's convention: the ground truth (OpenCV's) plus half a pixel.
        EXPECT_NEAR(c[2 * k], t->corners[k].x + 0.5, 1.0) << backend << " id " << id;
        EXPECT_NEAR(c[2 * k + 1], t->corners[k].y + 0.5, 1.0) << backend << " id " << id;
      }
    }
  }
}

TEST_F(DetectToolTest, PoseColumnsJsonAndAnnotation) {
  const ToolRun r = runTool({"--camera", "600,600,376,240", "--tag-size", "0.16", scene_path_});
  ASSERT_EQ(r.code, 0) << r.err;
  const auto ls = lines(r.out);
  ASSERT_GT(ls.size(), 1u);
  std::istringstream in(ls[0]);
  std::vector<double> v;
  std::string file;
  in >> file;
  double x;
  while (in >> x) v.push_back(x);
  ASSERT_EQ(v.size(), 3u + 8u + 7u);  // id hamming margin, 8 corners, t and q
  const double qn = std::sqrt(v[14] * v[14] + v[15] * v[15] + v[16] * v[16] + v[17] * v[17]);
  EXPECT_NEAR(qn, 1.0, 1e-5);
  EXPECT_GT(v[13], 0.3);  // tz in front of the camera

  const std::string ann = (dir_ / "ann").string();
  const ToolRun j = runTool({"--json", "--annotate", ann, scene_path_});
  ASSERT_EQ(j.code, 0) << j.err;
  const auto jl = lines(j.out);
  ASSERT_EQ(jl.size(), 7u);
  for (const auto& l : jl) EXPECT_TRUE(l.front() == '{' && l.back() == '}') << l;
  EXPECT_NE(jl[0].find("\"corners\":[["), std::string::npos);
  EXPECT_NE(jl.back().find("\"frames\":1"), std::string::npos);
  const cv::Mat pic = cv::imread(ann + "/scene_detections.png");
  EXPECT_EQ(pic.cols, 752);
  EXPECT_EQ(pic.rows, 480);
}

TEST_F(DetectToolTest, BadInputGivesOneLineAndNonZeroExit) {
  const std::string missing = (dir_ / "missing.png").string();
  const std::string text = (dir_ / "notes.txt").string();
  std::ofstream(text) << "not an image\n";
  const std::string tiny = (dir_ / "tiny.png").string();
  ASSERT_TRUE(cv::imwrite(tiny, cv::Mat(3, 3, CV_8U, cv::Scalar(0))));
  for (const std::string& bad : {missing, text, tiny}) {
    const ToolRun r = runTool({bad});
    EXPECT_EQ(r.code, 1) << bad;
    const auto el = lines(r.err);
    ASSERT_EQ(el.size(), 1u) << r.err;
    EXPECT_EQ(el[0].rfind("detect: " + bad + ": ", 0), 0u) << el[0];
  }
  // A bad file does not stop the others.
  const ToolRun mixed = runTool({missing, scene_path_});
  EXPECT_EQ(mixed.code, 1);
  EXPECT_EQ(lines(mixed.out).size(), 7u);
  // Usage errors: exit 2, one line.
  for (const auto& args : std::vector<std::vector<std::string>>{
           {"--camera", "600,600", scene_path_},
           {"--tag-size", "-1", scene_path_},
           {"--family", "tag99h99", scene_path_},
           {"--backend", "opencv", scene_path_},
           {"--max-hamming", "9", scene_path_},
           {"--decimate", "9", scene_path_},
           {"--decimate", "x", scene_path_},
           {"--frobnicate", scene_path_},
           {}}) {
    const ToolRun r = runTool(args);
    EXPECT_EQ(r.code, 2) << (args.empty() ? "(no args)" : args[0]);
    EXPECT_FALSE(r.err.empty());
  }
}

// A photo beyond the front end's 2048 x 2048 (the scene upscaled x3, 2256 x 1440) is detected by
// both backends: ravven decimates it by 2 and reports corners at the photo's own resolution
// (the x3 of the scene's, within 1.5 px); --decimate 2 applies at any size.
TEST_F(DetectToolTest, LargePhotosAreDetected) {
  cv::Mat big;
  cv::resize(scene_.image, big, cv::Size(), 3, 3, cv::INTER_CUBIC);
  const std::string path = (dir_ / "big.png").string();
  ASSERT_TRUE(cv::imwrite(path, big));
  // id -> the 8 corner coordinates of a run's plain output (the last line is the summary).
  auto corners = [](const std::string& out) {
    std::map<int, std::vector<double>> m;
    const auto ls = lines(out);
    for (std::size_t i = 0; i + 1 < ls.size(); ++i) {
      std::istringstream in(ls[i]);
      std::string file;
      int id = 0;
      double hamming = 0, margin = 0;
      in >> file >> id >> hamming >> margin;
      std::vector<double> v(8);
      for (double& x : v) in >> x;
      m[id] = v;
    }
    return m;
  };
  const ToolRun small = runTool({scene_path_});
  ASSERT_EQ(small.code, 0) << small.err;
  const auto expected = corners(small.out);
  ASSERT_EQ(expected.size(), scene_.truth.size());
  for (const std::vector<std::string>& extra : {std::vector<std::string>{}, {"--decimate", "2"}, {"--backend", "apriltag3"}}) {
    std::vector<std::string> args = extra;
    args.push_back(path);
    const ToolRun r = runTool(args);
    ASSERT_EQ(r.code, 0) << r.err;
    const auto got = corners(r.out);
    ASSERT_EQ(got.size(), expected.size()) << r.out;
    for (const auto& [id, v] : expected) {
      ASSERT_EQ(got.count(id), 1u) << "tag " << id;
      // AprilTag 3's convention: continuous coordinates, so x3 exactly.
      for (int k = 0; k < 8; ++k) EXPECT_NEAR(got.at(id)[k], 3 * v[k], 1.5) << "tag " << id << " " << r.out;
    }
  }
}

// A frame that fills a capacity says so on stderr (a note, exit 0): here max_quads on a grid of
// dark lines, and no note on the demo scene.
TEST_F(DetectToolTest, CapacityReachedGivesANote) {
  const cv::Mat grid = test::drawGrid(12, 18, 3, true);
  const std::string path = (dir_ / "grid.png").string();
  ASSERT_TRUE(cv::imwrite(path, grid));
  const ToolRun busy = runTool({"--max-quads", "16", path});
  EXPECT_EQ(busy.code, 0) << busy.err;
  EXPECT_NE(busy.err.find("quads beyond max_quads dropped"), std::string::npos) << busy.err;
  const ToolRun plain = runTool({scene_path_});
  EXPECT_EQ(plain.code, 0);
  EXPECT_EQ(plain.err.find("note:"), std::string::npos) << plain.err;
  EXPECT_NE(runTool({"--max-quads", "-1", scene_path_}).code, 0);
}
