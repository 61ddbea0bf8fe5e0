// A seeded synthetic benchmark set with exact ground truth (docs/design.md "Measuring"): tag frames
// swept over distance and viewing angle with random in-plane rotation, blur, noise, lighting,
// partial occlusion and tags clipped by the image border, plus distractor frames that hold no
// tag36h11 tag at all (checkerboards, line grids, text, noise, blobs, tag25h9 tags).
//
// Nothing is stored: makeSyntheticSet() returns only the descriptions (a few hundred bytes a
// frame), and renderFrame() draws one of them when the caller needs it, the same bytes every time.
//
// Layout of the set, in this order:
//  * Tag frames: for every (distance bin, viewing-angle bin) cell, `frames_per_bin` frames of
//    2..6 tag36h11 tags (fewer where they do not fit: at 0.3 m one tag fills the frame), distinct
//    random ids of the code book, non-overlapping, each at a random distance inside the cell's
//    distance bin and a random out-of-plane tilt inside its angle bin. Tilt is the angle between
//    the tag's normal and the line of sight to its centre, about a random axis in the tag's plane;
//    the in-plane rotation is uniform. Every tag's sheet (its white ring) lies at least 3 px inside
//    the image, so its ground truth is `fully_visible`, except for the extra tag of a "clipped"
//    frame, which straddles the border. About one tag frame in five gets an occluder over part
//    of one tag (renderScene marks it `occluded`), one in five an extra clipped tag.
//  * Distractor frames: `distractors_per_kind` frames of each DistractorKind. Every detection of
//    tag36h11 on them is a false positive.
// Every frame draws its own effects: background gray and texture, a lighting gradient (gains
// 0.5 .. 1.3 at the two ends, random direction), Gaussian blur (sigma 0 .. 1.5 px) and noise
// (sigma 0 .. 6 gray levels).
//
// Counting rules for users of the set (the benchmark and test_synthetic_set): a ground-truth tag
// counts for recall when its frame is not a distractor and it is fully_visible and not occluded;
// a detection of an occluded or clipped tag is neither a hit nor a false positive.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "ravven_tag/detection.h"
#include "ravven_tag/sim/scene.h"
#include "ravven_tag/status.h"

