// The `bench` tool (see bench.h): the synthetic set with ground truth, the peer photos and the
// instruction counts, ravven against AprilTag 3 in one run, as text tables, a figure and JSON.
#include "common/bench.h"

#include <stdlib.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "ravven_tag/apriltag3_reference.h"
#include "ravven_tag/detector.h"
#include "ravven_tag/pose.h"
#include "ravven_tag/sim/dataset.h"
#include "ravven_tag/sim/scene.h"

namespace ravven_tag {
namespace tools {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr const char* kTool = "bench";
constexpr double kPi = 3.14159265358979323846;
constexpr int kDefaultFramesPerBin = 32;
constexpr int kDefaultDistractorsPerKind = 24;
constexpr int kQuickFramesPerBin = 5;
constexpr int kQuickDistractorsPerKind = 4;
constexpr int kCallgrindFrames = 5;
// The further sets of sim/dataset.h: frames per cell (full run / --quick).
constexpr int kDefaultClutterFramesPerBin = 2, kQuickClutterFramesPerBin = 1;
constexpr int kDefaultFamilyFramesPerBin = 1, kQuickFamilyFramesPerBin = 1;
constexpr int kDefaultSmallSteepFramesPerBin = 4, kQuickSmallSteepFramesPerBin = 1;
// The photos of the repository (test/data/*/*.jpg|png: AprilTag 3's regression photos). The ViSP
// photo is GPL-2 and not in the repository: it is added only from --visp DIR or RAVVEN_VISP_DIR.
#ifdef RAVVEN_TEST_DATA_DIR
constexpr const char* kDefaultPeerDir = RAVVEN_TEST_DATA_DIR;
#else
constexpr const char* kDefaultPeerDir = "test/data";
#endif
constexpr const char* kVispEnv = "RAVVEN_VISP_DIR";
// The test's population (test_synthetic_set): 0.3 .. 4 m, tilt below 60 degrees.
constexpr double kCoreMaxDistanceM = 4.0;
constexpr double kCoreMaxTiltDeg = 60.0;

double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

ImageView<const uint8_t> viewOf(const cv::Mat& m) {
  return ImageView<const uint8_t>(m.data, m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step));
}

std::string apriltagName(float decimate) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "apriltag3_dec%g", decimate);
  return buf;
}

// Human labels of the runs for the tables and the figure.
std::string displayName(const std::string& run) {
  if (run == "ravven") return "ravven";
  if (run.rfind("apriltag3_dec", 0) == 0) return "AprilTag 3 dec " + run.substr(13);
  return run;
}

// ---- matching ---------------------------------------------------------------------------------

// Worst corner distance with the detection's corners shifted by `shift` (det.p[(k + shift) % 4]
// against truth k).
double maxCornerError(const Detection& d, const sim::TagGroundTruth& t, int shift,
                      double* sq_sum) {
  double worst = 0, sq = 0;
  for (int k = 0; k < 4; ++k) {
    const Point2d& p = d.p[(k + shift) % 4];
    const double e2 = std::pow(p.x - t.corners[k].x, 2) + std::pow(p.y - t.corners[k].y, 2);
    worst = std::max(worst, std::sqrt(e2));
    sq += e2;
  }
  if (sq_sum != nullptr) *sq_sum = sq;
  return worst;
}

// The detection's centre near the tag: inside its corner box grown by a quarter of its size.
bool isNear(const Detection& d, const sim::TagGroundTruth& t) {
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  for (const cv::Point2d& c : t.corners) {
    x0 = std::min(x0, c.x), y0 = std::min(y0, c.y);
    x1 = std::max(x1, c.x), y1 = std::max(y1, c.y);
  }
  const double g = std::max(3.0, 0.25 * std::max(x1 - x0, y1 - y0));
  return d.c.x >= x0 - g && d.c.x <= x1 + g && d.c.y >= y0 - g && d.c.y <= y1 + g;
}

bool counted(const sim::DatasetFrame& f, const sim::TagGroundTruth& t) {
  return !f.distractor && t.fully_visible && !t.occluded;
}

double rotationErrorDeg(const std::array<double, 9>& r_est, const cv::Vec3d& rvec_true) {
  const std::array<double, 9> r_true =
      rodriguesToRotation({rvec_true[0], rvec_true[1], rvec_true[2]});
  double tr = 0;  // trace(R_est * R_true^T)
  for (int i = 0; i < 9; ++i) tr += r_est[i] * r_true[i];
  return std::acos(std::clamp((tr - 1.0) / 2.0, -1.0, 1.0)) * 180.0 / kPi;
}

// Scores one detector's detections on one frame. `poses` / `pose_ok` parallel to `dets`.
void scoreFrame(int frame_index, const sim::DatasetFrame& f, const sim::RenderedScene& scene,
                const std::vector<Detection>& dets, const std::vector<TagPose>& poses,
                const std::vector<bool>& pose_ok, DetectorRun* run) {
  std::vector<int> outcome_of(scene.truth.size(), -1);
  for (std::size_t k = 0; k < scene.truth.size(); ++k) {
    const sim::TagGroundTruth& t = scene.truth[k];
    if (!counted(f, t)) continue;
    TagOutcome o;
    o.frame = frame_index;
    o.tag = static_cast<int>(k);
    o.id = t.id;
    if (k < f.tags.size()) {
      o.distance_m = f.tags[k].distance_m;
      o.tilt_deg = f.tags[k].tilt_deg;
      o.distance_bin = f.tags[k].distance_bin;
      o.angle_bin = f.tags[k].angle_bin;
    }
    outcome_of[k] = static_cast<int>(run->tags.size());
    run->tags.push_back(o);
  }
  for (std::size_t i = 0; i < dets.size(); ++i) {
    const Detection& d = dets[i];
    FalsePositive fp;
    fp.frame = frame_index;
    fp.id = d.id;
    fp.centre = d.c;
    if (f.distractor) {
      fp.why = "distractor";
      run->false_positives.push_back(fp);
      continue;
    }
    bool handled = false;
    for (std::size_t k = 0; k < scene.truth.size() && !handled; ++k) {
      const sim::TagGroundTruth& t = scene.truth[k];
      if (t.id != d.id || t.family != d.family) continue;
      if (outcome_of[k] < 0) {
        if (isNear(d, t)) {
          ++run->excluded_detections;
          handled = true;
        }
        continue;
      }
      int best_shift = 0;
      double best = 1e300, best_sq = 0;
      for (int s = 0; s < 4; ++s) {
        double sq = 0;
        const double e = maxCornerError(d, t, s, &sq);
        if (e < best) best = e, best_sq = sq, best_shift = s;
      }
      TagOutcome& o = run->tags[outcome_of[k]];
      if (best <= kMatchTolerancePx) {
        if (o.found) {
          fp.why = "duplicate";
          run->false_positives.push_back(fp);
        } else {
          o.found = true;
          o.order_differs = best_shift != 0;
          o.max_corner_error_px = best;
          o.corner_sq_sum_px2 = best_sq;
          if (i < pose_ok.size() && pose_ok[i]) {
            const TagPose& p = poses[i];
            o.pose_ok = true;
            o.rotation_error_deg = rotationErrorDeg(p.R, t.rvec);
            const double dt =
                std::sqrt(std::pow(p.t[0] - t.tvec[0], 2) + std::pow(p.t[1] - t.tvec[1], 2) +
                          std::pow(p.t[2] - t.tvec[2], 2));
            o.translation_error_m = dt;
            o.translation_error_pct = 100.0 * dt / cv::norm(t.tvec);
          }
        }
        handled = true;
      } else if (isNear(d, t)) {
        ++run->mislocated;
        handled = true;
      }
    }
    if (!handled) {
      fp.why = "unmatched";
      run->false_positives.push_back(fp);
    }
  }
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const std::size_t i = static_cast<std::size_t>(std::ceil(p * v.size()));
  return v[std::min(v.size() - 1, i == 0 ? 0 : i - 1)];
}

double mean(const std::vector<double>& v) {
  if (v.empty()) return 0;
  double s = 0;
  for (double x : v) s += x;
  return s / v.size();
}

}  // namespace

