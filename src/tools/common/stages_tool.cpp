// The `stages` tool (see stages_tool.h): argument parsing, robust image loading, the front-end
// run with per-stage timing, the stage pictures and the text report.
#include "common/stages_tool.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <set>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/core/utils/logger.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "ravven_tag/front_end.h"
#include "ravven_tag/sim/scene.h"
#include "common/image_io.h"
#include "common/stage_pictures.h"

namespace ravven_tag {
namespace tools {
namespace {

namespace fs = std::filesystem;

constexpr const char* kTool = "stages";
constexpr int kMaxRepeat = 100000;
constexpr const char* kDemoStem = "demo_scene";

struct Args {
  std::vector<std::string> images;
  std::string out_dir;
  bool demo = false;
  bool quiet = false;
  bool help = false;
  int repeat = 1;
  FrontEndOptions options;
};

void printUsage(std::ostream& os) {
  os << "usage: stages IMAGE... --out DIR [options]\n"
        "       stages --demo --out DIR [options]\n"
        "Runs the front end (preprocess, gradient, kirsch, binarize, segmenter) on each image and\n"
        "writes DIR/<image stem>/<picture>.png for every stage output, then prints per-stage\n"
        "timings, segment and overflow counts and the Kirsch statistics.\n"
        "options:\n"
        "  --out DIR                 output folder (created if missing)\n"
        "  --demo                    also run on the built-in synthetic scene (DIR/demo_scene/,\n"
        "                            with input.png and ground_truth.txt)\n"
        "  --gray-mode shift-add|bt601   colour to gray (default shift-add, the FPGA's)\n"
        "  --stats current|previous  thresholds from this frame's Kirsch statistics (default) or\n"
        "                            the previous frame's (hardware; primed with one extra run)\n"
        "  --k-lo F                  low threshold, sigmas above the mean (default 3)\n"
        "  --k-hi F                  high threshold, sigmas above the mean (default 7)\n"
        "  --t-mag F                 gradient magnitude gate of the low threshold, 0..1.414\n"
        "                            (default 0.08)\n"
        "  --gate DEG                keep a pixel in a plane only within DEG of the plane's axis\n"
        "                            (default 30; 0 = off)\n"
        "  --shadow-floor F          shadow compensation: the low threshold of a tile darker than\n"
        "                            the frame's whites falls with its light, to F at most\n"
        "                            (default 0.5; 1 = off, the frame's thresholds everywhere)\n"
        "  --symmetric-kirsch        each Kirsch plane the larger of its mask and the opposite one\n"
        "                            (default: the thesis's one-sided |N|, |NW|, |W|, |SW|)\n"
        "  --contrast-floor F        contrast compensation: the magnitude gate falls with the\n"
        "                            frame's gray range, to F x t-mag at most (default 0.25; 1 = off)\n"
        "  --no-polarity             0/1 planes instead of one value per edge polarity\n"
        "  --faithful                the thesis's planes: --gate 0 --no-polarity --shadow-floor 1\n"
        "                            --contrast-floor 1\n"
        "  --repeat N                run each image N times, report mean and min (default 1)\n"
        "  --quiet                   print nothing but errors\n"
        "  -h, --help                this text\n"
        "Exit status: 0 all images done, 1 some failed, 2 usage error.\n";
}

bool parseDouble(const std::string& s, double* v) {
  if (s.empty()) return false;
  char* end = nullptr;
  errno = 0;
  const double d = std::strtod(s.c_str(), &end);
  if (errno != 0 || end != s.c_str() + s.size() || !std::isfinite(d)) return false;
  *v = d;
  return true;
}

bool parseInt(const std::string& s, int* v) {
  if (s.empty()) return false;
  char* end = nullptr;
  errno = 0;
  const long l = std::strtol(s.c_str(), &end, 10);
  if (errno != 0 || end != s.c_str() + s.size() || l < std::numeric_limits<int>::min() ||
      l > std::numeric_limits<int>::max()) {
    return false;
  }
  *v = static_cast<int>(l);
  return true;
}

// Fills `args`; on a usage error sets `error` to the one-line reason and returns false.
bool parseArgs(int argc, char** argv, Args* args, std::string* error) {
  std::vector<std::string> a(argv + 1, argv + argc);
  bool options_done = false;
  for (size_t i = 0; i < a.size(); ++i) {
    std::string opt = a[i];
    if (options_done || opt.empty() || opt[0] != '-' || opt == "-") {
      args->images.push_back(opt);
      continue;
    }
    if (opt == "--") {
      options_done = true;
      continue;
    }
    std::string value;
    bool has_inline_value = false;
    const size_t eq = opt.find('=');
    if (opt.rfind("--", 0) == 0 && eq != std::string::npos) {
      value = opt.substr(eq + 1);
      opt = opt.substr(0, eq);
      has_inline_value = true;
    }
    auto takeValue = [&](std::string* out) {
      if (has_inline_value) {
        *out = value;
        return true;
      }
      if (i + 1 >= a.size()) {
        *error = opt + " needs a value";
        return false;
      }
      *out = a[++i];
      return true;
    };
    auto noValue = [&]() {
      if (has_inline_value) *error = opt + " takes no value";
      return !has_inline_value;
    };
    if (opt == "-h" || opt == "--help") {
      if (!noValue()) return false;
      args->help = true;
    } else if (opt == "--demo") {
      if (!noValue()) return false;
      args->demo = true;
    } else if (opt == "--quiet") {
      if (!noValue()) return false;
      args->quiet = true;
    } else if (opt == "--out") {
      if (!takeValue(&args->out_dir)) return false;
      if (args->out_dir.empty()) {
        *error = "--out needs a non-empty folder";
        return false;
      }
    } else if (opt == "--gray-mode") {
      std::string v;
      if (!takeValue(&v)) return false;
      if (v == "shift-add") {
        args->options.preprocess.gray_mode = GrayMode::kShiftAdd;
      } else if (v == "bt601") {
        args->options.preprocess.gray_mode = GrayMode::kBt601;
      } else {
        *error = "--gray-mode must be shift-add or bt601, not '" + v + "'";
        return false;
      }
    } else if (opt == "--stats") {
      std::string v;
      if (!takeValue(&v)) return false;
      if (v == "current") {
        args->options.binarize.statistics_mode = StatisticsMode::kCurrentFrame;
      } else if (v == "previous") {
        args->options.binarize.statistics_mode = StatisticsMode::kPreviousFrame;
      } else {
        *error = "--stats must be current or previous, not '" + v + "'";
        return false;
      }
    } else if (opt == "--k-lo" || opt == "--k-hi") {
      std::string v;
      double d = 0.0;
      if (!takeValue(&v)) return false;
      if (!parseDouble(v, &d) || d < 0.0 || d > 65535.0 / 256.0) {
        *error = opt + " must be a number in 0..255.99, not '" + v + "'";
        return false;
      }
      const uint16_t q8 = static_cast<uint16_t>(std::lround(d * 256.0));
      (opt == "--k-lo" ? args->options.binarize.k_lo_q8 : args->options.binarize.k_hi_q8) = q8;
    } else if (opt == "--t-mag") {
      std::string v;
      double d = 0.0;
      if (!takeValue(&v)) return false;
      if (!parseDouble(v, &d) || d < 0.0 || d > 11585.0 / kQ13One) {
        *error = "--t-mag must be a number in 0..1.414, not '" + v + "'";
        return false;
      }
      args->options.binarize.t_mag_q13 = static_cast<int16_t>(std::lround(d * kQ13One));
    } else if (opt == "--gate") {
      std::string v;
      double d = 0.0;
      if (!takeValue(&v)) return false;
      if (!parseDouble(v, &d) || d < 0.0 || d > 90.0) {
        *error = "--gate must be an angle in 0..90 degrees, not '" + v + "'";
        return false;
      }
      args->options.binarize.orientation_gate_q13 = static_cast<int16_t>(std::lround(d * M_PI / 180.0 * kQ13One));
    } else if (opt == "--shadow-floor" || opt == "--contrast-floor") {
      // A compensation's floor, 1/256 .. 1 (1 = off), into its Q8 option.
      std::string v;
      double d = 0.0;
      if (!takeValue(&v)) return false;
      if (!parseDouble(v, &d) || d < 1.0 / 256 || d > 1.0) {
        *error = opt + " must be a number in 0.004..1 (1 = off), not '" + v + "'";
        return false;
      }
      (opt == "--shadow-floor" ? args->options.binarize.shadow_floor_q8 : args->options.binarize.contrast_floor_q8) =
          static_cast<uint16_t>(std::lround(d * 256));
    } else if (opt == "--symmetric-kirsch") {
      args->options.kirsch.symmetric = true;
    } else if (opt == "--no-polarity") {
      args->options.binarize.split_polarity = false;
    } else if (opt == "--faithful") {
      // The thesis's planes: no orientation gate, no polarity split, the frame's thresholds and
      // gate everywhere, one-sided Kirsch masks.
      args->options.binarize.orientation_gate_q13 = 0;
      args->options.binarize.split_polarity = false;
      args->options.binarize.shadow_floor_q8 = 256;
      args->options.binarize.contrast_floor_q8 = 256;
      args->options.kirsch.symmetric = false;
    } else if (opt == "--repeat") {
      std::string v;
      int n = 0;
      if (!takeValue(&v)) return false;
      if (!parseInt(v, &n) || n < 1 || n > kMaxRepeat) {
        *error = "--repeat must be an integer in 1.." + std::to_string(kMaxRepeat) + ", not '" +
                 v + "'";
        return false;
      }
      args->repeat = n;
    } else {
      *error = "unknown option '" + opt + "' (try --help)";
      return false;
    }
  }
  return true;
}

const char* formatName(PixelFormat f) {
  switch (f) {
    case PixelFormat::kMono8: return "mono8";
    case PixelFormat::kRgb8: return "rgb8";
    case PixelFormat::kBgr8: return "bgr8";
  }
  return "?";
}

const char* const kDirNames[kNumDirections] = {"N", "NW", "W", "SW"};

void printReport(std::ostream& out, const std::string& label, const InputImage& img,
                 const Args& args, const fs::path& dir, size_t n_pictures,
                 const std::vector<std::string>& stage_names,
                 const std::vector<std::vector<double>>& stage_ms,
                 const std::vector<double>& total_ms, const FrontEndFrame& frame) {
  char line[512];
  const bool previous = args.options.binarize.statistics_mode == StatisticsMode::kPreviousFrame;
  std::snprintf(line, sizeof(line), "%s: %dx%d %s%s%s, statistics %s, %d run%s -> %s (%zu pictures)\n",
                label.c_str(), img.pixels.cols, img.pixels.rows, formatName(img.format),
                img.note.empty() ? "" : " (", img.note.empty() ? "" : (img.note + ")").c_str(),
                previous ? "previous frame (primed with one run)" : "current frame", args.repeat,
                args.repeat == 1 ? "" : "s", dir.string().c_str(), n_pictures);
  out << line;

  auto mean = [](const std::vector<double>& v) {
    double s = 0.0;
    for (double x : v) s += x;
    return v.empty() ? 0.0 : s / v.size();
  };
  auto minOf = [](const std::vector<double>& v) {
    return v.empty() ? 0.0 : *std::min_element(v.begin(), v.end());
  };
  const double total_mean = mean(total_ms);
  const bool many = args.repeat > 1;
  if (many) {
    std::snprintf(line, sizeof(line), "  %-12s %10s %10s %8s\n", "stage", "mean ms", "min ms", "% total");
  } else {
    std::snprintf(line, sizeof(line), "  %-12s %10s %8s\n", "stage", "ms", "% total");
  }
  out << line;
  for (size_t s = 0; s < stage_names.size(); ++s) {
    const double m = mean(stage_ms[s]);
    const double pct = total_mean > 0.0 ? 100.0 * m / total_mean : 0.0;
    if (many) {
      std::snprintf(line, sizeof(line), "  %-12s %10.3f %10.3f %8.1f\n", stage_names[s].c_str(), m,
                    minOf(stage_ms[s]), pct);
    } else {
      std::snprintf(line, sizeof(line), "  %-12s %10.3f %8.1f\n", stage_names[s].c_str(), m, pct);
    }
    out << line;
  }
  if (many) {
    std::snprintf(line, sizeof(line), "  %-12s %10.3f %10.3f %8.1f\n", "total", total_mean,
                  minOf(total_ms), 100.0);
  } else {
    std::snprintf(line, sizeof(line), "  %-12s %10.3f %8.1f\n", "total", total_mean, 100.0);
  }
  out << line;

  size_t total_segments = 0;
  std::string seg = "  segments   ", dropped = "  dropped px ", overflow = "  overflow   ";
  for (int d = 0; d < kNumDirections; ++d) {
    const SegmentList& l = frame.segments[d];
    total_segments += l.segments.size();
    std::snprintf(line, sizeof(line), " %2s %6zu", kDirNames[d], l.segments.size());
    seg += line;
    std::snprintf(line, sizeof(line), " %2s %6u", kDirNames[d], l.dropped_pixels);
    dropped += line;
    std::snprintf(line, sizeof(line), " %2s %6u", kDirNames[d], l.segment_overflow);
    overflow += line;
  }
  out << seg << "   total " << total_segments << "\n" << dropped << "\n" << overflow << "\n";

  out << "  statistics (Kirsch units, this frame):\n";
  for (int d = 0; d < kNumDirections; ++d) {
    const DirectionStatistics& s = frame.statistics.direction[d];
    std::snprintf(line, sizeof(line), "    %-2s mean %8.2f  sigma %8.2f", kDirNames[d],
                  s.mean_q4 / 16.0, s.sigma_q4 / 16.0);
    out << line;
    if (frame.thresholds_from.valid) {
      const DirectionStatistics& t = frame.thresholds_from.direction[d];
      std::snprintf(line, sizeof(line), "   thresholds lo %8.2f  hi %8.2f",
                    thresholdQ4(t, args.options.binarize.k_lo_q8) / 16.0,
                    thresholdQ4(t, args.options.binarize.k_hi_q8) / 16.0);
      out << line;
    } else {
      out << "   thresholds: none (no statistics)";
    }
    out << "\n";
  }
  if (frame.thresholds_from.valid) {
    const uint32_t c = contrastScaleQ8(frame.thresholds_from, args.options.binarize.contrast_floor_q8);
    std::snprintf(line, sizeof(line), "  gray %u .. %u: magnitude gate %.4f (t-mag x %.3f, contrast compensation)\n",
                  frame.thresholds_from.gray_min, frame.thresholds_from.gray_max,
                  args.options.binarize.t_mag_q13 * c / 256.0 / kQ13One, c / 256.0);
    out << line;
  }
}

// Runs the front end on one image and writes its pictures. On failure sets `reason`.
bool processImage(const std::string& label, const InputImage& img, const Args& args,
                  const fs::path& dir, std::ostream& out, std::string* reason) {
  FrontEnd front_end(args.options);
  FrontEndFrame frame;
  const ImageView<const uint8_t> view(img.pixels.ptr<uint8_t>(), img.pixels.cols, img.pixels.rows,
                                      static_cast<std::ptrdiff_t>(img.pixels.step));
  if (args.options.binarize.statistics_mode == StatisticsMode::kPreviousFrame) {
    // A static camera: the previous frame is this image again.
    const Status st = front_end.process(view, img.format, &frame);
    if (!st.ok()) {
      *reason = st.toString();
      return false;
    }
  }
  std::vector<std::string> stage_names;
  std::vector<std::vector<double>> stage_ms;
  std::vector<double> total_ms;
  for (int r = 0; r < args.repeat; ++r) {
    const Status st = front_end.process(view, img.format, &frame);
    if (!st.ok()) {
      *reason = st.toString();
      return false;
    }
    if (r == 0) {
      for (const StageTiming& t : frame.timings) stage_names.emplace_back(t.stage ? t.stage : "?");
      stage_ms.resize(stage_names.size());
    }
    for (size_t s = 0; s < frame.timings.size() && s < stage_ms.size(); ++s) {
      stage_ms[s].push_back(frame.timings[s].ms);
    }
    total_ms.push_back(frame.totalMs());
  }

  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir, ec)) {
    *reason = "cannot create output folder " + dir.string() + ": " +
              (ec ? ec.message() : std::string("not a folder"));
    return false;
  }
  StagePictureOptions picture_options;
  picture_options.shadow_floor_q8 = args.options.binarize.shadow_floor_q8;
  const std::vector<StagePicture> pictures = makeStagePictures(frame, picture_options);
  for (const StagePicture& p : pictures) {
    const fs::path file = dir / (p.name + ".png");
    if (!cv::imwrite(file.string(), p.bgr)) {
      *reason = "cannot write " + file.string();
      return false;
    }
  }
  if (!args.quiet) {
    printReport(out, label, img, args, dir, pictures.size(), stage_names, stage_ms, total_ms,
                frame);
  }
  return true;
}

// DIR/<stem>, made unique within one run (a second x.png from another folder gets x_2).
fs::path outputDirFor(const fs::path& out_dir, const std::string& path, std::set<std::string>* used) {
  std::string stem = fs::path(path).stem().string();
  if (stem.empty()) stem = "image";
  std::string name = stem;
  for (int k = 2; used->count(name); ++k) name = stem + "_" + std::to_string(k);
  used->insert(name);
  return out_dir / name;
}

bool runDemo(const Args& args, const fs::path& dir, std::ostream& out, std::string* reason) {
  const sim::SceneSpec spec = sim::defaultDemoScene();
  sim::RenderedScene scene;
  const Status st = sim::renderScene(spec, &scene);
  if (!st.ok()) {
    *reason = "cannot render the demo scene: " + st.toString();
    return false;
  }
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir, ec)) {
    *reason = "cannot create output folder " + dir.string() + ": " +
              (ec ? ec.message() : std::string("not a folder"));
    return false;
  }
  const fs::path input = dir / "input.png";
  if (!cv::imwrite(input.string(), scene.image)) {
    *reason = "cannot write " + input.string();
    return false;
  }
  const fs::path truth = dir / "ground_truth.txt";
  std::ofstream gt(truth);
  gt << sim::formatGroundTruth(spec, scene);
  gt.close();
  if (!gt) {
    *reason = "cannot write " + truth.string();
    return false;
  }
  InputImage img;
  img.pixels = scene.image;
  img.format = PixelFormat::kMono8;
  img.note = "synthetic, ground truth in ground_truth.txt";
  return processImage(kDemoStem, img, args, dir, out, reason);
}

