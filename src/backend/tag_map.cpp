// Stage 9 `localize`: the tag map loader (include/ravven_tag/tag_map.h, docs/tag_map.md).
//
// yaml-cpp does the YAML; everything after that (types, ranges, unknown keys, ids placed twice)
// is checked here, one node at a time, so that the first problem found is reported with the
// file, the line, the key path (e.g. `tag_bundles[0].layout[2].size`) and what is wrong with it.
// Nothing throws out of this file: yaml-cpp's exceptions end at parseTagMap.
#include "ravven_tag/tag_map.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include <Eigen/Dense>
#include <yaml-cpp/yaml.h>

namespace ravven_tag {
namespace {

// Where an id was first listed, for the "listed twice" messages and the standalone/bundle merge.
struct Placement {
  std::string where;  // key path and line, e.g. "standalone_tags[0] (line 3)"
  double size = 0;
  bool has_pose = false;
  size_t index = 0;  // into the tag list being built
};

std::string formatDouble(double v) {
  std::ostringstream s;
  s.precision(10);
  s << v;
  return s.str();
}

class MapParser {
 public:
  explicit MapParser(std::string source) : source_(std::move(source)) {}

  Status parse(const YAML::Node& root, TagMap* out);

 private:
  int lineOf(const YAML::Node& node) const {
    const YAML::Mark m = node.Mark();
    return m.is_null() ? 0 : m.line + 1;
  }
  Status fail(const YAML::Node& node, const std::string& path, const std::string& problem) const {
    std::ostringstream s;
    s << source_;
    const int line = lineOf(node);
    if (line > 0) s << ":" << line;
    s << ": " << (path.empty() ? std::string("(top level)") : path) << ": " << problem;
    return Status::Error(StatusCode::kInvalidArgument, s.str());
  }
  std::string where(const YAML::Node& node, const std::string& path) const {
    const int line = lineOf(node);
    return line > 0 ? path + " (line " + std::to_string(line) + ")" : path;
  }

  Status checkMap(const YAML::Node& node, const std::string& path) const;
  Status checkKeys(const YAML::Node& map, const std::string& path,
                   const std::vector<std::string>& allowed) const;
  Status requireKey(const YAML::Node& map, const std::string& path, const char* key) const;
  Status readInt(const YAML::Node& map, const std::string& path, const char* key, int* v) const;
  Status readDouble(const YAML::Node& map, const std::string& path, const char* key, double* v) const;
  Status readString(const YAML::Node& map, const std::string& path, const char* key, std::string* v) const;
  Status readSequence(const YAML::Node& map, const std::string& path, const char* key, bool required,
                      YAML::Node* seq) const;
  Status readId(const YAML::Node& map, const std::string& path, int* id) const;
  Status readSize(const YAML::Node& map, const std::string& path, double* size) const;
  Status makePose(const YAML::Node& node, const std::string& path, double x, double y, double z,
                  double qw, double qx, double qy, double qz, RigidTransform* T) const;
  Status readPoseMap(const YAML::Node& parent, const std::string& path, RigidTransform* T) const;
  Status readFlatPose(const YAML::Node& entry, const std::string& path, RigidTransform* T) const;
  Status addTag(const YAML::Node& entry, const std::string& path, MapTag tag);
  Status addBundleName(const YAML::Node& node, const std::string& path, const std::string& name);