Status runSyntheticBench(const BenchConfig& config, BenchResult* result) {
  if (result == nullptr) return Status::Error(StatusCode::kInvalidArgument, "bench: null result");
  *result = BenchResult();
  result->frames = sim::makeSyntheticSet(config.dataset);
  if (result->frames.empty())
    return Status::Error(StatusCode::kInvalidArgument, "bench: empty synthetic set");

  // Every detector looks for the frame's family (DatasetFrame::family): one of each per family,
  // created as the set first asks for it (before the frame is timed).
  struct FamilyDetectors {
    std::unique_ptr<Detector> ravven;
    std::vector<std::unique_ptr<AprilTag3Detector>> at3;  // per decimate
  };
  std::map<std::string, FamilyDetectors> by_family;
  auto detectorsFor = [&](const std::string& family, FamilyDetectors** out) {
    FamilyDetectors& d = by_family[family];
    *out = &d;
    if (d.ravven || !d.at3.empty()) return Status::Ok();
    if (config.run_ravven) {
      DetectorOptions o = config.ravven_options;
      o.default_tag_size_m = config.dataset.tag_size_m;
      o.families = {family};
      const Status st = Detector::create(o, &d.ravven);
      if (!st.ok()) return st;
    }
    for (float dec : config.apriltag3_decimates) {
      AprilTag3Options o;
      o.families = {family};
      o.quad_decimate = dec;
      o.nthreads = 1;
      o.refine_edges = true;
      std::unique_ptr<AprilTag3Detector> a;
      const Status st = AprilTag3Detector::create(o, &a);
      if (!st.ok()) return st;
      d.at3.push_back(std::move(a));
    }
    return Status::Ok();
  };
  if (config.run_ravven) {
    DetectorRun r;
    r.name = "ravven";
    result->runs.push_back(r);
  }
  for (float dec : config.apriltag3_decimates) {
    DetectorRun r;
    r.name = apriltagName(dec);
    result->runs.push_back(r);
  }

  const int n = static_cast<int>(result->frames.size());
  const int step = std::max(1, n / 20);
  const auto start = Clock::now();
  PoseOptions pose_options;
  for (int i = 0; i < n; ++i) {
    const sim::DatasetFrame& f = result->frames[i];
    sim::RenderedScene scene;
    auto t0 = Clock::now();
    Status st = sim::renderFrame(f, &scene);
    if (!st.ok()) return Status::Error(st.code, "bench: render " + f.name + ": " + st.message);
    result->render_ms_sum += msSince(t0);
    if (f.distractor) {
      ++result->distractor_frames;
    } else {
      ++result->tag_frames;
      for (const auto& t : scene.truth) {
        if (counted(f, t)) {
          ++result->counted_tags;
        } else {
          ++result->excluded_tags;
        }
      }
    }
    const ImageView<const uint8_t> view = viewOf(scene.image);
    // The other families' frames come family by family: their detectors go when the next
    // family starts (AprilTag 3's tables of the big families take gigabytes each).
    if (i > 0 && result->frames[i - 1].family != f.family && result->frames[i - 1].family != "tag36h11")
      by_family.erase(result->frames[i - 1].family);
    FamilyDetectors* fd = nullptr;
    st = detectorsFor(f.family, &fd);
    if (!st.ok()) return Status::Error(st.code, "bench: detectors for " + f.family + ": " + st.message);
    Detector* ravven = fd->ravven.get();
    std::size_t r = 0;
    if (ravven) {
      DetectionResult res;
      t0 = Clock::now();
      st = ravven->detect(view, PixelFormat::kMono8, &f.intrinsics, &res);
      const double ms = msSince(t0);
      if (!st.ok()) return Status::Error(st.code, "bench: ravven on " + f.name + ": " + st.message);
      DetectorRun& run = result->runs[r++];
      run.frame_ms.push_back(ms);
      for (const StageTiming& s : res.timings) {
        auto it = std::find_if(run.stages.begin(), run.stages.end(),
                               [&](const StageTime& x) { return x.stage == s.stage; });
        if (it == run.stages.end()) {
          run.stages.push_back({s.stage, 0.0});
          it = run.stages.end() - 1;
        }
        it->ms_sum += s.ms;
      }
      std::vector<bool> ok(res.detections.size());
      for (std::size_t k = 0; k < ok.size(); ++k)
        ok[k] = k < res.pose_status.size() && res.pose_status[k].ok();
      scoreFrame(i, f, scene, res.detections, res.poses, ok, &run);
    }
    for (auto& d : fd->at3) {
      std::vector<Detection> dets;
      t0 = Clock::now();
      st = d->detect(view, &dets);
      const double ms = msSince(t0);
      if (!st.ok())
        return Status::Error(st.code, "bench: AprilTag 3 on " + f.name + ": " + st.message);
      DetectorRun& run = result->runs[r++];
      run.frame_ms.push_back(ms);
      // The same solver as ravven's pose stage, so only the corners differ.
      std::vector<TagPose> poses(dets.size());
      std::vector<bool> ok(dets.size());
      for (std::size_t k = 0; k < dets.size(); ++k) {
        ok[k] = estimateTagPose(dets[k], f.intrinsics, config.dataset.tag_size_m, pose_options,
                                &poses[k])
                    .ok();
      }
      scoreFrame(i, f, scene, dets, poses, ok, &run);
    }
    if (config.progress != nullptr && ((i + 1) % step == 0 || i + 1 == n)) {
      *config.progress << "[bench] " << (i + 1) << "/" << n << " frames (" << std::fixed
                       << std::setprecision(1) << msSince(start) / 1000.0 << " s)"
                       << std::defaultfloat << std::endl;
    }
  }
  return Status::Ok();
}

Summary summarize(const DetectorRun& run, const std::function<bool(const TagOutcome&)>& filter) {
  Summary s;
  double sq = 0;
  std::vector<double> rot, trans, pct;
  for (const TagOutcome& o : run.tags) {
    if (filter && !filter(o)) continue;
    ++s.counted;
    if (!o.found) continue;
    ++s.found;
    s.order_differs += o.order_differs ? 1 : 0;
    sq += o.corner_sq_sum_px2;
    if (o.pose_ok) {
      rot.push_back(o.rotation_error_deg);
      trans.push_back(o.translation_error_m);
      pct.push_back(o.translation_error_pct);
    }
  }
  s.recall = s.counted > 0 ? static_cast<double>(s.found) / s.counted : 0.0;
  s.corner_rms_px = s.found > 0 ? std::sqrt(sq / (4.0 * s.found)) : 0.0;
  s.poses = static_cast<int>(rot.size());
  s.rotation_mean_deg = mean(rot);
  s.rotation_median_deg = percentile(rot, 0.5);
  s.translation_mean_m = mean(trans);
  s.translation_median_m = percentile(trans, 0.5);
  s.translation_mean_pct = mean(pct);
  return s;
}

int distractorFalsePositives(const DetectorRun& run) {
  return static_cast<int>(
      std::count_if(run.false_positives.begin(), run.false_positives.end(),
                    [](const FalsePositive& f) { return f.why == "distractor"; }));
}

int tagFrameFalsePositives(const DetectorRun& run) {
  return static_cast<int>(run.false_positives.size()) - distractorFalsePositives(run);
}

namespace {

// ---- text report ------------------------------------------------------------------------------

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), f, v);
  return buf;
}

std::string ratioText(double a, double b) {
  return b > 0 ? fmt("%.2f", a / b) : std::string("n/a");
}

struct FrameTimes {
  double mean = 0, median = 0, p99 = 0, max = 0;
};

FrameTimes frameTimes(const DetectorRun& run) {
  FrameTimes t;
  t.mean = mean(run.frame_ms);
  t.median = percentile(run.frame_ms, 0.5);
  t.p99 = percentile(run.frame_ms, 0.99);
  t.max = run.frame_ms.empty() ? 0 : *std::max_element(run.frame_ms.begin(), run.frame_ms.end());
  return t;
}

double stageMeanMs(const DetectorRun& run, const std::string& stage) {
  for (const StageTime& s : run.stages) {
    if (s.stage == stage) return run.frame_ms.empty() ? 0 : s.ms_sum / run.frame_ms.size();
  }
  return 0;
}

double poseMeanMs(const DetectorRun& run) { return stageMeanMs(run, "pose"); }

const DetectorRun* findRun(const BenchResult& r, const std::string& name) {
  for (const DetectorRun& run : r.runs) {
    if (run.name == name) return &run;
  }
  return nullptr;
}

bool inCore(const TagOutcome& o) {
  return o.distance_m < kCoreMaxDistanceM && o.tilt_deg < kCoreMaxTiltDeg;
}

// The further sets (clutter classes, families, small and steep tags), one row each: recall,
// false positives and mean frame time of every detector on that set's frames.
void printPerSet(const BenchResult& r, std::ostream& out) {
  struct SetRow {
    std::string name;
    std::function<bool(const sim::DatasetFrame&)> in;
  };
  std::vector<SetRow> sets;
  auto mainSet = [](const sim::DatasetFrame& f) {
    return f.clutter == sim::Clutter::kNone && f.family == "tag36h11" && f.name.rfind("tags_", 0) == 0;
  };
  sets.push_back({"main set (tag36h11, no clutter)", mainSet});
  for (int c = 1; c <= sim::kNumClutters; ++c) {
    const sim::Clutter k = static_cast<sim::Clutter>(c);
    sets.push_back({std::string("clutter ") + sim::clutterName(k), [k](const sim::DatasetFrame& f) { return f.clutter == k; }});
  }
  for (const std::string& fam : TagFamily::knownNames()) {
    if (fam == "tag36h11") continue;
    sets.push_back({"family " + fam, [fam](const sim::DatasetFrame& f) { return !f.distractor && f.family == fam; }});
  }
  sets.push_back({"small tags (6-8 m, 12-16 px)", [](const sim::DatasetFrame& f) { return f.name.rfind("small_", 0) == 0; }});
  sets.push_back({"steep tags (75-85 deg)", [](const sim::DatasetFrame& f) { return f.name.rfind("steep_", 0) == 0; }});
  bool header = false;
  int compared = 0, sets_below = 0;
  for (const SetRow& set : sets) {
    std::vector<char> in(r.frames.size());
    int frames = 0;
    for (std::size_t i = 0; i < r.frames.size(); ++i) frames += (in[i] = set.in(r.frames[i])) ? 1 : 0;
    if (frames == 0 || (set.name.rfind("main", 0) == 0 && frames == r.tag_frames)) continue;
    if (!header) {
      out << "\nper set: recall (found/counted), false positives, mean ms per frame\n  " << std::left
          << std::setw(34) << "set" << std::right;
      for (const DetectorRun& run : r.runs) out << std::setw(30) << displayName(run.name);
      out << "\n";
      header = true;
    }
    out << "  " << std::left << std::setw(34) << (set.name + " (" + std::to_string(frames) + ")") << std::right;
    for (const DetectorRun& run : r.runs) {
      const Summary sm = summarize(run, [&](const TagOutcome& o) { return in[static_cast<std::size_t>(o.frame)] != 0; });
      int fps = 0;
      for (const FalsePositive& fp : run.false_positives) fps += in[static_cast<std::size_t>(fp.frame)] ? 1 : 0;
      double ms = 0;
      for (std::size_t i = 0; i < run.frame_ms.size() && i < in.size(); ++i) ms += in[i] ? run.frame_ms[i] : 0;
      out << std::setw(30)
          << (std::to_string(sm.found) + "/" + std::to_string(sm.counted) + " " + std::to_string(fps) + " fp " +
              fmt("%.2f", ms / frames) + " ms");
    }
    out << "\n";
    // The distance and tilt bins of this set where ravven finds fewer tags than the reference
    // (the second run: AprilTag 3 dec 1).
    const DetectorRun* rv = findRun(r, "ravven");
    if (rv == nullptr || r.runs.size() < 2 || r.runs[1].tags.size() != rv->tags.size()) continue;
    std::string below;
    auto compareBins = [&](int bins, const std::function<int(const TagOutcome&)>& bin_of,
                           const std::function<std::string(int)>& label) {
      for (int b = 0; b < bins; ++b) {
        auto sel = [&](const TagOutcome& o) { return in[static_cast<std::size_t>(o.frame)] != 0 && bin_of(o) == b; };
        const Summary a = summarize(*rv, sel), ref = summarize(r.runs[1], sel);
        if (a.found < ref.found)
          below += " " + label(b) + " " + std::to_string(a.found) + "/" + std::to_string(a.counted) + " vs " +
                   std::to_string(ref.found);
      }
    };
    compareBins(static_cast<int>(sim::distanceBinEdges().size()) - 1, [](const TagOutcome& o) { return o.distance_bin; },
                sim::distanceBinLabel);
    compareBins(static_cast<int>(sim::angleBinEdges().size()) - 1, [](const TagOutcome& o) { return o.angle_bin; },
                sim::angleBinLabel);
    ++compared;
    if (!below.empty()) {
      ++sets_below;
      out << "    bins below " << displayName(r.runs[1].name) << ":" << below << "\n";
    }
  }
  if (compared > 0)
    out << "  sets with a distance or tilt bin where ravven finds fewer tags than " << displayName(r.runs[1].name)
        << ": " << sets_below << " of " << compared << "\n";
}

