// localize_bench: stage 9 `localize` on a flight bag (docs/design.md "Localize", "Measuring"; thesis
// ch. 1): plays the bag through each backend's real nodelets and the ravven_tag/Localizer nodelet
// (one process, nodelet::Loader, as bag_bench), and reports the map pose against the bag's ground
// truth: position / yaw / roll-pitch RMS, flips on the face-on start, NEES of the published
// covariance. What is compared is in common/localize_bench.h.
#include <sys/stat.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <nodelet/loader.h>
#include <ros/ros.h>

#include "ros_tools/localize_bench.h"

using namespace ravven_tag;
using namespace ravven_tag::flight;

namespace {

void usage(FILE* f) {
  std::fprintf(f,
               "usage: rosrun ravven_tag localize_bench BAG --map MAP [--backend fused|chain|apriltag3|all]\n"
               "                                        [--out DIR] [--frames N] [--face-on-s S]\n"
               "                                        [--corner-sigma PX] [--max-tag-rms PX]\n"
               "                                        [--sigma-prior-dof N] [--fixed-sigma]\n"
               "Plays a flight bag (make_flight_bag; MAP: its OUT_map.yaml) through the backend's nodelets\n"
               "and the Localizer (camera frame = base frame), compares ~pose with the bag's map -> camera\n"
               "truth and prints per backend: frames with a pose, position RMS (m, %% of the mean camera to\n"
               "detected-tag distance), yaw and roll/pitch RMS, flips on the face-on segment (first\n"
               "--face-on-s seconds, default 3), mean NEES (expected 6). Writes DIR/localize_track.png and\n"
               "DIR/localize.json (DIR default localize_out). --backend may be a comma list; default\n"
               "fused,apriltag3; all = chain,fused,apriltag3. The covariance's corner sigma is --corner-sigma\n"
               "blended with the fit's residuals (weight --sigma-prior-dof residual coordinates, default 8, one tag),\n"
               "or --corner-sigma alone with --fixed-sigma.\n");
}

bool number(const std::string& s, double* v) {
  char* end = nullptr;
  *v = std::strtod(s.c_str(), &end);
  return !s.empty() && *end == '\0' && std::isfinite(*v);
}

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  size_t a = 0;
  while (a <= s.size()) {
    const size_t b = std::min(s.find(',', a), s.size());
    if (b > a) out.push_back(s.substr(a, b - a));
    a = b + 1;
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  ros::init(argc, argv, "localize_bench", ros::init_options::AnonymousName | ros::init_options::NoSigintHandler);
  std::string bag_path, out_dir = "localize_out";
  std::vector<std::string> backends = {"fused", "apriltag3"};
  LocalizeBenchOptions opt;
  double face_on_s = 3.0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "-h" || a == "--help") {
      usage(stdout);
      return 0;
    }
    const bool takes = a == "--map" || a == "--backend" || a == "--out" || a == "--frames" ||
                       a == "--face-on-s" || a == "--corner-sigma" || a == "--max-tag-rms" ||
                       a == "--sigma-prior-dof";
    if (takes) {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "localize_bench: %s needs a value\n", a.c_str());
        return 2;
      }
      const std::string v = argv[++i];
      double x = 0;
      if (a == "--map") {
        opt.map_file = v;
      } else if (a == "--out") {
        out_dir = v;
      } else if (a == "--backend") {
        backends = v == "all" ? std::vector<std::string>{"chain", "fused", "apriltag3"} : split(v);
        for (const std::string& b : backends) {
          if (b != "chain" && b != "fused" && b != "apriltag3") {
            std::fprintf(stderr, "localize_bench: unknown backend %s\n", b.c_str());
            return 2;
          }
        }
      } else if (!number(v, &x) || x < 0) {
        std::fprintf(stderr, "localize_bench: %s must be a number >= 0\n", a.c_str());
        return 2;
      } else if (a == "--frames") {
        opt.frames = static_cast<int>(x);
      } else if (a == "--face-on-s") {
        face_on_s = x;
      } else if (a == "--corner-sigma") {
        opt.corner_sigma_px = x;
      } else if (a == "--sigma-prior-dof") {
        opt.sigma_prior_dof = x;
      } else {
        opt.max_tag_rms_px = x;
      }
    } else if (a == "--fixed-sigma") {
      opt.fixed_sigma = true;
    } else if (!a.empty() && a[0] == '-') {
      std::fprintf(stderr, "localize_bench: unknown option %s\n", a.c_str());
      usage(stderr);
      return 2;
    } else if (bag_path.empty()) {
      bag_path = a;
    } else {
      std::fprintf(stderr, "localize_bench: one bag only\n");
      return 2;
    }
  }
  if (bag_path.empty() || opt.map_file.empty() || backends.empty()) {
    usage(stderr);
    return 2;
  }
  if (mkdir(out_dir.c_str(), 0755) != 0 && errno != EEXIST) {
    std::fprintf(stderr, "localize_bench: cannot create %s\n", out_dir.c_str());
    return 1;
  }
  FlightBag bag;
  Status st = readFlightBag(bag_path, "", true, &bag);
  if (!st.ok()) {
    std::fprintf(stderr, "localize_bench: %s\n", st.toString().c_str());
    return 1;
  }
  std::fprintf(stderr, "[localize_bench] %s: %zu frames at %.0f Hz, %zu map tags in its /tf_static\n",
               bag_path.c_str(), bag.images.size(), bag.rate_hz, bag.map_from_tag.size());

  ros::AsyncSpinner spinner(2);
  spinner.start();
  std::vector<LocalizeRun> runs;
  std::vector<LocalizeMetrics> metrics;
  {
    nodelet::Loader loader(false);
    for (const std::string& b : backends) {
      LocalizeRun run;
      st = runLocalizeBackend(bag, opt, b, &loader, &run);
      if (!st.ok()) {
        std::fprintf(stderr, "localize_bench: %s: %s\n", b.c_str(), st.toString().c_str());
        return 1;
      }
      std::fprintf(stderr, "[localize_bench] %s: played in %.1f s\n", b.c_str(), run.wall_s);
      metrics.push_back(localizeMetrics(bag, run, face_on_s));
      runs.push_back(std::move(run));
    }
  }

  std::printf("\nLocalizer on %s (%zu frames; compared: camera optical frame in map vs /tf map -> camera;\n"
              "distance = mean true camera-to-detected-tag distance; face-on = first %.1f s)\n\n",
              bag_path.c_str(), bag.images.size(), face_on_s);
  std::printf("%-10s %6s %6s %8s %9s %7s %8s %8s %9s %6s %6s %8s %8s %15s %15s %7s\n", "backend", "frames", "pose",
              "dist m", "pos rms", "pos %", "pos max", "yaw rms", "tilt rms", "flip0", "flips", "NEES", "NEESmed",
              "band95 indep", "band95 batch", "<12.59");
  for (const LocalizeMetrics& m : metrics) {
    std::printf("%-10s %6d %6d %8.3f %7.1fmm %6.2f%% %6.1fmm %6.3fdg %7.3fdg %6d %6d %8.2f %8.2f [%5.2f,%5.2f] "
                "[%5.2f,%5.2f] %6.1f%%\n",
                m.backend.c_str(), m.frames, m.frames_with_pose, m.mean_distance_m, 1e3 * m.position_rms_m,
                m.position_rms_pct, 1e3 * m.position_max_m, m.yaw_rms_deg, m.tilt_rms_deg, m.face_on_flips, m.flips,
                m.nees_mean, m.nees_median, m.nees_band_lo, m.nees_band_hi, m.nees_batch_lo, m.nees_batch_hi,
                100.0 * m.nees_within_95);
  }
  std::printf("(band95 indep: 6 +- 1.96 sqrt(12 / N), as if the frames were independent; band95 batch: from the "
              "spread of 30-frame batch means,\n which takes the correlation of consecutive frames in: the test of "
              "the mean NEES)\n");
  std::printf("\nthresholds: position rms <= 1%% of the distance, yaw rms <= 1 deg, no flip on the "
              "face-on segment, NEES mean ~6\n");
  for (const LocalizeMetrics& m : metrics) {
    const bool errors_ok = m.position_rms_pct <= 1.0 && m.yaw_rms_deg <= 1.0 && m.face_on_flips == 0;
    const bool nees_ok = m.nees_mean >= m.nees_batch_lo && m.nees_mean <= m.nees_batch_hi;
    const bool nees_tight = m.nees_mean >= m.nees_band_lo && m.nees_mean <= m.nees_band_hi;
    std::printf("%-10s errors and flips %s, covariance (mean NEES in its batch-means 95%% band) %s (independent-frames "
                "band: %s)  worst frames:",
                m.backend.c_str(), errors_ok ? "PASS" : "MISS", nees_ok ? "PASS" : "MISS", nees_tight ? "in" : "out");
    for (int f : m.worst_frames) std::printf(" %d", f);
    std::printf("\n");
  }
  std::string extra;
  const LocalizeRun* chain = nullptr;
  const LocalizeRun* fused = nullptr;
  for (const LocalizeRun& r : runs) {
    if (r.backend == "chain") chain = &r;
    if (r.backend == "fused") fused = &r;
  }
  if (chain && fused) {
    int differing = 0;
    sameDetections(*chain, *fused, &differing);
    std::printf("chain vs fused: %d frames with differing detections\n", differing);
    extra = "  \"chain_vs_fused_differing_frames\": " + std::to_string(differing);
  }
  st = writeLocalizeJson(out_dir + "/localize.json", bag_path, opt.map_file, metrics, extra);
  if (st.ok()) st = writeLocalizeTrack(out_dir + "/localize_track.png", bag, metrics);
  if (!st.ok()) {
    std::fprintf(stderr, "localize_bench: %s\n", st.toString().c_str());
    return 1;
  }
  std::printf("wrote %s/localize.json and %s/localize_track.png\n", out_dir.c_str(), out_dir.c_str());
  spinner.stop();
  return 0;
}
