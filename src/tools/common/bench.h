// The `bench` tool: the fused ravven Detector against AprilTag 3 (libapriltag, decimate 1 and 2,
// one thread, refine_edges on) on the same frames in one run (docs/design.md "Measuring"):
//  * the seeded synthetic set of sim/dataset.h with exact ground truth: per-stage time table
//    (as thesis Table 5.22), mean and p99 frame time, recall per distance and viewing-angle bin,
//    false positives, corner RMS, pose error, and the ratios ravven / AprilTag 3;
//  * the peer photos (the repository's test/data/*/*.jpg|png, and the GPL-2 ViSP photo, which
//    the repository does not hold, only from --visp DIR or RAVVEN_VISP_DIR): detections of each
//    detector, and for apriltag-test/ the corner error against AprilTag 3's own expected files;
//  * with --callgrind, instructions per frame of Detector::detect and apriltag_detector_detect
//    (valgrind --tool=callgrind --toggle-collect=..., the tool re-executing itself per detector
//    on 5 fixed frames);
//  * with --out DIR, DIR/bench.png (recall against distance and angle, stage times; drawn with
//    OpenCV) and DIR/bench.json (every number).
//
//   bench [--frames-per-bin N] [--distractors-per-kind N] [--seed S] [--peer DIR | --no-peer]
//         [--visp DIR] [--out DIR] [--callgrind] [--quick]
//
// Matching rule: a counted ground-truth tag (sim/dataset.h: not occluded, fully visible, not on
// a distractor frame) is found when a detection of the same family and id has all 4 corners
// within kMatchTolerancePx of the ground truth, in the same cyclic order or another (counted
// separately: the pose is then turned by a multiple of 90 degrees). A detection is a false
// positive when it is on a distractor frame, or when it is near no ground-truth tag of its id
// (its centre outside the tag's corner box grown by a quarter of its size), or a second one of a
// found tag. A detection near a counted tag of its id but beyond the tolerance is "mislocated"
// (a miss, not a false positive); one near an occluded or clipped tag is ignored.
#pragma once

#include <functional>
#include <ostream>
#include <string>
#include <vector>

#include "ravven_tag/detection.h"
#include "ravven_tag/detector.h"
#include "ravven_tag/sim/dataset.h"
#include "ravven_tag/status.h"

namespace ravven_tag {
namespace tools {

constexpr double kMatchTolerancePx = 2.0;

// One counted ground-truth tag, as one detector saw it.
struct TagOutcome {
  int frame = 0;  // index into BenchResult::frames
  int tag = 0;    // index into the frame's ground truth
  int id = 0;
  double distance_m = 0;
  double tilt_deg = 0;
  int distance_bin = -1;
  int angle_bin = -1;
  bool found = false;
  bool order_differs = false;      // found with the corners in another cyclic order
  double max_corner_error_px = 0;  // found: worst of the 4 corners (in the matching order)
  double corner_sq_sum_px2 = 0;    // found: sum of the 4 squared corner errors
  bool pose_ok = false;
  double rotation_error_deg = 0;
  double translation_error_m = 0;
  double translation_error_pct = 0;  // of the true distance
};

struct FalsePositive {
  int frame = 0;
  int id = 0;
  Point2d centre;
  std::string why;  // "distractor", "unmatched", "duplicate"
};

struct StageTime {
  std::string stage;
  double ms_sum = 0;
};

struct DetectorRun {
  std::string name;  // "ravven", "apriltag3_dec1", "apriltag3_dec2"
  std::vector<TagOutcome> tags;
  std::vector<FalsePositive> false_positives;
  int mislocated = 0;
  int excluded_detections = 0;    // detections of occluded or clipped tags (ignored)
  std::vector<double> frame_ms;   // wall time of the detector call, per frame
  std::vector<StageTime> stages;  // ravven: summed per-stage times; empty for AprilTag 3
};

struct BenchConfig {
  sim::DatasetSpec dataset;
  bool run_ravven = true;
  // ravven's options (the default_tag_size_m is the dataset's); `bench --symmetric-kirsch` sets
  // front_end.kirsch.symmetric.
  DetectorOptions ravven_options;
  std::vector<float> apriltag3_decimates = {1.0f, 2.0f};
  // Receives "[bench] i/n frames" lines about every 5 %; null = quiet.
  std::ostream* progress = nullptr;
};

struct BenchResult {
  std::vector<sim::DatasetFrame> frames;
  std::vector<DetectorRun> runs;  // ravven (when run) first, then AprilTag 3 per decimate
  int tag_frames = 0;
  int distractor_frames = 0;
  int counted_tags = 0;
  int excluded_tags = 0;  // occluded or clipped
  double render_ms_sum = 0;
};

// Renders every frame of config.dataset once and runs every detector on it. Errors: an empty
// set, a detector that cannot be created, a render or detect failure (with the frame's name).
Status runSyntheticBench(const BenchConfig& config, BenchResult* result);

struct Summary {
  int counted = 0;
  int found = 0;
  double recall = 0;
  int order_differs = 0;
  double corner_rms_px = 0;
  int poses = 0;
  double rotation_mean_deg = 0, rotation_median_deg = 0;
  double translation_mean_m = 0, translation_median_m = 0, translation_mean_pct = 0;
};

// Aggregates of one detector's outcomes, over those passing `filter` (all when empty).
Summary summarize(const DetectorRun& run,
                  const std::function<bool(const TagOutcome&)>& filter = {});
// False positives on distractor frames / on tag frames.
int distractorFalsePositives(const DetectorRun& run);
int tagFrameFalsePositives(const DetectorRun& run);

// argv[0] is the program name. Exit status 0 on success, 1 on a failed run, 2 on bad arguments
// (one line on `err`). Never throws.
int runBenchTool(int argc, char** argv, std::ostream& out, std::ostream& err);

}  // namespace tools
}  // namespace ravven_tag