void printSynthetic(const BenchConfig& cfg, const BenchResult& r, double wall_s,
                    std::ostream& out) {
  out << "== synthetic set: seed " << cfg.dataset.seed << ", " << cfg.dataset.frames_per_bin
      << " frames per (distance, angle) bin, " << cfg.dataset.distractors_per_kind
      << " per distractor kind: " << r.frames.size() << " frames of " << cfg.dataset.camera.width
      << "x" << cfg.dataset.camera.height << " (" << r.tag_frames << " with tags, "
      << r.distractor_frames << " distractors), " << r.counted_tags << " counted tags (+"
      << r.excluded_tags << " occluded or clipped, not counted), tag size "
      << cfg.dataset.tag_size_m << " m; " << fmt("%.1f", wall_s) << " s, rendering "
      << fmt("%.1f", r.render_ms_sum / 1000.0) << " s\n\n";

  const DetectorRun* rv = findRun(r, "ravven");
  out << "per-stage time, mean ms per 752x480 frame (cf. thesis Table 5.22)\n";
  if (rv != nullptr) {
    double total = 0;
    for (const StageTime& s : rv->stages) total += s.ms_sum;
    out << "  " << std::left << std::setw(26) << "stage" << std::right << std::setw(10) << "ms"
        << std::setw(9) << "share"
        << "\n";
    for (const StageTime& s : rv->stages) {
      const double m = s.ms_sum / rv->frame_ms.size();
      out << "  " << std::left << std::setw(26) << ("ravven " + s.stage) << std::right
          << std::setw(10) << fmt("%.3f", m) << std::setw(8)
          << fmt("%.1f", total > 0 ? 100.0 * s.ms_sum / total : 0) << "%\n";
    }
    out << "  " << std::left << std::setw(26) << "ravven sum of stages" << std::right
        << std::setw(10) << fmt("%.3f", total / rv->frame_ms.size()) << "\n";
  }
  for (const DetectorRun& run : r.runs) {
    if (run.name == "ravven") continue;
    out << "  " << std::left << std::setw(26) << (displayName(run.name) + " total") << std::right
        << std::setw(10) << fmt("%.3f", mean(run.frame_ms)) << "\n";
  }

  out << "\nframe time, ms (wall time of the detector call)\n";
  out << "  " << std::left << std::setw(22) << "detector" << std::right << std::setw(9) << "mean"
      << std::setw(9) << "median" << std::setw(9) << "p99" << std::setw(9) << "max"
      << "\n";
  for (const DetectorRun& run : r.runs) {
    const FrameTimes t = frameTimes(run);
    out << "  " << std::left << std::setw(22) << displayName(run.name) << std::right << std::setw(9)
        << fmt("%.2f", t.mean) << std::setw(9) << fmt("%.2f", t.median) << std::setw(9)
        << fmt("%.2f", t.p99) << std::setw(9) << fmt("%.2f", t.max) << "\n";
  }
  if (rv != nullptr) {
    const FrameTimes tr = frameTimes(*rv);
    for (const DetectorRun& run : r.runs) {
      if (run.name == "ravven") continue;
      const FrameTimes ta = frameTimes(run);
      out << "  ratio ravven / " << displayName(run.name) << ": mean "
          << ratioText(tr.mean, ta.mean) << ", p99 " << ratioText(tr.p99, ta.p99)
          << ", mean without ravven's pose stage " << ratioText(tr.mean - poseMeanMs(*rv), ta.mean)
          << "\n";
    }
  }

  auto binTable = [&](const char* title, int bins,
                      const std::function<int(const TagOutcome&)>& bin_of,
                      const std::function<std::string(int)>& label) {
    out << "\n"
        << title << " (found/counted = recall)\n  " << std::left << std::setw(12) << "bin"
        << std::right;
    for (const DetectorRun& run : r.runs) out << std::setw(24) << displayName(run.name);
    out << "\n";
    for (int b = 0; b < bins; ++b) {
      out << "  " << std::left << std::setw(12) << label(b) << std::right;
      for (const DetectorRun& run : r.runs) {
        const Summary s = summarize(run, [&](const TagOutcome& o) { return bin_of(o) == b; });
        out << std::setw(24)
            << (std::to_string(s.found) + "/" + std::to_string(s.counted) + " = " +
                fmt("%.3f", s.recall));
      }
      out << "\n";
    }
  };
  binTable(
      "recall per distance bin", static_cast<int>(sim::distanceBinEdges().size()) - 1,
      [](const TagOutcome& o) { return o.distance_bin; }, sim::distanceBinLabel);
  binTable(
      "recall per viewing-angle bin (out-of-plane tilt)",
      static_cast<int>(sim::angleBinEdges().size()) - 1,
      [](const TagOutcome& o) { return o.angle_bin; }, sim::angleBinLabel);

  printPerSet(r, out);

  out << "\noverall (corners within " << kMatchTolerancePx
      << " px; pose from the detector's corners with "
      << "estimateTagPose, true intrinsics and size)\n";
  const int w = 24;
  out << "  " << std::left << std::setw(34) << "" << std::right;
  for (const DetectorRun& run : r.runs) out << std::setw(w) << displayName(run.name);
  out << "\n";
  auto row = [&](const std::string& name,
                 const std::function<std::string(const DetectorRun&)>& cell) {
    out << "  " << std::left << std::setw(34) << name << std::right;
    for (const DetectorRun& run : r.runs) out << std::setw(w) << cell(run);
    out << "\n";
  };
  row("recall, all bins", [](const DetectorRun& run) {
    const Summary s = summarize(run);
    return std::to_string(s.found) + "/" + std::to_string(s.counted) + " = " +
           fmt("%.3f", s.recall);
  });
  row("recall, 0.3-4 m and tilt < 60 deg", [](const DetectorRun& run) {
    const Summary s = summarize(run, inCore);
    return std::to_string(s.found) + "/" + std::to_string(s.counted) + " = " +
           fmt("%.3f", s.recall);
  });
  row("false positives, distractor frames",
      [](const DetectorRun& run) { return std::to_string(distractorFalsePositives(run)); });
  row("false positives, tag frames",
      [](const DetectorRun& run) { return std::to_string(tagFrameFalsePositives(run)); });
  row("mislocated (right id, > 2 px)",
      [](const DetectorRun& run) { return std::to_string(run.mislocated); });
  row("corner order differs (found)",
      [](const DetectorRun& run) { return std::to_string(summarize(run).order_differs); });
  row("corner RMS, px (found)",
      [](const DetectorRun& run) { return fmt("%.3f", summarize(run).corner_rms_px); });
  row("rotation error mean/median, deg", [](const DetectorRun& run) {
    const Summary s = summarize(run);
    return fmt("%.2f", s.rotation_mean_deg) + " / " + fmt("%.2f", s.rotation_median_deg);
  });
  row("translation error mean/median, m", [](const DetectorRun& run) {
    const Summary s = summarize(run);
    return fmt("%.4f", s.translation_mean_m) + " / " + fmt("%.4f", s.translation_median_m);
  });
  row("translation error mean, % of dist", [](const DetectorRun& run) {
    return fmt("%.2f", summarize(run).translation_mean_pct) + " %";
  });

  for (const DetectorRun& run : r.runs) {
    if (run.false_positives.empty()) continue;
    out << "  false positives of " << displayName(run.name) << ":";
    const std::size_t shown = std::min<std::size_t>(run.false_positives.size(), 12);
    for (std::size_t i = 0; i < shown; ++i) {
      const FalsePositive& fp = run.false_positives[i];
      out << " " << r.frames[fp.frame].name << ":id" << fp.id << "@(" << fmt("%.0f", fp.centre.x)
          << "," << fmt("%.0f", fp.centre.y) << ")/" << fp.why;
    }
    if (shown < run.false_positives.size())
      out << " ... (" << run.false_positives.size() - shown << " more)";
    out << "\n";
  }
  // The tags the reference finds and ravven does not, nearest first: where to look next.
  if (rv != nullptr && r.runs.size() > 1 && r.runs[1].tags.size() == rv->tags.size()) {
    std::vector<std::size_t> missed;
    for (std::size_t k = 0; k < rv->tags.size(); ++k)
      if (!rv->tags[k].found && r.runs[1].tags[k].found) missed.push_back(k);
    std::sort(missed.begin(), missed.end(),
              [&](std::size_t a, std::size_t b) { return rv->tags[a].distance_m < rv->tags[b].distance_m; });
    if (!missed.empty()) {
      out << "  found by " << displayName(r.runs[1].name) << " only (" << missed.size() << "):";
      const std::size_t shown = std::min<std::size_t>(missed.size(), 12);
      for (std::size_t i = 0; i < shown; ++i) {
        const TagOutcome& t = rv->tags[missed[i]];
        out << " " << r.frames[t.frame].name << ":id" << t.id << "(" << fmt("%.2f", t.distance_m) << " m, "
            << fmt("%.0f", t.tilt_deg) << " deg)";
      }
      if (shown < missed.size()) out << " ... (" << missed.size() - shown << " more)";
      out << "\n";
    }
  }

  if (rv != nullptr) {
    for (const DetectorRun& run : r.runs) {
      if (run.name == "ravven") continue;
      const Summary a = summarize(*rv), b = summarize(run);
      out << "\nratios ravven / " << displayName(run.name) << ": time (mean) "
          << ratioText(mean(rv->frame_ms), mean(run.frame_ms)) << ", recall "
          << ratioText(a.recall, b.recall) << ", corner RMS "
          << ratioText(a.corner_rms_px, b.corner_rms_px);
    }
    out << "\n";
  }
}

