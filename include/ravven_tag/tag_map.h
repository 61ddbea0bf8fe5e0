// Stage 9 `localize`: the tag map, i.e. which tags exist, how big they are and where they are in
// the `map` frame (docs/design.md "Localize"; the thesis's ch. 1 goal of absolute positioning).
//
// Frames (REP-103):
//  * `map`: the world, z up (any right-handed frame works; the Localizer returns poses in it).
//  * Tag frame, as apriltag_ros (NOT pose.h's tag frame): origin at the tag centre, x to the right
//    and y UP as the tag is read upright, z OUT of the printed face (towards a camera that sees
//    it). pose.h's frame is this one turned 180 degrees about x (toApriltagRosFrame()).
//    Seen from the front, tag upright, size s = edge of the outer black border:
//
//        p[3] (-s/2,+s/2) +-----------------+ p[2] (+s/2,+s/2)
//                         |        ^ y      |
//                         |        |        |
//                         |        O--------> x      z: out of the page, towards you
//                         |                 |
//        p[0] (-s/2,-s/2) +-----------------+ p[1] (+s/2,-s/2)
//
//    p[i] are Detection's corners (detection.h); tagCornersInTagFrame() gives these points.
//  * A bundle's frame: the frame its layout poses are given in (apriltag_ros: usually the master
//    tag's frame). Its pose in `map` is the native format's `pose`, identity in apriltag_ros files.
//
// Two file formats, both YAML, may be mixed in one file (see docs/tag_map.md for examples):
//
//  1. apriltag_ros's tags.yaml, read unchanged:
//       standalone_tags: [{id: 3, size: 0.16, name: 'tag_3'}]            # name optional
//       tag_bundles: [{name: 'board', layout: [{id: 0, size: 0.1, x: 0, y: 0, z: 0,
//                                               qw: 1, qx: 0, qy: 0, qz: 0}, ...]}]
//     As apriltag_ros: layout x, y, z default 0, qw 1, qx, qy, qz 0; quaternions are normalised
//     (after the unit check below); a bundle's frame IS `map` (apriltag_ros files carry no world
//     pose). A standalone tag has no pose: it is known (id, size, name) but cannot localize
//     (MapTag::has_pose false) unless a bundle of the same file places it. An id may be both
//     standalone and in a bundle (apriltag_ros allows it) if both give the same size.
//  2. Native, every pose a `pose: {x, y, z, qw, qx, qy, qz}` map with all seven keys required:
//       frame_id: map                                                  # optional, default "map"
//       tags:    [{id: 3, size: 0.16, name: 'door', pose: {x: .., ..., qz: ..}}]   # name optional
//       bundles: [{name: 'board', pose: {...},                         # the bundle frame in map
//                  layout: [{id: 0, size: 0.1, pose: {...}}, ...]}]     # tags in the bundle frame
//
// A broken file is refused, with an error naming the file, the line, the key and the problem:
// YAML syntax, a missing key, a wrong type (e.g. a string for a size, a map for a list), an
// unknown key (catches typos such as `sise`), id not an integer >= 0, size not finite or <= 0, a
// coordinate not finite, a quaternion whose norm is off 1 by more than kQuaternionNormTolerance,
// an id placed twice (two poses for one tag), a standalone/bundle size mismatch, two bundles with
// one name, or a file without any tag. Example:
//   "maps/room.yaml:12: tag_bundles[0].layout[2].size: must be > 0 (got -0.1)".
#pragma once

#include <array>
#include <string>
#include <vector>

#include "ravven_tag/status.h"

namespace ravven_tag {

// A rigid transform T_a_b (frame b in frame a): p_a = R p_b + t. R row-major.
struct RigidTransform {
  std::array<double, 9> R{1, 0, 0, 0, 1, 0, 0, 0, 1};
  std::array<double, 3> t{};
};

// |norm(q) - 1| above this refuses a map quaternion: values printed with 4 decimals (as
// apriltag_ros's calibration writes them) are off by ~2e-4 at most, a typo by far more.
constexpr double kQuaternionNormTolerance = 1e-3;

struct MapTag {
  int id = -1;
  double size = 0;    // outer black border edge, metres
  std::string name;   // frame name; default "tag_<id>" (as apriltag_ros)
  bool has_pose = false;
  RigidTransform T_map_tag;  // apriltag_ros tag frame in `map` (valid when has_pose)
  std::string bundle;        // the bundle that placed it, empty for a standalone tag
};

struct MapBundle {
  std::string name;
  RigidTransform T_map_bundle;
  std::vector<int> ids;  // its tags, in file order
};

struct TagMap {
  std::string frame_id = "map";
  std::vector<MapTag> tags;  // sorted by id, ids unique
  std::vector<MapBundle> bundles;

  // The tag with this id, or nullptr.
  const MapTag* find(int id) const;
  // Number of tags with a pose (the ones the Localizer can use).
  int localizableCount() const;
};

// Reads a map file (either format above). `out` is replaced only on success.
Status loadTagMap(const std::string& path, TagMap* out);

// The same from YAML text; `source_name` stands for the file in error messages.
Status parseTagMap(const std::string& yaml_text, const std::string& source_name, TagMap* out);

// Corners of a tag of edge `size` in its (apriltag_ros) frame, in Detection's order p[0..3]
// (the picture above): (-s/2,-s/2,0), (+s/2,-s/2,0), (+s/2,+s/2,0), (-s/2,+s/2,0).
std::array<std::array<double, 3>, 4> tagCornersInTagFrame(double size);

// Transform helpers (row-major R).
RigidTransform composeTransforms(const RigidTransform& a_b, const RigidTransform& b_c);  // a_c
RigidTransform invertTransform(const RigidTransform& a_b);                               // b_a
// From a translation and a unit quaternion (w, x, y, z); the quaternion is normalised.
RigidTransform transformFromQuaternion(double x, double y, double z, double qw, double qx, double qy,
                                       double qz);

}  // namespace ravven_tag