  std::string source_;
  std::vector<MapTag> tags_;
  std::map<int, Placement> placed_;
  std::map<std::string, std::string> bundle_names_;
};

Status MapParser::checkMap(const YAML::Node& node, const std::string& path) const {
  if (!node.IsMap()) return fail(node, path, "must be a map ({key: value, ...})");
  return Status::Ok();
}

Status MapParser::checkKeys(const YAML::Node& map, const std::string& path,
                            const std::vector<std::string>& allowed) const {
  std::set<std::string> seen;
  for (const auto& kv : map) {
    if (!kv.first.IsScalar()) return fail(kv.first, path, "keys must be plain names");
    const std::string key = kv.first.Scalar();
    const std::string key_path = path.empty() ? key : path + "." + key;
    if (!seen.insert(key).second) return fail(kv.first, key_path, "key given twice");
    if (std::find(allowed.begin(), allowed.end(), key) == allowed.end()) {
      std::string list;
      for (const std::string& a : allowed) list += (list.empty() ? "" : ", ") + a;
      return fail(kv.first, key_path, "unknown key (expected one of: " + list + ")");
    }
  }
  return Status::Ok();
}

Status MapParser::requireKey(const YAML::Node& map, const std::string& path, const char* key) const {
  if (!map[key]) return fail(map, path + "." + key, "missing key");
  return Status::Ok();
}

Status MapParser::readInt(const YAML::Node& map, const std::string& path, const char* key, int* v) const {
  const std::string p = path + "." + key;
  Status s = requireKey(map, path, key);
  if (!s.ok()) return s;
  const YAML::Node n = map[key];
  long long value = 0;
  if (!n.IsScalar() || !YAML::convert<long long>::decode(n, value)) {
    return fail(n, p, "must be an integer (got '" + (n.IsScalar() ? n.Scalar() : std::string("non-scalar")) + "')");
  }
  if (value < 0 || value > 1000000000LL) return fail(n, p, "must be >= 0 and <= 1e9 (got " + n.Scalar() + ")");
  *v = static_cast<int>(value);
  return Status::Ok();
}

Status MapParser::readDouble(const YAML::Node& map, const std::string& path, const char* key,
                             double* v) const {
  const std::string p = path + "." + key;
  Status s = requireKey(map, path, key);
  if (!s.ok()) return s;
  const YAML::Node n = map[key];
  double value = 0;
  if (!n.IsScalar() || !YAML::convert<double>::decode(n, value)) {
    return fail(n, p, "must be a number (got '" + (n.IsScalar() ? n.Scalar() : std::string("non-scalar")) + "')");
  }
  if (!std::isfinite(value)) return fail(n, p, "must be finite (got " + n.Scalar() + ")");
  *v = value;
  return Status::Ok();
}

Status MapParser::readString(const YAML::Node& map, const std::string& path, const char* key,
                             std::string* v) const {
  const YAML::Node n = map[key];
  const std::string p = path + "." + key;
  if (!n.IsScalar()) return fail(n, p, "must be a string");
  if (n.Scalar().empty()) return fail(n, p, "must not be empty");
  *v = n.Scalar();
  return Status::Ok();
}

Status MapParser::readSequence(const YAML::Node& map, const std::string& path, const char* key,
                               bool required, YAML::Node* seq) const {
  const std::string p = path.empty() ? key : path + "." + key;
  const YAML::Node n = map[key];
  if (!n) {
    if (required) return fail(map, p, "missing key");
    *seq = YAML::Node(YAML::NodeType::Sequence);
    return Status::Ok();
  }
  // `standalone_tags:` with every entry commented out reads as null: an empty list.
  if (n.IsNull()) {
    *seq = YAML::Node(YAML::NodeType::Sequence);
    return Status::Ok();
  }
  if (!n.IsSequence()) return fail(n, p, "must be a list ([...] or '- ' entries)");
  *seq = n;
  return Status::Ok();
}

Status MapParser::readId(const YAML::Node& map, const std::string& path, int* id) const {
  return readInt(map, path, "id", id);
}

Status MapParser::readSize(const YAML::Node& map, const std::string& path, double* size) const {
  Status s = readDouble(map, path, "size", size);
  if (!s.ok()) return s;
  if (!(*size > 0)) return fail(map["size"], path + ".size", "must be > 0 (got " + formatDouble(*size) + ")");
  return Status::Ok();
}

Status MapParser::makePose(const YAML::Node& node, const std::string& path, double x, double y, double z,
                           double qw, double qx, double qy, double qz, RigidTransform* T) const {
  const double norm = std::sqrt(qw * qw + qx * qx + qy * qy + qz * qz);
  if (!(std::fabs(norm - 1.0) <= kQuaternionNormTolerance)) {
    return fail(node, path, "quaternion (qw, qx, qy, qz) is not a unit quaternion (norm " + formatDouble(norm) +
                                ")");
  }
  *T = transformFromQuaternion(x, y, z, qw, qx, qy, qz);
  return Status::Ok();
}

Status MapParser::readPoseMap(const YAML::Node& parent, const std::string& path, RigidTransform* T) const {
  Status s = requireKey(parent, path, "pose");
  if (!s.ok()) return s;
  const YAML::Node pose = parent["pose"];
  const std::string p = path + ".pose";
  if (!(s = checkMap(pose, p)).ok()) return s;
  if (!(s = checkKeys(pose, p, {"x", "y", "z", "qw", "qx", "qy", "qz"})).ok()) return s;
  double v[7];
  const char* keys[7] = {"x", "y", "z", "qw", "qx", "qy", "qz"};
  for (int i = 0; i < 7; ++i) {
    if (!(s = readDouble(pose, p, keys[i], &v[i])).ok()) return s;
  }
  return makePose(pose, p, v[0], v[1], v[2], v[3], v[4], v[5], v[6], T);
}

// apriltag_ros's layout entry: the pose keys sit beside id and size, each with a default.
Status MapParser::readFlatPose(const YAML::Node& entry, const std::string& path, RigidTransform* T) const {
  const char* keys[7] = {"x", "y", "z", "qw", "qx", "qy", "qz"};
  double v[7] = {0, 0, 0, 1, 0, 0, 0};
  for (int i = 0; i < 7; ++i) {
    if (!entry[keys[i]]) continue;
    Status s = readDouble(entry, path, keys[i], &v[i]);
    if (!s.ok()) return s;
  }
  return makePose(entry, path, v[0], v[1], v[2], v[3], v[4], v[5], v[6], T);
}

// One tag entry, with or without a pose; an id may be listed once without a pose (apriltag_ros's
// standalone_tags) and once with one, if the sizes agree.
Status MapParser::addTag(const YAML::Node& entry, const std::string& path, MapTag tag) {
  const std::string here = where(entry, path);
  auto it = placed_.find(tag.id);
  if (it == placed_.end()) {
    if (tag.name.empty()) tag.name = "tag_" + std::to_string(tag.id);
    placed_[tag.id] = Placement{here, tag.size, tag.has_pose, tags_.size()};
    tags_.push_back(std::move(tag));
    return Status::Ok();
  }
  Placement& first = it->second;
  const std::string id_path = path + ".id";
  if (first.has_pose && tag.has_pose) {
    return fail(entry["id"], id_path, "id " + std::to_string(tag.id) + " is placed twice (first at " +
                                          first.where + ")");
  }
  if (!first.has_pose && !tag.has_pose) {
    return fail(entry["id"], id_path, "id " + std::to_string(tag.id) + " is listed twice (first at " +
                                          first.where + ")");
  }
  if (first.size != tag.size) {
    return fail(entry["size"], path + ".size", "size " + formatDouble(tag.size) + " of id " +
                                                   std::to_string(tag.id) + " differs from " +
                                                   formatDouble(first.size) + " at " + first.where);
  }
  MapTag& merged = tags_[first.index];
  if (tag.has_pose) {
    // The standalone entry gave the name; this one gives the pose.
    merged.has_pose = true;
    merged.T_map_tag = tag.T_map_tag;
    merged.bundle = tag.bundle;
    first.has_pose = true;
    first.where = here;
  }
  return Status::Ok();
}

Status MapParser::addBundleName(const YAML::Node& node, const std::string& path, const std::string& name) {
  auto it = bundle_names_.find(name);
  if (it != bundle_names_.end()) {
    return fail(node, path, "bundle name '" + name + "' is used twice (first at " + it->second + ")");
  }
  bundle_names_[name] = where(node, path);
  return Status::Ok();
}

Status MapParser::parse(const YAML::Node& root, TagMap* out) {
  if (!root || root.IsNull()) return fail(root, "", "empty file: no tags");
  Status s = checkMap(root, "");
  if (!s.ok()) return s;
  if (!(s = checkKeys(root, "", {"frame_id", "standalone_tags", "tag_bundles", "tags", "bundles"})).ok()) {
    return s;
  }
  TagMap map;
  if (root["frame_id"]) {
    if (!(s = readString(root, "", "frame_id", &map.frame_id)).ok()) return s;
  }

  // apriltag_ros: standalone tags, id and size only.
  YAML::Node seq;
  if (!(s = readSequence(root, "", "standalone_tags", false, &seq)).ok()) return s;
  for (size_t i = 0; i < seq.size(); ++i) {
    const YAML::Node e = seq[i];
    const std::string p = "standalone_tags[" + std::to_string(i) + "]";
    MapTag tag;
    if (!(s = checkMap(e, p)).ok() || !(s = checkKeys(e, p, {"id", "size", "name"})).ok() ||
        !(s = readId(e, p, &tag.id)).ok() || !(s = readSize(e, p, &tag.size)).ok()) {
      return s;
    }
    if (e["name"] && !(s = readString(e, p, "name", &tag.name)).ok()) return s;
    if (!(s = addTag(e, p, tag)).ok()) return s;
  }

  // Native: tags with their pose in map.
  if (!(s = readSequence(root, "", "tags", false, &seq)).ok()) return s;
  for (size_t i = 0; i < seq.size(); ++i) {
    const YAML::Node e = seq[i];
    const std::string p = "tags[" + std::to_string(i) + "]";
    MapTag tag;
    tag.has_pose = true;
    if (!(s = checkMap(e, p)).ok() || !(s = checkKeys(e, p, {"id", "size", "name", "pose"})).ok() ||
        !(s = readId(e, p, &tag.id)).ok() || !(s = readSize(e, p, &tag.size)).ok()) {
      return s;
    }
    if (e["name"] && !(s = readString(e, p, "name", &tag.name)).ok()) return s;
    if (!(s = readPoseMap(e, p, &tag.T_map_tag)).ok()) return s;
    if (!(s = addTag(e, p, tag)).ok()) return s;
  }

  // apriltag_ros bundles (frame = map) and native bundles (with their pose in map).
  for (const bool native : {false, true}) {
    const char* list_key = native ? "bundles" : "tag_bundles";
    if (!(s = readSequence(root, "", list_key, false, &seq)).ok()) return s;
    for (size_t i = 0; i < seq.size(); ++i) {
      const YAML::Node b = seq[i];
      const std::string p = std::string(list_key) + "[" + std::to_string(i) + "]";
      if (!(s = checkMap(b, p)).ok()) return s;
      if (native) {
        s = checkKeys(b, p, {"name", "pose", "layout"});
      } else {
        s = checkKeys(b, p, {"name", "layout"});
      }
      if (!s.ok()) return s;
      MapBundle bundle;
      if (b["name"]) {
        if (!(s = readString(b, p, "name", &bundle.name)).ok()) return s;
      } else if (native) {
        return fail(b, p + ".name", "missing key");
      } else {
        bundle.name = "bundle_" + std::to_string(i);  // apriltag_ros's default
      }
      if (!(s = addBundleName(b, p, bundle.name)).ok()) return s;
      if (native && !(s = readPoseMap(b, p, &bundle.T_map_bundle)).ok()) return s;
      YAML::Node layout;
      if (!(s = readSequence(b, p, "layout", true, &layout)).ok()) return s;
      if (layout.size() == 0) return fail(b["layout"], p + ".layout", "a bundle needs at least one tag");
      for (size_t j = 0; j < layout.size(); ++j) {
        const YAML::Node e = layout[j];
        const std::string q = p + ".layout[" + std::to_string(j) + "]";
        MapTag tag;
        tag.has_pose = true;
        tag.bundle = bundle.name;
        if (!(s = checkMap(e, q)).ok()) return s;
        if (native) {
          s = checkKeys(e, q, {"id", "size", "name", "pose"});
        } else {
          s = checkKeys(e, q, {"id", "size", "x", "y", "z", "qw", "qx", "qy", "qz"});
        }
        if (!s.ok() || !(s = readId(e, q, &tag.id)).ok() || !(s = readSize(e, q, &tag.size)).ok()) return s;
        RigidTransform T_bundle_tag;
        if (native) {
          if (e["name"] && !(s = readString(e, q, "name", &tag.name)).ok()) return s;
          s = readPoseMap(e, q, &T_bundle_tag);
        } else {
          s = readFlatPose(e, q, &T_bundle_tag);
        }
        if (!s.ok()) return s;
        tag.T_map_tag = composeTransforms(bundle.T_map_bundle, T_bundle_tag);
        bundle.ids.push_back(tag.id);
        if (!(s = addTag(e, q, tag)).ok()) return s;
      }
      map.bundles.push_back(std::move(bundle));
    }
  }

  if (tags_.empty()) return fail(root, "", "no tags (standalone_tags, tags, tag_bundles and bundles are all empty)");
  map.tags = std::move(tags_);
  std::sort(map.tags.begin(), map.tags.end(), [](const MapTag& a, const MapTag& b) { return a.id < b.id; });
  *out = std::move(map);
  return Status::Ok();
}

}  // namespace

const MapTag* TagMap::find(int id) const {
  auto it = std::lower_bound(tags.begin(), tags.end(), id, [](const MapTag& t, int v) { return t.id < v; });
  return it != tags.end() && it->id == id ? &*it : nullptr;
}

int TagMap::localizableCount() const {
  return static_cast<int>(std::count_if(tags.begin(), tags.end(), [](const MapTag& t) { return t.has_pose; }));
}

Status parseTagMap(const std::string& yaml_text, const std::string& source_name, TagMap* out) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "parseTagMap: null output");
  try {
    const YAML::Node root = YAML::Load(yaml_text);
    MapParser parser(source_name);
    return parser.parse(root, out);
  } catch (const YAML::Exception& e) {
    std::ostringstream s;
    s << source_name;
    if (!e.mark.is_null()) s << ":" << e.mark.line + 1;
    s << ": YAML syntax error: " << e.msg;
    return Status::Error(StatusCode::kInvalidArgument, s.str());
  } catch (const std::exception& e) {
    return Status::Error(StatusCode::kInvalidArgument, source_name + ": " + e.what());
  }
}