// ---- peer photos ------------------------------------------------------------------------------

struct PeerDetector {
  std::string name;
  int detections = 0;
  std::map<int, int> ids;  // id -> count
  double ms = 0;
  // Against an expected file: expected tags matched within the tolerance, their worst and mean
  // corner error, and detections that match no expected tag.
  bool has_expected = false;
  int expected = 0, matched = 0, unmatched = 0;
  double max_error_px = 0, mean_error_px = 0;
};

struct PeerImage {
  std::string path;
  int width = 0, height = 0;
  std::vector<PeerDetector> detectors;
};

// apriltag-test's `id, (x0 y0), (x1 y1), (x2 y2), (x3 y3)`, converted to our pixel convention.
bool readExpected(const std::string& path, std::vector<sim::TagGroundTruth>* out) {
  std::ifstream in(path);
  if (!in) return false;
  std::string line;
  while (std::getline(in, line)) {
    sim::TagGroundTruth t;
    double v[8];
    if (std::sscanf(line.c_str(), "%d, (%lf %lf), (%lf %lf), (%lf %lf), (%lf %lf)", &t.id, &v[0],
                    &v[1], &v[2], &v[3], &v[4], &v[5], &v[6], &v[7]) != 9) {
      continue;
    }
    for (int k = 0; k < 4; ++k) t.corners[k] = cv::Point2d(v[2 * k] - 0.5, v[2 * k + 1] - 0.5);
    out->push_back(t);
  }
  return true;
}

// `scale`: the image is the photo scaled by it; tolerance and errors in the photo's own pixels.
void compareExpected(const std::vector<Detection>& dets,
                     const std::vector<sim::TagGroundTruth>& expected, PeerDetector* p, double scale = 1.0) {
  p->has_expected = true;
  p->expected = static_cast<int>(expected.size());
  std::vector<bool> used(dets.size(), false);
  double sum = 0;
  for (const sim::TagGroundTruth& t : expected) {
    int best = -1;
    double best_e = 1e300;
    for (std::size_t i = 0; i < dets.size(); ++i) {
      if (used[i] || dets[i].id != t.id) continue;
      const double e = maxCornerError(dets[i], t, 0, nullptr) / scale;
      if (e < best_e) best_e = e, best = static_cast<int>(i);
    }
    if (best >= 0 && best_e <= kMatchTolerancePx) {
      used[best] = true;
      ++p->matched;
      p->max_error_px = std::max(p->max_error_px, best_e);
      sum += best_e;
    }
  }
  p->mean_error_px = p->matched > 0 ? sum / p->matched : 0;
  p->unmatched = static_cast<int>(std::count(used.begin(), used.end(), false));
}

// The photo sections' detectors: ravven with `ravven_options`, AprilTag 3 at decimate 1 and 2;
// false (the reason on `err`) when one cannot be created.
bool createPhotoDetectors(const DetectorOptions& ravven_options, std::unique_ptr<Detector>* ravven,
                          std::vector<std::unique_ptr<AprilTag3Detector>>* at3, std::ostream& err) {
  Status st = Detector::create(ravven_options, ravven);
  at3->clear();
  for (float dec : {1.0f, 2.0f}) {
    if (!st.ok()) break;
    AprilTag3Options o;
    o.quad_decimate = dec;
    at3->emplace_back();
    st = AprilTag3Detector::create(o, &at3->back());
  }
  if (!st.ok()) err << kTool << ": " << st.toString() << "\n";
  return st.ok();
}

// The .jpg and .png files directly in `folder`, appended to `paths`.
void addPhotosOf(const fs::path& folder, std::vector<std::string>* paths) {
  std::error_code ec;
  for (const auto& f : fs::directory_iterator(folder, ec)) {
    std::string ext = f.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
    if (f.is_regular_file() && (ext == ".jpg" || ext == ".png")) paths->push_back(f.path().string());
  }
}

// The photos DIR/*/*.jpg|png, and VISP_DIR/*.jpg|png when `visp_dir` is not empty.
bool runPeer(const std::string& dir, const std::string& visp_dir, const DetectorOptions& ravven_options,
             std::vector<PeerImage>* images, std::ostream& out, std::ostream& err) {
  std::vector<std::string> paths;
  std::error_code ec;
  for (const auto& sub : fs::directory_iterator(dir, ec))
    if (sub.is_directory()) addPhotosOf(sub.path(), &paths);
  std::sort(paths.begin(), paths.end());
  std::vector<std::string> visp_paths;
  if (!visp_dir.empty()) addPhotosOf(visp_dir, &visp_paths);
  std::sort(visp_paths.begin(), visp_paths.end());
  paths.insert(paths.end(), visp_paths.begin(), visp_paths.end());
  out << "\n== peer photos in " << dir << (visp_dir.empty() ? "" : " and " + visp_dir) << ": "
      << paths.size() << " images (gray; ravven without intrinsics)\n";
  if (visp_dir.empty()) {
    out << "  the ViSP photo (GPL-2, not in the repository): skipped; --visp DIR or " << kVispEnv
        << "=DIR (the folder of its AprilTag.png) adds it\n";
  }
  if (paths.empty()) return true;

  std::unique_ptr<Detector> ravven;
  std::vector<std::unique_ptr<AprilTag3Detector>> at3;
  if (!createPhotoDetectors(ravven_options, &ravven, &at3, err)) return false;
  for (const std::string& path : paths) {
    cv::Mat gray;
    try {
      gray = cv::imread(path, cv::IMREAD_GRAYSCALE);
    } catch (const cv::Exception&) {
      gray.release();
    }
    const std::string rel =
        fs::path(path).parent_path().filename().string() + "/" + fs::path(path).filename().string();
    if (gray.empty()) {
      out << "  " << rel << ": cannot read, skipped\n";
      continue;
    }
    PeerImage img;
    img.path = rel;
    img.width = gray.cols, img.height = gray.rows;
    std::vector<sim::TagGroundTruth> expected;
    const std::string txt = fs::path(path).replace_extension(".txt").string();
    const bool has_expected =
        fs::path(path).parent_path().filename() == "apriltag-test" && readExpected(txt, &expected);
    for (int k = 0; k < 3; ++k) {
      PeerDetector p;
      std::vector<Detection> dets;
      Status st;
      const auto t0 = Clock::now();
      if (k == 0) {
        p.name = "ravven";
        DetectionResult res;
        st = ravven->detect(viewOf(gray), PixelFormat::kMono8, nullptr, &res);
        dets = res.detections;
      } else {
        p.name = apriltagName(static_cast<float>(k));
        st = at3[k - 1]->detect(viewOf(gray), &dets);
      }
      p.ms = msSince(t0);
      if (!st.ok()) {
        out << "  " << rel << ": " << displayName(p.name) << " failed: " << st.toString() << "\n";
        continue;
      }
      p.detections = static_cast<int>(dets.size());
      for (const Detection& d : dets) ++p.ids[d.id];
      if (has_expected) compareExpected(dets, expected, &p);
      img.detectors.push_back(p);
    }
    out << "  " << rel << " (" << img.width << "x" << img.height << ")";
    if (has_expected) out << ", expected " << expected.size() << " tags";
    out << "\n";
    for (const PeerDetector& p : img.detectors) {
      out << "    " << std::left << std::setw(18) << displayName(p.name) << std::right
          << std::setw(3) << p.detections << " detections, ids";
      if (p.ids.empty()) out << " -";
      for (const auto& kv : p.ids)
        out << " " << kv.first << (kv.second > 1 ? "x" + std::to_string(kv.second) : "");
      out << " (" << fmt("%.1f", p.ms) << " ms)";
      if (p.has_expected) {
        out << "; vs expected: " << p.matched << "/" << p.expected << " within "
            << kMatchTolerancePx << " px, max corner error " << fmt("%.3f", p.max_error_px)
            << " px, mean " << fmt("%.3f", p.mean_error_px) << " px, " << p.unmatched
            << " not in the expected file";
      }
      out << "\n";
    }
    images->push_back(img);
  }
  out << "  (apriltag-test's expected corners are AprilTag 3's own output with refine_edges off; "
         "both "
         "detectors here run with it on)\n";
  return true;
}

// ---- the regression photos transformed ---------------------------------------------------------
// AprilTag 3's regression photos (the ones with an expected file) as another camera or another
// day would give them: upscaled (more megapixels; x3 is beyond 2048x2048, so ravven decimates),
// under-exposed, hazy, blurred, noisy, compressed, rotated. The expected corners go through the
// same transform; each variant is one PeerImage summed over the photos (errors in the photos'
// own pixels). Deterministic (the noise is seeded).
struct PhotoVariant {
  const char* name;
  int scale;   // bicubic upscale
  int rotate;  // cv::RotateFlags, -1 none
  double gain, offset, blur_sigma, noise_sigma;
  int jpeg_quality;  // 0: none
};
constexpr PhotoVariant kPhotoVariants[] = {
    {"upscaled x2 (bicubic)", 2, -1, 1, 0, 0, 0, 0},
    {"upscaled x3 (ravven decimates by 2)", 3, -1, 1, 0, 0, 0, 0},
    {"under-exposed (gray x 0.3)", 1, -1, 0.3, 0, 0, 0, 0},
    {"haze (gray x 0.35 + 90)", 1, -1, 0.35, 90, 0, 0, 0},
    {"Gaussian blur 1.5 px", 1, -1, 1, 0, 1.5, 0, 0},
    {"sensor noise sigma 8", 1, -1, 1, 0, 0, 8, 0},
    {"JPEG quality 15", 1, -1, 1, 0, 0, 0, 15},
    {"rotated 90 degrees", 1, cv::ROTATE_90_CLOCKWISE, 1, 0, 0, 0, 0},
    {"rotated 180 degrees", 1, cv::ROTATE_180, 1, 0, 0, 0, 0},
    {"rotated 270 degrees", 1, cv::ROTATE_90_COUNTERCLOCKWISE, 1, 0, 0, 0, 0},
};