int run(int argc, char** argv, std::ostream& out, std::ostream& err) {
  Args args;
  std::string error;
  if (!parseArgs(argc, argv, &args, &error)) {
    err << kTool << ": " << error << "\n";
    return 2;
  }
  if (args.help) {
    printUsage(out);
    return 0;
  }
  if (args.images.empty() && !args.demo) {
    printUsage(err);
    return 2;
  }
  if (args.out_dir.empty()) {
    err << kTool << ": --out DIR is required (try --help)\n";
    return 2;
  }
  const fs::path out_dir(args.out_dir);
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec || !fs::is_directory(out_dir, ec)) {
    err << kTool << ": " << args.out_dir << ": cannot create output folder: "
        << (ec ? ec.message() : std::string("not a folder")) << "\n";
    return 1;
  }
  if (::access(out_dir.c_str(), W_OK | X_OK) != 0) {
    err << kTool << ": " << args.out_dir << ": output folder not writable: " << std::strerror(errno)
        << "\n";
    return 1;
  }

  int failures = 0;
  std::set<std::string> used;
  // One input: `work` returns false with a reason, or throws; either way one line on `err`.
  auto guarded = [&](const std::string& label, const auto& work) {
    std::string reason;
    bool ok = false;
    try {
      ok = work(&reason);
    } catch (const cv::Exception& e) {
      reason = std::string("OpenCV error: ") + e.err;
    } catch (const std::exception& e) {
      reason = e.what();
    }
    if (!ok) {
      std::replace(reason.begin(), reason.end(), '\n', ' ');
      err << kTool << ": " << label << ": " << reason << "\n";
      ++failures;
    }
  };
  if (args.demo) {
    used.insert(kDemoStem);
    guarded(kDemoStem, [&](std::string* reason) {
      return runDemo(args, out_dir / kDemoStem, out, reason);
    });
  }
  for (const std::string& path : args.images) {
    guarded(path, [&](std::string* reason) {
      InputImage img;
      return loadImage(path, &img, reason) &&
             processImage(path, img, args, outputDirFor(out_dir, path, &used), out, reason);
    });
  }
  return failures == 0 ? 0 : 1;
}

}  // namespace

int runStagesTool(int argc, char** argv, std::ostream& out, std::ostream& err) {
  try {
    ScopedOpenCvLogLevel quiet_opencv(cv::utils::logging::LOG_LEVEL_SILENT);
    return run(argc, argv, out, err);
  } catch (const cv::Exception& e) {
    err << kTool << ": OpenCV error: " << e.err << "\n";
  } catch (const std::exception& e) {
    err << kTool << ": " << e.what() << "\n";
  }
  return 1;
}

}  // namespace tools
}  // namespace ravven_tag