Status loadTagMap(const std::string& path, TagMap* out) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "loadTagMap: null output");
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::Error(StatusCode::kInvalidArgument, path + ": cannot open the tag map file");
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return Status::Error(StatusCode::kInvalidArgument, path + ": read error");
  return parseTagMap(text.str(), path, out);
}

std::array<std::array<double, 3>, 4> tagCornersInTagFrame(double size) {
  const double h = 0.5 * size;
  return {{{-h, -h, 0.0}, {h, -h, 0.0}, {h, h, 0.0}, {-h, h, 0.0}}};
}

RigidTransform composeTransforms(const RigidTransform& a_b, const RigidTransform& b_c) {
  RigidTransform a_c;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      double v = 0;
      for (int k = 0; k < 3; ++k) v += a_b.R[static_cast<size_t>(3 * r + k)] * b_c.R[static_cast<size_t>(3 * k + c)];
      a_c.R[static_cast<size_t>(3 * r + c)] = v;
    }
    double v = a_b.t[static_cast<size_t>(r)];
    for (int k = 0; k < 3; ++k) v += a_b.R[static_cast<size_t>(3 * r + k)] * b_c.t[static_cast<size_t>(k)];
    a_c.t[static_cast<size_t>(r)] = v;
  }
  return a_c;
}

RigidTransform invertTransform(const RigidTransform& a_b) {
  RigidTransform b_a;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) b_a.R[static_cast<size_t>(3 * r + c)] = a_b.R[static_cast<size_t>(3 * c + r)];
  }
  for (int r = 0; r < 3; ++r) {
    double v = 0;
    for (int k = 0; k < 3; ++k) v -= b_a.R[static_cast<size_t>(3 * r + k)] * a_b.t[static_cast<size_t>(k)];
    b_a.t[static_cast<size_t>(r)] = v;
  }
  return b_a;
}

RigidTransform transformFromQuaternion(double x, double y, double z, double qw, double qx, double qy,
                                       double qz) {
  Eigen::Quaterniond q(qw, qx, qy, qz);
  q.normalize();
  const Eigen::Matrix3d R = q.toRotationMatrix();
  RigidTransform T;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) T.R[static_cast<size_t>(3 * r + c)] = R(r, c);
  }
  T.t = {x, y, z};
  return T;
}

}  // namespace ravven_tag