cv::Mat transformPhoto(const cv::Mat& photo, const PhotoVariant& v, std::vector<sim::TagGroundTruth>* expected) {
  cv::Mat g = photo.clone();
  if (v.scale > 1) cv::resize(photo, g, cv::Size(), v.scale, v.scale, cv::INTER_CUBIC);
  if (v.gain != 1 || v.offset != 0) g.convertTo(g, CV_8U, v.gain, v.offset);
  if (v.blur_sigma > 0) cv::GaussianBlur(g, g, cv::Size(0, 0), v.blur_sigma);
  if (v.noise_sigma > 0) {
    cv::Mat noise(g.size(), CV_32F), f;
    cv::RNG rng(5);
    rng.fill(noise, cv::RNG::NORMAL, 0, v.noise_sigma);
    g.convertTo(f, CV_32F);
    f += noise;
    f.convertTo(g, CV_8U);
  }
  if (v.jpeg_quality > 0) {
    std::vector<uchar> buf;
    cv::imencode(".jpg", g, buf, {cv::IMWRITE_JPEG_QUALITY, v.jpeg_quality});
    g = cv::imdecode(buf, cv::IMREAD_GRAYSCALE);
  }
  const int w = g.cols, h = g.rows;  // before the rotation
  if (v.rotate >= 0) cv::rotate(g, g, v.rotate);
  for (sim::TagGroundTruth& t : *expected)
    for (cv::Point2d& p : t.corners) {
      // Continuous coordinates scale by `scale`; ours put pixel centres at integers.
      p = {(p.x + 0.5) * v.scale - 0.5, (p.y + 0.5) * v.scale - 0.5};
      if (v.rotate == cv::ROTATE_90_CLOCKWISE) p = {h - 1 - p.y, p.x};
      if (v.rotate == cv::ROTATE_180) p = {w - 1 - p.x, h - 1 - p.y};
      if (v.rotate == cv::ROTATE_90_COUNTERCLOCKWISE) p = {p.y, w - 1 - p.x};
    }
  return g;
}

bool runPhotoVariants(const std::string& dir, const DetectorOptions& ravven_options, std::vector<PeerImage>* variants,
                      std::ostream& out, std::ostream& err) {
  const std::string folder = (fs::path(dir) / "apriltag-test").string();
  std::vector<std::pair<cv::Mat, std::vector<sim::TagGroundTruth>>> photos;
  std::error_code ec;
  std::vector<std::string> paths;
  for (const auto& f : fs::directory_iterator(folder, ec))
    if (f.path().extension() == ".jpg") paths.push_back(f.path().string());
  std::sort(paths.begin(), paths.end());
  for (const std::string& path : paths) {
    std::vector<sim::TagGroundTruth> expected;
    cv::Mat g = cv::imread(path, cv::IMREAD_GRAYSCALE);
    if (!g.empty() && readExpected(fs::path(path).replace_extension(".txt").string(), &expected) && !expected.empty())
      photos.emplace_back(g, expected);
  }
  if (photos.empty()) return true;
  int total = 0;
  for (const auto& p : photos) total += static_cast<int>(p.second.size());
  out << "\n== AprilTag 3's regression photos transformed: " << photos.size() << " photos, " << total
      << " expected tags; found = right id and corners within " << kMatchTolerancePx
      << " px of the expected file (in the photos' own pixels), summed over the photos; ms = total\n";
  std::unique_ptr<Detector> ravven;
  std::vector<std::unique_ptr<AprilTag3Detector>> at3;
  if (!createPhotoDetectors(ravven_options, &ravven, &at3, err)) return false;
  out << "  " << std::left << std::setw(38) << "variant" << std::setw(22) << "ravven" << std::setw(22)
      << "AprilTag 3 dec 1" << "AprilTag 3 dec 2" << std::right << "\n";
  for (const PhotoVariant& v : kPhotoVariants) {
    PeerImage img;
    img.path = std::string("apriltag-test, ") + v.name;
    img.detectors.resize(3);
    std::vector<double> mean_sum(3, 0.0);
    for (int k = 0; k < 3; ++k) {
      img.detectors[k].name = k == 0 ? "ravven" : apriltagName(static_cast<float>(k));
      img.detectors[k].has_expected = true;
    }
    for (const auto& photo : photos) {
      std::vector<sim::TagGroundTruth> expected = photo.second;
      const cv::Mat g = transformPhoto(photo.first, v, &expected);  // once for the three detectors
      img.width = g.cols, img.height = g.rows;
      for (int k = 0; k < 3; ++k) {
        PeerDetector& sum = img.detectors[k];
        std::vector<Detection> dets;
        Status st;
        const auto t0 = Clock::now();
        if (k == 0) {
          DetectionResult res;
          st = ravven->detect(viewOf(g), PixelFormat::kMono8, nullptr, &res);
          dets = std::move(res.detections);
        } else {
          st = at3[k - 1]->detect(viewOf(g), &dets);
        }
        sum.ms += msSince(t0);
        if (!st.ok()) {
          err << kTool << ": " << v.name << ": " << st.toString() << "\n";
          return false;
        }
        PeerDetector p;
        compareExpected(dets, expected, &p, v.scale);
        sum.detections += static_cast<int>(dets.size());
        for (const Detection& d : dets) ++sum.ids[d.id];
        sum.expected += p.expected, sum.matched += p.matched, sum.unmatched += p.unmatched;
        sum.max_error_px = std::max(sum.max_error_px, p.max_error_px);
        mean_sum[k] += p.mean_error_px * p.matched;
      }
    }
    for (int k = 0; k < 3; ++k) {
      PeerDetector& sum = img.detectors[k];
      sum.mean_error_px = sum.matched > 0 ? mean_sum[k] / sum.matched : 0;
    }
    out << "  " << std::left << std::setw(38) << v.name;
    for (const PeerDetector& p : img.detectors)
      out << std::setw(22) << (std::to_string(p.matched) + "/" + std::to_string(p.expected) + ", " + fmt("%.0f", p.ms) + " ms");
    out << std::right << "\n";
    variants->push_back(img);
  }
  return true;
}

// ---- callgrind --------------------------------------------------------------------------------

struct CallgrindResult {
  bool ran = false;
  std::string note;
  int frames = 0;
  std::vector<std::pair<std::string, double>> per_frame;  // run name -> instructions per frame
};

std::string shellQuote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

// Total of the first event (Ir) in a callgrind output file ("summary:" or "totals:" line).
bool readCallgrindTotal(const std::string& path, double* ir) {
  std::ifstream in(path);
  std::string line;
  bool found = false;
  while (std::getline(in, line)) {
    if (line.rfind("summary:", 0) == 0 || line.rfind("totals:", 0) == 0) {
      *ir = std::strtod(line.c_str() + line.find(':') + 1, nullptr);
      found = true;
    }
  }
  return found;
}

// The fixed frames of the instruction counts: the diagonal cells of the seed-1 set (one frame
// each of 0.3-1 m at 0-15 degrees ... 4-6 m at 60-75 degrees).
std::vector<sim::DatasetFrame> callgrindFrames() {
  sim::DatasetSpec spec;
  spec.seed = 1;
  spec.frames_per_bin = 1;
  spec.distractors_per_kind = 0;
  const std::vector<sim::DatasetFrame> all = sim::makeSyntheticSet(spec);
  std::vector<sim::DatasetFrame> out;
  for (const sim::DatasetFrame& f : all) {
    if (f.distance_bin == f.angle_bin && static_cast<int>(out.size()) < kCallgrindFrames)
      out.push_back(f);
  }
  return out;
}

CallgrindResult runCallgrind(std::ostream& out, std::ostream& err) {
  CallgrindResult res;
  out << "\n== instruction counts (valgrind --tool=callgrind)\n";
  if (std::system("command -v valgrind > /dev/null 2>&1") != 0) {
    res.note = "valgrind not installed: skipped";
    out << "  " << res.note << " (apt-get install valgrind)\n";
    return res;
  }
  char self[4096];
  const ssize_t len = readlink("/proc/self/exe", self, sizeof(self) - 1);
  if (len <= 0) {
    res.note = "cannot find the bench executable (/proc/self/exe): skipped";
    out << "  " << res.note << "\n";
    return res;
  }
  self[len] = 0;
  char tmpl[] = "/tmp/ravven_bench_callgrind_XXXXXX";
  if (mkdtemp(tmpl) == nullptr) {
    res.note = "cannot create a temporary folder: skipped";
    out << "  " << res.note << "\n";
    return res;
  }
  const std::string dir = tmpl;
  const std::vector<sim::DatasetFrame> frames = callgrindFrames();
  for (std::size_t i = 0; i < frames.size(); ++i) {
    sim::RenderedScene scene;
    if (!sim::renderFrame(frames[i], &scene).ok()) continue;
    char name[64];
    std::snprintf(name, sizeof(name), "/frame_%02zu.pgm", i);
    cv::imwrite(dir + name, scene.image);
    ++res.frames;
  }
  struct Job {
    std::string run, function;
  };
  const Job jobs[] = {{"ravven", "ravven_tag::Detector::detect(*"},
                      {"apriltag3_dec1", "apriltag_detector_detect"},
                      {"apriltag3_dec2", "apriltag_detector_detect"}};
  for (const Job& j : jobs) {
    const std::string file = dir + "/" + j.run + ".callgrind";
    const std::string cmd = "valgrind --tool=callgrind --callgrind-out-file=" + shellQuote(file) +
                            " --toggle-collect=" + shellQuote(j.function) + " " + shellQuote(self) +
                            " --callgrind-child " + j.run + " " + shellQuote(dir) + " > " +
                            shellQuote(dir + "/" + j.run + ".log") + " 2>&1";
    err << "[bench] callgrind: " << j.run << " on " << res.frames << " frames\n";
    double ir = 0;
    if (std::system(cmd.c_str()) != 0 || !readCallgrindTotal(file, &ir)) {
      out << "  " << displayName(j.run) << ": valgrind failed (see " << dir << "/" << j.run
          << ".log)\n";
      continue;
    }
    res.per_frame.emplace_back(j.run, ir / std::max(1, res.frames));
  }
  res.ran = !res.per_frame.empty();
  out << "  " << res.frames
      << " fixed 752x480 frames (seed-1 set, cells 0.3-1 m/0-15 deg .. 4-6 m/60-75 deg); "
      << "ravven: Detector::detect without intrinsics (no pose stage), AprilTag 3: "
         "apriltag_detector_detect, "
      << "one thread, refine_edges on\n";
  double ravven_ir = 0;
  for (const auto& kv : res.per_frame) {
    if (kv.first == "ravven") ravven_ir = kv.second;
  }
  for (const auto& kv : res.per_frame) {
    out << "  " << std::left << std::setw(20) << displayName(kv.first) << std::right
        << std::setw(16) << fmt("%.0f", kv.second) << " Ir/frame";
    if (kv.first != "ravven" && ravven_ir > 0)
      out << "   ravven / this = " << fmt("%.3f", ravven_ir / kv.second);
    out << "\n";
  }
  std::error_code ec;
  if (res.ran) fs::remove_all(dir, ec);
  return res;
}

