// Tests of the `stages` tool (src/tools/common/stages_tool.h) through runStagesTool on temporary
// files: every picture is written and decodes at the frame size, and every bad input gives one
// error line naming the file and a non-zero exit, never a crash.
#include <gtest/gtest.h>

#include <cstdlib>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/stage_pictures.h"
#include "common/stages_tool.h"
#include "ravven_tag/sim/scene.h"
#include "ravven_tag/stage_names.h"

namespace ravven_tag {
namespace tools {
namespace {

namespace fs = std::filesystem;

struct ToolResult {
  int rc = 0;
  std::string out;
  std::string err;
};

ToolResult runTool(const std::vector<std::string>& args) {
  std::vector<std::string> storage = {"stages"};
  storage.insert(storage.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& s : storage) argv.push_back(&s[0]);
  argv.push_back(nullptr);
  std::ostringstream out, err;
  ToolResult r;
  r.rc = runStagesTool(static_cast<int>(storage.size()), argv.data(), out, err);
  r.out = out.str();
  r.err = err.str();
  return r;
}

int lineCount(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

class StagesToolTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() /
           ("ravven_stages_" + std::to_string(::getpid()) + "_" + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    out_ = (dir_ / "out").string();
  }
  void TearDown() override { fs::remove_all(dir_); }

  // A small synthetic scene (two tags) as a PNG; returns its path.
  std::string writeScene(const std::string& name, cv::Mat* image = nullptr) {
    sim::SceneSpec spec = sim::defaultDemoScene();
    spec.camera.width = 320;
    spec.camera.height = 240;
    spec.camera.cx = 160;
    spec.camera.cy = 120;
    spec.camera.fx = spec.camera.fy = 300;
    spec.tags.resize(2);
    spec.tags[0].tvec = cv::Vec3d(-0.2, 0.0, 1.0);
    spec.tags[1].tvec = cv::Vec3d(0.25, 0.05, 1.2);
    sim::RenderedScene scene;
    EXPECT_TRUE(sim::renderScene(spec, &scene).ok());
    const std::string path = (dir_ / name).string();
    EXPECT_TRUE(cv::imwrite(path, scene.image));
    if (image != nullptr) *image = scene.image;
    return path;
  }

  std::string writeBytes(const std::string& name, const std::string& bytes) {
    const std::string path = (dir_ / name).string();
    std::ofstream f(path, std::ios::binary);
    f << bytes;
    return path;
  }

  std::string writeImage(const std::string& name, const cv::Mat& m) {
    const std::string path = (dir_ / name).string();
    EXPECT_TRUE(cv::imwrite(path, m));
    return path;
  }

  void expectAllPictures(const std::string& stem, int width, int height) {
    for (const std::string& name : stagePictureNames()) {
      const fs::path p = fs::path(out_) / stem / (name + ".png");
      ASSERT_TRUE(fs::exists(p)) << p;
      const cv::Mat m = cv::imread(p.string(), cv::IMREAD_UNCHANGED);
      ASSERT_FALSE(m.empty()) << p;
      EXPECT_EQ(m.cols, width) << p;
      EXPECT_EQ(m.rows, height) << p;
      EXPECT_EQ(m.channels(), 3) << p;
    }
  }

  // A bad input: non-zero exit, exactly one line on err, "stages: <file>: <reason>".
  void expectOneLineError(const ToolResult& r, const std::string& file,
                          const std::string& reason_part = "") {
    EXPECT_NE(r.rc, 0);
    EXPECT_EQ(lineCount(r.err), 1) << r.err;
    EXPECT_EQ(r.err.rfind("stages: " + file + ": ", 0), 0u) << r.err;
    if (!reason_part.empty()) {
      EXPECT_NE(r.err.find(reason_part), std::string::npos) << r.err;
    }
  }

  fs::path dir_;
  std::string out_;
};

TEST_F(StagesToolTest, RenderedSceneWritesEveryPictureAndTheTimingTable) {
  const std::string img = writeScene("scene.png");
  const ToolResult r = runTool({img, "--out", out_});
  EXPECT_EQ(r.rc, 0) << r.err;
  EXPECT_TRUE(r.err.empty()) << r.err;
  expectAllPictures("scene", 320, 240);
  EXPECT_EQ(stagePictureNames().size(), 18u);
  for (const char* stage : {kStagePreprocess, kStageGradient, kStageKirsch, kStageBinarize,
                            kStageSegmenter}) {
    EXPECT_NE(r.out.find(stage), std::string::npos) << stage << "\n" << r.out;
  }
  EXPECT_NE(r.out.find("total"), std::string::npos);
  EXPECT_NE(r.out.find("segments"), std::string::npos);
  EXPECT_NE(r.out.find("overflow"), std::string::npos);
  EXPECT_NE(r.out.find("sigma"), std::string::npos);
}

TEST_F(StagesToolTest, OptionsRepeatAndQuiet) {
  const std::string img = writeScene("scene.png");
  ToolResult r = runTool({img, "--out", out_, "--repeat", "3", "--stats", "previous",
                          "--gray-mode", "bt601", "--k-lo", "2.5", "--k-hi=6", "--t-mag", "0.05"});
  EXPECT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("mean ms"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("min ms"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("3 runs"), std::string::npos) << r.out;
  r = runTool({img, "--out", out_, "--quiet"});
  EXPECT_EQ(r.rc, 0) << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
  r = runTool({"--help"});
  EXPECT_EQ(r.rc, 0);
  EXPECT_NE(r.out.find("usage"), std::string::npos);
}

TEST_F(StagesToolTest, ColourSixteenBitAndAlphaInputsAreConverted) {
  cv::Mat gray;
  writeScene("scene.png", &gray);
  cv::Mat bgr, bgra, g16;
  cv::cvtColor(gray, bgr, cv::COLOR_GRAY2BGR);
  cv::cvtColor(gray, bgra, cv::COLOR_GRAY2BGRA);
  gray.convertTo(g16, CV_16U, 257.0);
  const std::string a = writeImage("colour.png", bgr);
  const std::string b = writeImage("alpha.png", bgra);
  const std::string c = writeImage("deep.png", g16);
  const ToolResult r = runTool({a, b, c, "--out", out_});
  EXPECT_EQ(r.rc, 0) << r.err;
  expectAllPictures("colour", 320, 240);
  expectAllPictures("alpha", 320, 240);
  expectAllPictures("deep", 320, 240);
  EXPECT_NE(r.out.find("bgr8"), std::string::npos);
  EXPECT_NE(r.out.find("16-bit"), std::string::npos);
}

TEST_F(StagesToolTest, MissingFile) {
  const std::string f = (dir_ / "no_such.png").string();
  expectOneLineError(runTool({f, "--out", out_}), f, "No such file");
}

TEST_F(StagesToolTest, TextFileIsNotAnImage) {
  const std::string f = writeBytes("notes.png", "this is not an image\n");
  expectOneLineError(runTool({f, "--out", out_}), f, "cannot decode");
}

TEST_F(StagesToolTest, ZeroByteFile) {
  const std::string f = writeBytes("empty.png", "");
  expectOneLineError(runTool({f, "--out", out_}), f, "empty");
}

TEST_F(StagesToolTest, TruncatedPng) {
  cv::Mat gray;
  writeScene("scene.png", &gray);
  std::vector<uchar> png;
  ASSERT_TRUE(cv::imencode(".png", gray, png));
  const std::string f =
      writeBytes("truncated.png", std::string(png.begin(), png.begin() + png.size() / 3));
  expectOneLineError(runTool({f, "--out", out_}), f, "cannot decode");
}

TEST_F(StagesToolTest, DirectoryIsNotAnImage) {
  fs::create_directories(dir_ / "folder.png");
  const std::string f = (dir_ / "folder.png").string();
  expectOneLineError(runTool({f, "--out", out_}), f, "directory");
}

TEST_F(StagesToolTest, TooSmallImagesReportTheCoreMessage) {
  for (int side : {1, 3, 7}) {
    const std::string f =
        writeImage("small" + std::to_string(side) + ".png", cv::Mat(side, side, CV_8UC1, cv::Scalar(9)));
    expectOneLineError(runTool({f, "--out", out_}), f, "too small");
  }
  const std::string f = writeImage("thin.png", cv::Mat(3, 200, CV_8UC1, cv::Scalar(9)));
  expectOneLineError(runTool({f, "--out", out_}), f, "too small");
}

TEST_F(StagesToolTest, HugeImageIsTooLarge) {
  const std::string f = writeImage("huge.png", cv::Mat(3000, 4000, CV_8UC1, cv::Scalar(100)));
  expectOneLineError(runTool({f, "--out", out_}), f, "too large");
}

TEST_F(StagesToolTest, ContinuesAfterABadImage) {
  const std::string bad = writeBytes("bad.png", "nope");
  const std::string good = writeScene("good.png");
  const ToolResult r = runTool({bad, good, "--out", out_});
  expectOneLineError(r, bad);
  expectAllPictures("good", 320, 240);
  EXPECT_NE(r.out.find(good), std::string::npos);
}

TEST_F(StagesToolTest, UnwritableOutputFolder) {
  // A folder below a regular file cannot be created, even by root.
  const std::string blocker = writeBytes("file", "x");
  const std::string out = blocker + "/sub";
  const std::string img = writeScene("scene.png");
  expectOneLineError(runTool({img, "--out", out}), out, "cannot create");
}

// --faithful gives the thesis's planes: more segments than ours on the same image (the
// hypotenuse blobs), and the options reach the front end.
TEST_F(StagesToolTest, FaithfulPlanesAndGateOptions) {
  const std::string img = writeScene("scene.png");
  auto total = [](const std::string& out) {
    const auto seg = out.find("segments ");
    const auto at = seg == std::string::npos ? seg : out.find("total ", seg);
    return at == std::string::npos ? -1 : std::atoi(out.c_str() + at + 6);
  };
  const ToolResult ours = runTool({img, "--out", out_});
  const ToolResult faithful = runTool({img, "--out", out_, "--faithful"});
  const ToolResult gate = runTool({img, "--out", out_, "--gate", "45", "--no-polarity"});
  ASSERT_EQ(ours.rc, 0) << ours.err;
  ASSERT_EQ(faithful.rc, 0) << faithful.err;
  ASSERT_EQ(gate.rc, 0) << gate.err;
  EXPECT_GT(total(ours.out), 0) << ours.out;
  EXPECT_GT(total(faithful.out), total(ours.out)) << faithful.out;
  for (const char* bad : {"-1", "91", "x"}) {
    const ToolResult r = runTool({img, "--out", out_, "--gate", bad});
    EXPECT_EQ(r.rc, 2) << bad;
    EXPECT_EQ(lineCount(r.err), 1) << r.err;
  }
}

TEST_F(StagesToolTest, UsageErrors) {
  const std::string img = writeScene("scene.png");
  ToolResult r = runTool({img, "--out", out_, "--frobnicate"});
  EXPECT_EQ(r.rc, 2);
  EXPECT_EQ(lineCount(r.err), 1) << r.err;
  EXPECT_NE(r.err.find("--frobnicate"), std::string::npos) << r.err;
  r = runTool({"--out", out_});
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.err.find("usage"), std::string::npos) << r.err;
  r = runTool({});
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.err.find("usage"), std::string::npos) << r.err;
  r = runTool({img});
  EXPECT_EQ(r.rc, 2);
  EXPECT_EQ(lineCount(r.err), 1) << r.err;
  for (const std::vector<std::string>& bad :
       {std::vector<std::string>{img, "--out"}, {img, "--out", out_, "--repeat", "0"},
        {img, "--out", out_, "--repeat", "x"}, {img, "--out", out_, "--k-lo", "-1"},
        {img, "--out", out_, "--t-mag", "2"}, {img, "--out", out_, "--gray-mode", "hsv"},
        {img, "--out", out_, "--stats", "next"}, {img, "--out", out_, "--quiet=1"}}) {
    r = runTool(bad);
    EXPECT_EQ(r.rc, 2) << bad.back();
    EXPECT_EQ(lineCount(r.err), 1) << r.err;
    EXPECT_EQ(r.err.rfind("stages: ", 0), 0u) << r.err;
  }
}

TEST_F(StagesToolTest, DemoWritesSceneGroundTruthAndPictures) {
  const ToolResult r = runTool({"--demo", "--out", out_});
  EXPECT_EQ(r.rc, 0) << r.err;
  EXPECT_TRUE(r.err.empty()) << r.err;
  expectAllPictures("demo_scene", 752, 480);
  const cv::Mat input = cv::imread((fs::path(out_) / "demo_scene" / "input.png").string(),
                                   cv::IMREAD_UNCHANGED);
  ASSERT_FALSE(input.empty());
  EXPECT_EQ(input.cols, 752);
  EXPECT_EQ(input.rows, 480);
  EXPECT_EQ(input.channels(), 1);
  std::ifstream gt(fs::path(out_) / "demo_scene" / "ground_truth.txt");
  ASSERT_TRUE(gt.good());
  std::string line;
  int tags = 0;
  while (std::getline(gt, line)) tags += !line.empty() && line[0] != '#';
  EXPECT_EQ(tags, 6);
  EXPECT_NE(r.out.find("demo_scene"), std::string::npos);
}

TEST(StagePictures, EmptyFrameGivesNoPictures) {
  FrontEndFrame frame;
  EXPECT_TRUE(makeStagePictures(frame).empty());
}

}  // namespace
}  // namespace tools
}  // namespace ravven_tag