namespace ravven_tag {
namespace sim {

enum class DistractorKind {
  kNone,            // a tag frame
  kCheckerboard,    // checkerboards of several square sizes, in perspective
  kLineGrid,        // grids of straight lines, in perspective
  kText,            // many lines of cv::putText text
  kNoise,           // pixel noise and blocky binary noise
  kBlobs,           // random rectangles, nested squares, ellipses
  kFamilyMismatch,  // tag25h9 tags (the detector looks for tag36h11)
};
constexpr int kNumDistractorKinds = 6;  // kCheckerboard .. kFamilyMismatch

const char* distractorKindName(DistractorKind kind);

// Backgrounds with dense, regular edges drawn behind the tags of a tag frame: the floors, walls
// and shelves an indoor drone flies over. Each is seeded by DatasetFrame::pattern_seed.
enum class Clutter {
  kNone,          // the flat (textured) background
  kCheckerFloor,  // a black-and-white checkerboard floor in perspective, receding to the horizon
  kTiledFloor,    // square floor tiles with grout lines, in perspective, to the horizon
  kLineGrid,      // grids of straight lines (sim's kLineGrid distractor)
  kText,          // lines of text (kText)
  kRectangles,    // random rectangles, nested squares, outlines, ellipses (kBlobs)
  kFineTexture,   // high-frequency binary texture, a carpet's (kNoise's blocky variants)
};
constexpr int kNumClutters = 6;  // kCheckerFloor .. kFineTexture
const char* clutterName(Clutter clutter);

struct DatasetSpec {
  uint64_t seed = 1;
  // Tag frames per (distance bin, angle bin) cell: 25 cells, so 25 * frames_per_bin tag frames
  // (fewer when max_distance_m / max_tilt_deg drop cells). The size knob: tests use 1..4, the
  // benchmark more.
  int frames_per_bin = 4;
  // Frames per distractor kind (six kinds).
  int distractors_per_kind = 4;
  double tag_size_m = 0.16;
  // Cells whose bin starts at or beyond these are skipped (a test that only wants 0.3 .. 4 m and
  // tilts below 60 degrees asks for 4.0 and 60.0).
  double max_distance_m = 6.0;
  double max_tilt_deg = 75.0;
  // Tag frames (tag36h11) over each clutter class, per (distance bin, angle bin) cell of the
  // bins above (at most max_distance_m / max_tilt_deg). 0 (default) = none.
  int clutter_frames_per_bin = 0;
  // Tag frames of each other family TagFamily::knownNames() gives (tag16h5 .. tagStandard52h13),
  // per cell; the detectors look for that family on them. 0 (default) = none.
  int family_frames_per_bin = 0;
  // Small and steep tags: frames per cell of the two bins beyond the others, 6-8 m (a 0.16 m
  // tag is 12-16 px at fx 600) at every tilt, and 75-85 degrees at every distance. 0 = none.
  int small_steep_frames_per_bin = 0;
  // Effects on (default) or every frame clean: no blur, noise, texture or lighting gradient.
  bool effects = true;
  // Occluded and clipped extra tags on (default) or off.
  bool occlusion_and_clipping = true;
  CameraModel camera;  // 752x480, fx = fy = 600, (376, 240)
};

// Per tag of a tag frame, parallel to DatasetFrame::scene.tags.
struct DatasetTag {
  double distance_m = 0;         // |tvec|, camera centre to tag centre
  double tilt_deg = 0;           // normal against the line of sight
  double roll_deg = 0;           // in-plane rotation
  int distance_bin = -1;         // index into distanceBinEdges(), -1 outside
  int angle_bin = -1;            // index into angleBinEdges()
  bool occluder_target = false;  // the occluder was placed over this tag
  bool clipped = false;          // placed across the image border on purpose
};

struct DatasetFrame {
  std::string name;  // e.g. "tags_d2_a1_003", "distractor_text_002"
  SceneSpec scene;   // for distractors other than kFamilyMismatch: no tags, only the effects
  bool distractor = false;
  DistractorKind distractor_kind = DistractorKind::kNone;
  uint64_t pattern_seed = 0;  // the distractor pattern's (or the clutter's) own seed
  Clutter clutter = Clutter::kNone;  // tag frames: what lies behind the tags
  std::string family = "tag36h11";   // the family the detectors look for on this frame
  // The cell a tag frame was made for (each of its tags lies inside it); -1 for distractors.
  int distance_bin = -1;
  int angle_bin = -1;
  std::vector<DatasetTag> tags;
  CameraIntrinsics intrinsics;  // the scene's camera (no distortion)
};

// Bin edges: distance [0.3,1) [1,2) [2,3) [3,4) [4,6) [6,8) m; tilt [0,15) .. [60,75) [75,85)
// degrees. The last bin of each is the small-and-steep set's only (DatasetSpec).
const std::vector<double>& distanceBinEdges();
const std::vector<double>& angleBinEdges();
// "0.3-1 m", "15-30 deg".
std::string distanceBinLabel(int bin);
std::string angleBinLabel(int bin);
// The bin holding `value`, -1 outside.
int distanceBinOf(double distance_m);
int angleBinOf(double tilt_deg);

// Deterministic: the same spec gives the same frames on every run and machine (own integer
// PRNG, no std distributions). Invalid sizes (frames_per_bin or distractors_per_kind < 0,
// tag size <= 0) give an empty set.
std::vector<DatasetFrame> makeSyntheticSet(const DatasetSpec& spec);

// Draws one frame: renderScene() for tag and tag25h9 frames (ground truth from it), the
// distractor pattern with the frame's effects for the others (empty ground truth).
Status renderFrame(const DatasetFrame& frame, RenderedScene* out);

}  // namespace sim
}  // namespace ravven_tag