// The child of --callgrind: one detector on every DIR/*.pgm, nothing printed but a count.
int callgrindChild(const std::string& run, const std::string& dir, std::ostream& out,
                   std::ostream& err) {
  std::vector<std::string> paths;
  std::error_code ec;
  for (const auto& f : fs::directory_iterator(dir, ec)) {
    if (f.path().extension() == ".pgm") paths.push_back(f.path().string());
  }
  std::sort(paths.begin(), paths.end());
  std::unique_ptr<Detector> ravven;
  std::unique_ptr<AprilTag3Detector> at3;
  Status st;
  if (run == "ravven") {
    st = Detector::create(DetectorOptions(), &ravven);
  } else if (run == "apriltag3_dec1" || run == "apriltag3_dec2") {
    AprilTag3Options o;
    o.quad_decimate = run == "apriltag3_dec1" ? 1.0f : 2.0f;
    st = AprilTag3Detector::create(o, &at3);
  } else {
    err << kTool << ": unknown --callgrind-child run '" << run << "'\n";
    return 2;
  }
  if (!st.ok()) {
    err << kTool << ": " << st.toString() << "\n";
    return 1;
  }
  int detections = 0;
  for (const std::string& p : paths) {
    const cv::Mat gray = cv::imread(p, cv::IMREAD_GRAYSCALE);
    if (gray.empty()) return 1;
    if (ravven) {
      DetectionResult res;
      if (!ravven->detect(viewOf(gray), PixelFormat::kMono8, nullptr, &res).ok()) return 1;
      detections += static_cast<int>(res.detections.size());
    } else {
      std::vector<Detection> dets;
      if (!at3->detect(viewOf(gray), &dets).ok()) return 1;
      detections += static_cast<int>(dets.size());
    }
  }
  out << run << ": " << paths.size() << " frames, " << detections << " detections\n";
  return 0;
}

// ---- figure and JSON --------------------------------------------------------------------------

const cv::Scalar kRunColours[] = {cv::Scalar(40, 40, 220), cv::Scalar(200, 120, 30),
                                  cv::Scalar(60, 170, 60), cv::Scalar(150, 60, 160)};
// Stage colours (BGR), none of them the run colours above.
const cv::Scalar kStageColours[] = {
    cv::Scalar(80, 80, 80),    cv::Scalar(0, 140, 255),   cv::Scalar(0, 215, 255),
    cv::Scalar(180, 105, 255), cv::Scalar(140, 40, 120),  cv::Scalar(120, 160, 200),
    cv::Scalar(30, 90, 150),   cv::Scalar(200, 200, 200), cv::Scalar(0, 0, 0)};

void text(cv::Mat* img, const std::string& s, cv::Point p, double scale = 0.45,
          const cv::Scalar& c = cv::Scalar(0, 0, 0), int thickness = 1) {
  cv::putText(*img, s, p, cv::FONT_HERSHEY_SIMPLEX, scale, c, thickness, cv::LINE_AA);
}

int textWidth(const std::string& s, double scale = 0.45) {
  int base = 0;
  return cv::getTextSize(s, cv::FONT_HERSHEY_SIMPLEX, scale, 1, &base).width;
}

// Axes of a panel: plot rectangle, y ticks from 0 to ymax, category labels along x.
void axes(cv::Mat* img, const cv::Rect& plot, double ymax, int yticks, const char* yfmt,
          const std::string& ylabel, const std::vector<std::string>& xlabels,
          const std::string& xlabel, const std::string& title) {
  for (int i = 0; i <= yticks; ++i) {
    const int y = plot.y + plot.height -
                  static_cast<int>(std::lround(plot.height * i / static_cast<double>(yticks)));
    cv::line(*img, cv::Point(plot.x, y), cv::Point(plot.x + plot.width, y),
             cv::Scalar(225, 225, 225), 1);
    const std::string t = fmt(yfmt, ymax * i / yticks);
    text(img, t, cv::Point(plot.x - 8 - textWidth(t, 0.4), y + 5), 0.4);
  }
  cv::rectangle(*img, plot, cv::Scalar(0, 0, 0), 1);
  const int n = static_cast<int>(xlabels.size());
  for (int i = 0; i < n; ++i) {
    const int x = plot.x + static_cast<int>(plot.width * (i + 0.5) / n);
    cv::line(*img, cv::Point(x, plot.y + plot.height), cv::Point(x, plot.y + plot.height + 4),
             cv::Scalar(0, 0, 0));
    text(img, xlabels[i], cv::Point(x - textWidth(xlabels[i], 0.4) / 2, plot.y + plot.height + 20),
         0.4);
  }
  text(img, xlabel,
       cv::Point(plot.x + plot.width / 2 - textWidth(xlabel) / 2, plot.y + plot.height + 42));
  text(img, title, cv::Point(plot.x + plot.width / 2 - textWidth(title, 0.55) / 2, plot.y - 40),
       0.55, cv::Scalar(0, 0, 0), 1);
  // Vertical y label, drawn on its own image and rotated.
  cv::Mat label(22, textWidth(ylabel) + 8, CV_8UC3, cv::Scalar(255, 255, 255));
  text(&label, ylabel, cv::Point(4, 16));
  cv::Mat rotated;
  cv::rotate(label, rotated, cv::ROTATE_90_COUNTERCLOCKWISE);
  const int x0 = std::max(0, plot.x - 70),
            y0 = std::max(0, plot.y + plot.height / 2 - rotated.rows / 2);
  if (y0 + rotated.rows <= img->rows && x0 + rotated.cols <= img->cols) {
    rotated.copyTo((*img)(cv::Rect(x0, y0, rotated.cols, rotated.rows)));
  }
}

// Legend entries in a row above the plot.
void legendRow(cv::Mat* img, const cv::Rect& plot,
               const std::vector<std::pair<std::string, cv::Scalar>>& entries) {
  int x = plot.x + 4;
  const int y = plot.y - 14;
  for (const auto& e : entries) {
    cv::rectangle(*img, cv::Rect(x, y - 9, 14, 10), e.second, cv::FILLED);
    text(img, e.first, cv::Point(x + 18, y), 0.42);
    x += 30 + textWidth(e.first, 0.42);
  }
}

void recallPanel(cv::Mat* img, const cv::Rect& plot, const BenchResult& r, bool by_distance) {
  const int bins =
      static_cast<int>((by_distance ? sim::distanceBinEdges() : sim::angleBinEdges()).size()) - 1;
  std::vector<std::string> labels;
  for (int b = 0; b < bins; ++b) {
    std::string l = by_distance ? sim::distanceBinLabel(b) : sim::angleBinLabel(b);
    labels.push_back(l.substr(0, l.find(' ')));
  }
  axes(img, plot, 1.0, 5, "%.1f", "recall", labels,
       by_distance ? "distance (m)" : "out-of-plane tilt (deg)",
       by_distance ? "Recall against distance (0.16 m tags)" : "Recall against viewing angle");
  std::vector<std::pair<std::string, cv::Scalar>> legend;
  for (std::size_t k = 0; k < r.runs.size(); ++k) {
    const cv::Scalar colour = kRunColours[k % 4];
    legend.emplace_back(displayName(r.runs[k].name), colour);
    cv::Point prev(-1, -1);
    for (int b = 0; b < bins; ++b) {
      const Summary s = summarize(r.runs[k], [&](const TagOutcome& o) {
        return (by_distance ? o.distance_bin : o.angle_bin) == b;
      });
      if (s.counted == 0) continue;
      const cv::Point p(
          plot.x + static_cast<int>(plot.width * (b + 0.5) / bins),
          plot.y + plot.height - static_cast<int>(std::lround(plot.height * s.recall)));
      if (prev.x >= 0) cv::line(*img, prev, p, colour, 2, cv::LINE_AA);
      cv::circle(*img, p, 4, colour, cv::FILLED, cv::LINE_AA);
      prev = p;
    }
  }
  legendRow(img, plot, legend);
}

void timePanel(cv::Mat* img, const cv::Rect& plot, const BenchResult& r) {
  std::vector<std::string> labels;
  double ymax = 0;
  for (const DetectorRun& run : r.runs) {
    labels.push_back(run.name == "ravven" ? "ravven" : "AT3 dec " + run.name.substr(13));
    ymax = std::max(ymax, mean(run.frame_ms));
  }
  // A round axis top: 1, 2, 2.5 or 5 times a power of ten.
  const double want = std::max(1e-3, ymax * 1.1);
  const double decade = std::pow(10.0, std::floor(std::log10(want)));
  double top = 10.0 * decade;
  for (double m : {1.0, 2.0, 2.5, 5.0}) {
    if (m * decade >= want) {
      top = m * decade;
      break;
    }
  }
  axes(img, plot, top, 5, top < 5 ? "%.1f" : "%.0f", "ms per frame", labels, "detector",
       "Time per 752x480 frame (ravven by stage)");
  const int n = static_cast<int>(r.runs.size());
  const int bar_w = plot.width / (2 * std::max(1, n));
  std::vector<std::pair<std::string, cv::Scalar>> legend;
  for (int k = 0; k < n; ++k) {
    const DetectorRun& run = r.runs[k];
    const int cx = plot.x + static_cast<int>(plot.width * (k + 0.5) / n);
    auto yOf = [&](double ms) {
      return plot.y + plot.height - static_cast<int>(std::lround(plot.height * ms / top));
    };
    if (!run.stages.empty()) {
      double acc = 0;
      for (std::size_t s = 0; s < run.stages.size(); ++s) {
        const double m = run.stages[s].ms_sum / run.frame_ms.size();
        const cv::Scalar colour = kStageColours[s % 9];
        cv::rectangle(*img, cv::Point(cx - bar_w / 2, yOf(acc + m)),
                      cv::Point(cx + bar_w / 2, yOf(acc)), colour, cv::FILLED);
        acc += m;
        legend.emplace_back(run.stages[s].stage, colour);
      }
      text(img, fmt("%.1f", acc), cv::Point(cx - 12, yOf(acc) - 5), 0.4);
    } else {
      const double m = mean(run.frame_ms);
      cv::rectangle(*img, cv::Point(cx - bar_w / 2, yOf(m)), cv::Point(cx + bar_w / 2, yOf(0)),
                    kRunColours[k % 4], cv::FILLED);
      text(img, fmt("%.1f", m), cv::Point(cx - 12, yOf(m) - 5), 0.4);
    }
  }
  // Stage legend: a column at the right, inside the plot.
  int y = plot.y + 16;
  for (auto it = legend.rbegin(); it != legend.rend(); ++it) {
    const int x = plot.x + plot.width - 100;
    cv::rectangle(*img, cv::Rect(x, y - 9, 12, 10), it->second, cv::FILLED);
    text(img, it->first, cv::Point(x + 16, y), 0.4);
    y += 16;
  }
}

