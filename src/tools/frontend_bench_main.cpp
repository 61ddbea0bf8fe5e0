// `rosrun ravven_tag frontend_bench [--frames N] [--stats current|previous] [--simd TARGET] [IMAGE]`
//
// Times stages 1-5 (the front end) per frame on the built-in 752x480 demo scene (or an image),
// as thesis Tables 5.19-5.22: mean, min and p99 per stage over N frames. Used by
// scripts/callgrind.sh for instruction counts (valgrind counts are repeatable, wall time is not).
// --simd TARGET runs the row kernels on that SIMD target (simd.h; the report names the one used).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <iostream>

#include "ravven_tag/front_end.h"
#include "ravven_tag/sim/scene.h"
#include "common/simd_option.h"

using namespace ravven_tag;

int main(int argc, char** argv) {
  if (!tools::takeSimdOption(&argc, argv, std::cout, std::cerr)) return 2;
  int frames = 200;
  std::string image_path;
  FrontEndOptions options;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--frames" && i + 1 < argc) {
      frames = std::atoi(argv[++i]);
    } else if (a == "--threads" && i + 1 < argc) {
      options.threads = std::atoi(argv[++i]);
    } else if (a == "--stats" && i + 1 < argc) {
      const std::string m = argv[++i];
      options.binarize.statistics_mode = m == "previous" ? StatisticsMode::kPreviousFrame : StatisticsMode::kCurrentFrame;
    } else if ((a == "--t-mag" || a == "--k-lo" || a == "--k-hi") && i + 1 < argc) {
      const double v = std::atof(argv[++i]);
      if (!(v >= 0 && v < 200)) {
        std::fprintf(stderr, "frontend_bench: %s out of range\n", a.c_str());
        return 2;
      }
      if (a == "--t-mag") options.binarize.t_mag_q13 = static_cast<int16_t>(std::lround(v * 8192));
      if (a == "--k-lo") options.binarize.k_lo_q8 = static_cast<uint16_t>(std::lround(v * 256));
      if (a == "--k-hi") options.binarize.k_hi_q8 = static_cast<uint16_t>(std::lround(v * 256));
    } else if (a == "-h" || a == "--help") {
      std::printf("usage: frontend_bench [--frames N] [--threads N] [--stats current|previous] [--t-mag F] [--k-lo F] [--k-hi F] [--simd TARGET] [IMAGE]\n");
      return 0;
    } else if (!a.empty() && a[0] == '-') {
      std::fprintf(stderr, "frontend_bench: unknown option %s\n", a.c_str());
      return 2;
    } else {
      image_path = a;
    }
  }
  if (frames < 1) {
    std::fprintf(stderr, "frontend_bench: --frames must be >= 1\n");
    return 2;
  }
  cv::Mat gray;
  if (image_path.empty()) {
    sim::RenderedScene scene;
    const Status st = sim::renderScene(sim::defaultDemoScene(), &scene);
    if (!st.ok()) {
      std::fprintf(stderr, "frontend_bench: demo scene: %s\n", st.toString().c_str());
      return 1;
    }
    gray = scene.image;
    image_path = "built-in demo scene";
  } else {
    try {
      gray = cv::imread(image_path, cv::IMREAD_GRAYSCALE);
    } catch (const cv::Exception& e) {
      gray.release();
    }
    if (gray.empty()) {
      std::fprintf(stderr, "frontend_bench: %s: cannot read as an image\n", image_path.c_str());
      return 1;
    }
  }
  FrontEnd fe(options);
  FrontEndFrame frame;
  std::vector<std::string> order;
  std::map<std::string, std::vector<double>> per_stage;
  std::vector<double> totals;
  for (int i = 0; i < frames; ++i) {
    const Status st = fe.process(ImageView<const uint8_t>(gray.data, gray.cols, gray.rows, gray.step),
                                 PixelFormat::kMono8, &frame);
    if (!st.ok()) {
      std::fprintf(stderr, "frontend_bench: %s: %s\n", image_path.c_str(), st.toString().c_str());
      return 1;
    }
    for (const auto& t : frame.timings) {
      if (per_stage.find(t.stage) == per_stage.end()) order.push_back(t.stage);
      per_stage[t.stage].push_back(t.ms);
    }
    totals.push_back(frame.totalMs());
  }
  auto row = [&](const char* name, std::vector<double> v) {
    std::sort(v.begin(), v.end());
    double mean = 0;
    for (double x : v) mean += x;
    mean /= v.size();
    const double p99 = v[std::min(v.size() - 1, static_cast<std::size_t>(0.99 * v.size()))];
    std::printf("%-12s %9.3f %9.3f %9.3f\n", name, mean, v.front(), p99);
    return mean;
  };
  std::printf("front end on %s, %dx%d, %d frames\n", image_path.c_str(), gray.cols, gray.rows, frames);
  std::printf("%-12s %9s %9s %9s\n", "stage", "mean ms", "min ms", "p99 ms");
  for (const auto& s : order) row(s.c_str(), per_stage[s]);
  const double mean_total = row("total", totals);
  std::size_t segs = 0, tiny = 0, long_segs = 0, fg = 0;
  for (const auto& l : frame.segments) {
    segs += l.segments.size();
    for (const auto& sg : l.segments) {
      const int len = std::abs(sg.x1 - sg.x0) + std::abs(sg.y1 - sg.y0);
      tiny += len < 4;
      long_segs += len >= 8;
    }
  }
  for (const auto& b : frame.binary)
    for (int i = 0; i < b.width() * b.height(); ++i) fg += b.data()[i] != 0;
  std::printf("segments per frame: %zu (%zu shorter than 4 px, %zu of 8 px or more); foreground %zu px in 4 planes\n",
              segs, tiny, long_segs, fg);
  std::printf("%.1f frames/s on one core\n", 1000.0 / mean_total);
  return 0;
}