bool writeFigure(const BenchResult& r, const std::string& path, std::string* why) {
  const int pw = 560, ph = 500;
  cv::Mat img(ph, 3 * pw, CV_8UC3, cv::Scalar(255, 255, 255));
  const int left = 80, top = 80, right = 20, bottom = 70;
  for (int p = 0; p < 3; ++p) {
    const cv::Rect plot(p * pw + left, top, pw - left - right, ph - top - bottom);
    if (p < 2) {
      recallPanel(&img, plot, r, p == 0);
    } else {
      timePanel(&img, plot, r);
    }
  }
  try {
    if (!cv::imwrite(path, img)) {
      *why = "cannot write " + path;
      return false;
    }
  } catch (const cv::Exception& e) {
    *why = "cannot write " + path + ": " + e.what();
    return false;
  }
  return true;
}

std::string jsonString(const std::string& s) {
  std::string o = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') {
      o += '\\';
      o += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      o += fmt("\\u%04x", static_cast<unsigned char>(c));
    } else {
      o += c;
    }
  }
  return o + "\"";
}

std::string jsonNumber(double v) {
  if (!std::isfinite(v)) return "null";
  return fmt("%.6g", v);
}

std::string summaryJson(const Summary& s) {
  std::ostringstream o;
  o << "{\"counted\": " << s.counted << ", \"found\": " << s.found
    << ", \"recall\": " << jsonNumber(s.recall) << ", \"order_differs\": " << s.order_differs
    << ", \"corner_rms_px\": " << jsonNumber(s.corner_rms_px) << ", \"poses\": " << s.poses
    << ", \"rotation_mean_deg\": " << jsonNumber(s.rotation_mean_deg)
    << ", \"rotation_median_deg\": " << jsonNumber(s.rotation_median_deg)
    << ", \"translation_mean_m\": " << jsonNumber(s.translation_mean_m)
    << ", \"translation_median_m\": " << jsonNumber(s.translation_median_m)
    << ", \"translation_mean_pct\": " << jsonNumber(s.translation_mean_pct) << "}";
  return o.str();
}

bool writeJson(const BenchConfig& cfg, const BenchResult& r, const std::vector<PeerImage>& peer,
               const CallgrindResult& cg, const std::string& path, std::string* why) {
  std::ostringstream o;
  o << "{\n  \"dataset\": {\"seed\": " << cfg.dataset.seed
    << ", \"frames_per_bin\": " << cfg.dataset.frames_per_bin
    << ", \"distractors_per_kind\": " << cfg.dataset.distractors_per_kind
    << ", \"frames\": " << r.frames.size() << ", \"tag_frames\": " << r.tag_frames
    << ", \"distractor_frames\": " << r.distractor_frames
    << ", \"counted_tags\": " << r.counted_tags << ", \"excluded_tags\": " << r.excluded_tags
    << ", \"tag_size_m\": " << jsonNumber(cfg.dataset.tag_size_m)
    << ", \"width\": " << cfg.dataset.camera.width << ", \"height\": " << cfg.dataset.camera.height
    << ", \"match_tolerance_px\": " << jsonNumber(kMatchTolerancePx) << "},\n  \"detectors\": [";
  for (std::size_t k = 0; k < r.runs.size(); ++k) {
    const DetectorRun& run = r.runs[k];
    const FrameTimes t = frameTimes(run);
    o << (k ? "," : "") << "\n    {\"name\": " << jsonString(run.name)
      << ",\n     \"frame_ms\": {\"mean\": " << jsonNumber(t.mean)
      << ", \"median\": " << jsonNumber(t.median) << ", \"p99\": " << jsonNumber(t.p99)
      << ", \"max\": " << jsonNumber(t.max) << "},\n     \"stage_ms\": {";
    for (std::size_t s = 0; s < run.stages.size(); ++s) {
      o << (s ? ", " : "") << jsonString(run.stages[s].stage) << ": "
        << jsonNumber(run.stages[s].ms_sum / run.frame_ms.size());
    }
    o << "},\n     \"all\": " << summaryJson(summarize(run))
      << ",\n     \"core_0.3-4m_below60deg\": " << summaryJson(summarize(run, inCore))
      << ",\n     \"by_distance\": [";
    for (int b = 0; b + 1 < static_cast<int>(sim::distanceBinEdges().size()); ++b) {
      const Summary s = summarize(run, [&](const TagOutcome& x) { return x.distance_bin == b; });
      o << (b ? ", " : "") << "{\"bin\": " << jsonString(sim::distanceBinLabel(b))
        << ", \"found\": " << s.found << ", \"counted\": " << s.counted
        << ", \"recall\": " << jsonNumber(s.recall) << "}";
    }
    o << "],\n     \"by_angle\": [";
    for (int b = 0; b + 1 < static_cast<int>(sim::angleBinEdges().size()); ++b) {
      const Summary s = summarize(run, [&](const TagOutcome& x) { return x.angle_bin == b; });
      o << (b ? ", " : "") << "{\"bin\": " << jsonString(sim::angleBinLabel(b))
        << ", \"found\": " << s.found << ", \"counted\": " << s.counted
        << ", \"recall\": " << jsonNumber(s.recall) << "}";
    }
    o << "],\n     \"false_positives_distractor\": " << distractorFalsePositives(run)
      << ", \"false_positives_tag_frames\": " << tagFrameFalsePositives(run)
      << ", \"mislocated\": " << run.mislocated
      << ", \"excluded_detections\": " << run.excluded_detections
      << ",\n     \"false_positive_list\": [";
    for (std::size_t i = 0; i < run.false_positives.size(); ++i) {
      const FalsePositive& fp = run.false_positives[i];
      o << (i ? ", " : "") << "{\"frame\": " << jsonString(r.frames[fp.frame].name)
        << ", \"id\": " << fp.id << ", \"x\": " << jsonNumber(fp.centre.x)
        << ", \"y\": " << jsonNumber(fp.centre.y) << ", \"why\": " << jsonString(fp.why) << "}";
    }
    o << "]}";
  }
  o << "\n  ],\n  \"peer\": [";
  for (std::size_t i = 0; i < peer.size(); ++i) {
    o << (i ? "," : "") << "\n    {\"image\": " << jsonString(peer[i].path) << ", \"detectors\": [";
    for (std::size_t k = 0; k < peer[i].detectors.size(); ++k) {
      const PeerDetector& p = peer[i].detectors[k];
      o << (k ? ", " : "") << "{\"name\": " << jsonString(p.name)
        << ", \"detections\": " << p.detections << ", \"ms\": " << jsonNumber(p.ms);
      if (p.has_expected) {
        o << ", \"expected\": " << p.expected << ", \"matched\": " << p.matched
          << ", \"unmatched\": " << p.unmatched
          << ", \"max_corner_error_px\": " << jsonNumber(p.max_error_px)
          << ", \"mean_corner_error_px\": " << jsonNumber(p.mean_error_px);
      }
      o << "}";
    }
    o << "]}";
  }
  o << "\n  ],\n  \"callgrind\": {\"ran\": " << (cg.ran ? "true" : "false")
    << ", \"note\": " << jsonString(cg.note) << ", \"frames\": " << cg.frames
    << ", \"instructions_per_frame\": {";
  for (std::size_t i = 0; i < cg.per_frame.size(); ++i) {
    o << (i ? ", " : "") << jsonString(cg.per_frame[i].first) << ": "
      << jsonNumber(cg.per_frame[i].second);
  }
  o << "}}\n}\n";
  std::ofstream f(path);
  if (!f || !(f << o.str()) || !f.flush()) {
    *why = "cannot write " + path;
    return false;
  }
  return true;
}

// ---- arguments --------------------------------------------------------------------------------

struct Args {
  int frames_per_bin = -1;
  int distractors_per_kind = -1;
  int clutter_frames_per_bin = -1, family_frames_per_bin = -1, small_steep_frames_per_bin = -1;
  uint64_t seed = 1;
  std::string peer_dir;
  bool peer_given = false;
  std::string visp_dir;  // --visp, else RAVVEN_VISP_DIR, else none
  bool no_peer = false;
  std::string out_dir;
  bool callgrind = false;
  bool quick = false;
  bool symmetric_kirsch = false;
  int threshold_cap_q8 = BinarizeOptions().threshold_cap_q8;  // --threshold-cap F
  bool help = false;
  std::string child_run, child_dir;
};

void printUsage(std::ostream& os) {
  os << "usage: bench [--frames-per-bin N] [--distractors-per-kind N] [--seed S] [--peer DIR | "
        "--no-peer]\n"
        "             [--visp DIR]\n"
        "             [--out DIR] [--callgrind] [--quick] [--symmetric-kirsch] [--threshold-cap F]\n"
        "Runs the fused ravven Detector and AprilTag 3 (decimate 1 and 2, one thread, refine_edges "
        "on) on\n"
        "the same frames: the seeded synthetic set with ground truth (sim/dataset.h), then the "
        "peer photos.\n"
        "  --frames-per-bin N       tag frames per (distance bin, angle bin) cell, 25 cells "
        "(default "
     << kDefaultFramesPerBin
     << ")\n"
        "  --distractors-per-kind N frames of each of the 6 distractor kinds (default "
     << kDefaultDistractorsPerKind
     << ")\n"
        "  --clutter-frames-per-bin N  tag frames per cell over each of the 6 clutter classes\n"
        "                           (checker and tiled floors, line grids, text, rectangles, fine\n"
        "                           texture; default "
     << kDefaultClutterFramesPerBin << ", 0 = none)\n"
        "  --family-frames-per-bin N   tag frames per cell of each of the 8 other families (default "
     << kDefaultFamilyFramesPerBin << ")\n"
        "  --small-steep-frames-per-bin N  frames per cell of the 6-8 m and 75-85 deg bins (default "
     << kDefaultSmallSteepFramesPerBin << ")\n"
        "  --seed S                 seed of the synthetic set (default 1)\n"
        "  --peer DIR               photos DIR/*/*.jpg|png (default "
     << kDefaultPeerDir
     << ", the repository's photos)\n"
        "  --visp DIR               also the photos DIR/*.jpg|png (the ViSP photo, GPL-2, which the\n"
        "                           repository does not hold; default: $"
     << kVispEnv << ", else none)\n"
        "  --no-peer                skip the photos\n"
        "  --out DIR                write DIR/bench.png (figure) and DIR/bench.json (every "
        "number)\n"
        "  --callgrind              instructions per frame of both detectors under valgrind (5 "
        "frames)\n"
        "  --quick                  a small set ("
     << kQuickFramesPerBin << " frames per cell, " << kQuickDistractorsPerKind
     << " per distractor kind, one frame per cell of the further sets), about a minute\n"
        "  --symmetric-kirsch       ravven with KirschOptions::symmetric (each plane the larger of its\n"
        "                           mask and the opposite one)\n"
        "  --threshold-cap F        ravven with BinarizeOptions::threshold_cap_q8 = F x 256 (0..0.5:\n"
        "                           the binarize thresholds at most F of a step edge's response over\n"
        "                           the frame's gray range; for floors, grids and fine texture;\n"
        "                           default 0.24, 0 = off)\n"
        "  (--callgrind counts the default options)\n";
}

bool parseInt(const std::string& s, int lo, int hi, int* v) {
  char* end = nullptr;
  errno = 0;
  const long x = std::strtol(s.c_str(), &end, 10);
  if (s.empty() || *end != 0 || errno != 0 || x < lo || x > hi) return false;
  *v = static_cast<int>(x);
  return true;
}

bool parseArgs(int argc, char** argv, Args* a, std::string* why) {
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&](std::string* v) {
      if (i + 1 >= argc) {
        *why = arg + " needs a value";
        return false;
      }
      *v = argv[++i];
      return true;
    };
    std::string v;
    if (arg == "--help" || arg == "-h") {
      a->help = true;
    } else if (arg == "--frames-per-bin") {
      if (!value(&v)) return false;
      if (!parseInt(v, 1, 1000, &a->frames_per_bin)) {
        *why = "--frames-per-bin wants an integer 1..1000, got '" + v + "'";
        return false;
      }
    } else if (arg == "--distractors-per-kind") {
      if (!value(&v)) return false;
      if (!parseInt(v, 0, 1000, &a->distractors_per_kind)) {
        *why = "--distractors-per-kind wants an integer 0..1000, got '" + v + "'";
        return false;
      }
    } else if (arg == "--clutter-frames-per-bin" || arg == "--family-frames-per-bin" ||
               arg == "--small-steep-frames-per-bin") {
      if (!value(&v)) return false;
      int* target = arg == "--clutter-frames-per-bin"  ? &a->clutter_frames_per_bin
                    : arg == "--family-frames-per-bin" ? &a->family_frames_per_bin
                                                       : &a->small_steep_frames_per_bin;
      if (!parseInt(v, 0, 1000, target)) {
        *why = arg + " wants an integer 0..1000, got '" + v + "'";
        return false;
      }
    } else if (arg == "--seed") {
      if (!value(&v)) return false;
      char* end = nullptr;
      errno = 0;
      const unsigned long long s = std::strtoull(v.c_str(), &end, 10);
      if (v.empty() || *end != 0 || errno != 0 || v[0] == '-') {
        *why = "--seed wants a non-negative integer, got '" + v + "'";
        return false;
      }
      a->seed = s;
    } else if (arg == "--peer") {
      if (!value(&a->peer_dir)) return false;
      a->peer_given = true;
    } else if (arg == "--visp") {
      if (!value(&a->visp_dir)) return false;
    } else if (arg == "--no-peer") {
      a->no_peer = true;
    } else if (arg == "--out") {
      if (!value(&a->out_dir)) return false;
    } else if (arg == "--callgrind") {
      a->callgrind = true;
    } else if (arg == "--quick") {
      a->quick = true;
    } else if (arg == "--symmetric-kirsch") {
      a->symmetric_kirsch = true;
    } else if (arg == "--threshold-cap") {
      std::string v;
      if (!value(&v)) return false;
      char* end = nullptr;
      const double f = std::strtod(v.c_str(), &end);
      if (v.empty() || *end != '\0' || !(f >= 0 && f <= 0.5)) {
        *why = "--threshold-cap takes a fraction 0..0.5, got '" + v + "'";
        return false;
      }
      a->threshold_cap_q8 = static_cast<int>(std::lround(f * 256));
    } else if (arg == "--callgrind-child") {
      if (!value(&a->child_run) || !value(&a->child_dir)) return false;
    } else {
      *why = "unknown argument '" + arg + "' (--help lists the options)";
      return false;
    }
  }
  if (a->peer_given && a->no_peer) {
    *why = "--peer and --no-peer exclude each other";
    return false;
  }
  if (!a->visp_dir.empty() && a->no_peer) {
    *why = "--visp and --no-peer exclude each other";
    return false;
  }
  return true;
}

}  // namespace

int runBenchTool(int argc, char** argv, std::ostream& out, std::ostream& err) {
  try {
    Args a;
    std::string why;
    if (!parseArgs(argc, argv, &a, &why)) {
      err << kTool << ": " << why << "\n";
      return 2;
    }
    if (a.help) {
      printUsage(out);
      return 0;
    }
    if (!a.child_run.empty()) return callgrindChild(a.child_run, a.child_dir, out, err);
    std::error_code ec;
    if (a.peer_given && !fs::is_directory(a.peer_dir, ec)) {
      err << kTool << ": --peer " << a.peer_dir << ": not a folder\n";
      return 2;
    }
    const char* visp_env = std::getenv(kVispEnv);
    const bool visp_from_env = a.visp_dir.empty() && visp_env != nullptr && *visp_env != 0;
    if (visp_from_env) a.visp_dir = visp_env;
    if (!a.visp_dir.empty() && !fs::is_directory(a.visp_dir, ec)) {
      err << kTool << ": " << (visp_from_env ? std::string(kVispEnv) + "=" : std::string("--visp "))
          << a.visp_dir << ": not a folder\n";
      return 2;
    }
    if (!a.out_dir.empty()) {
      fs::create_directories(a.out_dir, ec);
      if (!fs::is_directory(a.out_dir, ec)) {
        err << kTool << ": --out " << a.out_dir << ": cannot create the folder\n";
        return 2;
      }
    }

    BenchConfig cfg;
    cfg.dataset.seed = a.seed;
    cfg.ravven_options.front_end.kirsch.symmetric = a.symmetric_kirsch;
    cfg.ravven_options.front_end.binarize.threshold_cap_q8 = static_cast<uint16_t>(a.threshold_cap_q8);
    cfg.dataset.frames_per_bin = a.frames_per_bin > 0
                                     ? a.frames_per_bin
                                     : (a.quick ? kQuickFramesPerBin : kDefaultFramesPerBin);
    cfg.dataset.distractors_per_kind =
        a.distractors_per_kind >= 0
            ? a.distractors_per_kind
            : (a.quick ? kQuickDistractorsPerKind : kDefaultDistractorsPerKind);
    auto pick = [&](int given, int quick, int full) { return given >= 0 ? given : (a.quick ? quick : full); };
    cfg.dataset.clutter_frames_per_bin =
        pick(a.clutter_frames_per_bin, kQuickClutterFramesPerBin, kDefaultClutterFramesPerBin);
    cfg.dataset.family_frames_per_bin =
        pick(a.family_frames_per_bin, kQuickFamilyFramesPerBin, kDefaultFamilyFramesPerBin);
    cfg.dataset.small_steep_frames_per_bin =
        pick(a.small_steep_frames_per_bin, kQuickSmallSteepFramesPerBin, kDefaultSmallSteepFramesPerBin);
    cfg.progress = &err;
    BenchResult result;
    const auto t0 = Clock::now();
    const Status st = runSyntheticBench(cfg, &result);
    if (!st.ok()) {
      err << kTool << ": " << st.toString() << "\n";
      return 1;
    }
    printSynthetic(cfg, result, msSince(t0) / 1000.0, out);

    std::vector<PeerImage> peer;
    if (!a.no_peer) {
      const std::string dir = a.peer_given ? a.peer_dir : kDefaultPeerDir;
      if (fs::is_directory(dir, ec)) {
        if (!runPeer(dir, a.visp_dir, cfg.ravven_options, &peer, out, err) ||
            !runPhotoVariants(dir, cfg.ravven_options, &peer, out, err))
          return 1;
      } else {
        out << "\n== peer photos: " << dir << " not found (relative to "
            << fs::current_path(ec).string() << "), skipped\n";
      }
    }
    CallgrindResult cg;
    if (a.callgrind) {
      cg = runCallgrind(out, err);
    } else {
      cg.note = "not run (--callgrind)";
    }
    if (!a.out_dir.empty()) {
      const std::string png = (fs::path(a.out_dir) / "bench.png").string();
      const std::string json = (fs::path(a.out_dir) / "bench.json").string();
      if (!writeFigure(result, png, &why) || !writeJson(cfg, result, peer, cg, json, &why)) {
        err << kTool << ": " << why << "\n";
        return 1;
      }
      out << "\nwrote " << png << " and " << json << "\n";
    }
    out.flush();
    return 0;
  } catch (const std::exception& e) {
    err << kTool << ": " << e.what() << "\n";
    return 1;
  }
}

}  // namespace tools
}  // namespace ravven_tag
