// Tests of the tag map loader of stage 9 `localize` (include/ravven_tag/tag_map.h,
// docs/tag_map.md): apriltag_ros's tags.yaml read unchanged, the native format, and every
// malformed-map case refused with an error naming the file, the line, the key and the problem.
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "ravven_tag/tag_map.h"

namespace ravven_tag {
namespace {

Eigen::Matrix3d toEigen(const std::array<double, 9>& R) {
  Eigen::Matrix3d m;
  m << R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8];
  return m;
}

double angleBetween(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a * b.transpose()).angle();
}

TEST(TagMap, ReadsApriltagRosTagsYamlUnchanged) {
  const std::string path = std::string(RAVVEN_SOURCE_DIR) + "/test/data/tags_apriltag_ros.yaml";
  TagMap map;
  const Status st = loadTagMap(path, &map);
  ASSERT_TRUE(st.ok()) << st.toString();
  EXPECT_EQ(map.frame_id, "map");
  ASSERT_EQ(map.tags.size(), 6u);
  std::vector<int> ids;
  for (const MapTag& t : map.tags) ids.push_back(t.id);
  EXPECT_EQ(ids, (std::vector<int>{4, 5, 6, 7, 10, 11}));
  EXPECT_EQ(map.localizableCount(), 4);

  // Standalone tags: id, size, name (default tag_<id>), no pose.
  const MapTag* a = map.find(10);
  ASSERT_NE(a, nullptr);
  EXPECT_EQ(a->name, "a");
  EXPECT_DOUBLE_EQ(a->size, 0.05);
  EXPECT_FALSE(a->has_pose);
  ASSERT_NE(map.find(11), nullptr);
  EXPECT_EQ(map.find(11)->name, "tag_11");
  EXPECT_FALSE(map.find(11)->has_pose);
  EXPECT_EQ(map.find(3), nullptr);

  // Tag 5: standalone (its name) and in the bundle (its pose).
  const MapTag* t5 = map.find(5);
  ASSERT_NE(t5, nullptr);
  EXPECT_TRUE(t5->has_pose);
  EXPECT_EQ(t5->name, "tag_5");
  EXPECT_EQ(t5->bundle, "my_bundle");
  EXPECT_NEAR(t5->T_map_tag.t[0], 0.1, 1e-12);

  // Tag 6: 90 degrees about z (qw = qz = 0.7071, normalised), at (0, -0.1, 0.02).
  const MapTag* t6 = map.find(6);
  ASSERT_NE(t6, nullptr);
  const Eigen::Matrix3d Rz90 = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  EXPECT_LT(angleBetween(toEigen(t6->T_map_tag.R), Rz90), 1e-9);
  EXPECT_NEAR(t6->T_map_tag.t[1], -0.1, 1e-12);
  EXPECT_NEAR(t6->T_map_tag.t[2], 0.02, 1e-12);

  // Tag 7: apriltag_ros's defaults for the keys it leaves out.
  const MapTag* t7 = map.find(7);
  ASSERT_NE(t7, nullptr);
  EXPECT_DOUBLE_EQ(t7->size, 0.08);
  EXPECT_LT(angleBetween(toEigen(t7->T_map_tag.R), Eigen::Matrix3d::Identity()), 1e-12);
  EXPECT_NEAR(t7->T_map_tag.t[0], -0.12, 1e-12);
  EXPECT_NEAR(t7->T_map_tag.t[1], 0.0, 1e-12);

  ASSERT_EQ(map.bundles.size(), 1u);
  EXPECT_EQ(map.bundles[0].name, "my_bundle");
  EXPECT_EQ(map.bundles[0].ids, (std::vector<int>{4, 5, 6, 7}));
}

TEST(TagMap, ReadsTheNativeFormat) {
  const std::string text = R"(
frame_id: world
tags:
  - {id: 1, size: 0.2, name: door, pose: {x: 1, y: 2, z: 3, qw: 1, qx: 0, qy: 0, qz: 0}}
bundles:
  - name: floor
    pose: {x: 10, y: 0, z: 0, qw: 0.70710678, qx: 0, qy: 0, qz: 0.70710678}
    layout:
      - {id: 2, size: 0.1, pose: {x: 1, y: 0, z: 0, qw: 1, qx: 0, qy: 0, qz: 0}}
      - {id: 3, size: 0.1, name: corner, pose: {x: 0, y: 1, z: 0, qw: 1, qx: 0, qy: 0, qz: 0}}
)";
  TagMap map;
  const Status st = parseTagMap(text, "native.yaml", &map);
  ASSERT_TRUE(st.ok()) << st.toString();
  EXPECT_EQ(map.frame_id, "world");
  ASSERT_EQ(map.tags.size(), 3u);
  EXPECT_EQ(map.localizableCount(), 3);
  EXPECT_EQ(map.find(1)->name, "door");
  EXPECT_EQ(map.find(1)->bundle, "");
  EXPECT_NEAR(map.find(1)->T_map_tag.t[2], 3.0, 1e-12);
  EXPECT_EQ(map.find(3)->name, "corner");
  // The bundle frame is turned 90 degrees about z and shifted by 10 m in x: its +x tag lands at
  // (10, 1, 0), its +y tag at (9, 0, 0).
  const MapTag* t2 = map.find(2);
  EXPECT_NEAR(t2->T_map_tag.t[0], 10.0, 1e-7);
  EXPECT_NEAR(t2->T_map_tag.t[1], 1.0, 1e-7);
  const MapTag* t3 = map.find(3);
  EXPECT_NEAR(t3->T_map_tag.t[0], 9.0, 1e-7);
  EXPECT_NEAR(t3->T_map_tag.t[1], 0.0, 1e-7);
  ASSERT_EQ(map.bundles.size(), 1u);
  EXPECT_NEAR(map.bundles[0].T_map_bundle.t[0], 10.0, 1e-12);
}

TEST(TagMap, DocsWallExampleFacesIntoTheRoom) {
  // docs/tag_map.md: a tag on the x = 4 wall facing -x, upright: x_tag = -y_map, y_tag = z_map,
  // z_tag = -x_map.
  TagMap map;
  ASSERT_TRUE(parseTagMap("tags: [{id: 3, size: 0.16, pose: {x: 4.0, y: 1.0, z: 1.5, qw: 0.5, qx: 0.5, qy: -0.5, "
                          "qz: -0.5}}]",
                          "docs", &map)
                  .ok());
  const Eigen::Matrix3d R = toEigen(map.find(3)->T_map_tag.R);
  EXPECT_LT((R.col(0) - Eigen::Vector3d(0, -1, 0)).norm(), 1e-12);
  EXPECT_LT((R.col(1) - Eigen::Vector3d(0, 0, 1)).norm(), 1e-12);
  EXPECT_LT((R.col(2) - Eigen::Vector3d(-1, 0, 0)).norm(), 1e-12);
}

TEST(TagMap, EmptyListsAndNullListsAreEmpty) {
  TagMap map;
  const Status st = parseTagMap("standalone_tags:\n  [\n  ]\ntag_bundles:\ntags:\n  - {id: 0, size: 0.1, pose: "
                                "{x: 0, y: 0, z: 0, qw: 1, qx: 0, qy: 0, qz: 0}}\n",
                                "lists.yaml", &map);
  ASSERT_TRUE(st.ok()) << st.toString();
  EXPECT_EQ(map.tags.size(), 1u);
}

struct BadCase {
  const char* what;
  std::string yaml;
  std::vector<std::string> expected;  // substrings of the error message
};

TEST(TagMap, EveryMalformedMapGetsItsNamedError) {
  const char* kPose = "{x: 0, y: 0, z: 0, qw: 1, qx: 0, qy: 0, qz: 0}";
  const std::string pose(kPose);
  const std::vector<BadCase> cases = {
      {"id twice", "standalone_tags:\n  - {id: 1, size: 0.1}\n  - {id: 1, size: 0.1}\n",
       {"bad.yaml:3:", "standalone_tags[1].id", "listed twice", "standalone_tags[0] (line 2)"}},
      {"id placed twice",
       "tag_bundles:\n  - name: a\n    layout: [{id: 1, size: 0.1}]\n  - name: b\n    layout: [{id: 1, size: 0.1}]\n",
       {"tag_bundles[1].layout[0].id", "placed twice", "tag_bundles[0].layout[0]"}},
      {"id in tags and a bundle",
       "tags: [{id: 2, size: 0.1, pose: {x: 0, y: 0, z: 0, qw: 1, qx: 0, qy: 0, qz: 0}}]\n"
       "tag_bundles: [{name: a, layout: [{id: 2, size: 0.1}]}]\n",
       {"tag_bundles[0].layout[0].id", "placed twice"}},
      {"size zero", "standalone_tags:\n  - {id: 1, size: 0.0}\n", {"bad.yaml:2:", "standalone_tags[0].size", "must be > 0"}},
      {"size negative", "tag_bundles: [{name: a, layout: [{id: 1, size: -0.1}]}]\n",
       {"tag_bundles[0].layout[0].size", "must be > 0 (got -0.1)"}},
      {"non-unit quaternion", "tag_bundles: [{name: a, layout: [{id: 1, size: 0.1, qw: 1, qz: 0.5}]}]\n",
       {"tag_bundles[0].layout[0]", "not a unit quaternion", "norm 1.118"}},
      {"non-unit native quaternion",
       "tags: [{id: 1, size: 0.1, pose: {x: 0, y: 0, z: 0, qw: 0.9, qx: 0, qy: 0, qz: 0}}]\n",
       {"tags[0].pose", "not a unit quaternion"}},
      {"missing size", "standalone_tags:\n  - {id: 1}\n", {"standalone_tags[0].size", "missing key"}},
      {"missing id", "tag_bundles: [{name: a, layout: [{size: 0.1}]}]\n", {"tag_bundles[0].layout[0].id", "missing key"}},
      {"missing layout", "tag_bundles: [{name: a}]\n", {"tag_bundles[0].layout", "missing key"}},
      {"missing pose", "tags: [{id: 1, size: 0.1}]\n", {"tags[0].pose", "missing key"}},
      {"missing pose key", "tags: [{id: 1, size: 0.1, pose: {x: 0, y: 0, z: 0, qw: 1, qx: 0, qy: 0}}]\n",
       {"tags[0].pose.qz", "missing key"}},
      {"missing bundle pose", "bundles: [{name: b, layout: [{id: 1, size: 0.1, pose: " + pose + "}]}]\n",
       {"bundles[0].pose", "missing key"}},
      {"missing native bundle name", "bundles: [{pose: " + pose + ", layout: [{id: 1, size: 0.1, pose: " + pose + "}]}]\n",
       {"bundles[0].name", "missing key"}},
      {"size a string", "standalone_tags: [{id: 1, size: big}]\n", {"standalone_tags[0].size", "must be a number", "big"}},
      {"id not an integer", "standalone_tags: [{id: 1.5, size: 0.1}]\n", {"standalone_tags[0].id", "must be an integer"}},
      {"id negative", "standalone_tags: [{id: -3, size: 0.1}]\n", {"standalone_tags[0].id", "must be >= 0"}},
      {"id a list", "standalone_tags: [{id: [1], size: 0.1}]\n", {"standalone_tags[0].id", "must be an integer"}},
      {"list is a map", "tag_bundles: {name: a}\n", {"tag_bundles", "must be a list"}},
      {"entry is a scalar", "standalone_tags: [3]\n", {"standalone_tags[0]", "must be a map"}},
      {"pose is a list", "tags: [{id: 1, size: 0.1, pose: [0, 0, 0]}]\n", {"tags[0].pose", "must be a map"}},
      {"name is a map", "standalone_tags: [{id: 1, size: 0.1, name: {a: 1}}]\n", {"standalone_tags[0].name", "must be a string"}},
      {"not finite", "tag_bundles: [{name: a, layout: [{id: 1, size: 0.1, x: .nan}]}]\n",
       {"tag_bundles[0].layout[0].x", "must be finite"}},
      {"infinite size", "standalone_tags: [{id: 1, size: .inf}]\n", {"standalone_tags[0].size", "must be finite"}},
      {"unknown key", "standalone_tags: [{id: 1, sise: 0.1}]\n", {"standalone_tags[0].sise", "unknown key"}},
      {"unknown top-level key", "standalone_tag: [{id: 1, size: 0.1}]\n", {"standalone_tag", "unknown key"}},
      {"unknown pose key", "tags: [{id: 1, size: 0.1, pose: {x: 0, y: 0, z: 0, qw: 1, qx: 0, qy: 0, qz: 0, w: 1}}]\n",
       {"tags[0].pose.w", "unknown key"}},
      {"key twice", "standalone_tags: [{id: 1, size: 0.1, size: 0.2}]\n", {"standalone_tags[0].size", "key given twice"}},
      {"size mismatch", "standalone_tags: [{id: 1, size: 0.1}]\ntag_bundles: [{name: a, layout: [{id: 1, size: 0.2}]}]\n",
       {"tag_bundles[0].layout[0].size", "differs", "standalone_tags[0]"}},
      {"bundle name twice",
       "tag_bundles: [{name: a, layout: [{id: 1, size: 0.1}]}, {name: a, layout: [{id: 2, size: 0.1}]}]\n",
       {"tag_bundles[1]", "bundle name 'a' is used twice"}},
      {"empty layout", "tag_bundles: [{name: a, layout: []}]\n", {"tag_bundles[0].layout", "at least one tag"}},
      {"no tags", "standalone_tags: []\ntag_bundles: []\n", {"no tags"}},
      {"empty file", "", {"bad.yaml", "empty file"}},
      {"top level a list", "- {id: 1, size: 0.1}\n", {"(top level)", "must be a map"}},
      {"yaml syntax", "standalone_tags: [{id: 1, size: 0.1}\n", {"bad.yaml:", "YAML syntax error"}},
      {"frame_id empty", "frame_id: ''\nstandalone_tags: [{id: 1, size: 0.1}]\n", {"frame_id", "must not be empty"}},
  };
  for (const BadCase& c : cases) {
    TagMap map;
    map.frame_id = "untouched";
    const Status st = parseTagMap(c.yaml, "bad.yaml", &map);
    ASSERT_FALSE(st.ok()) << c.what;
    EXPECT_EQ(st.code, StatusCode::kInvalidArgument) << c.what;
    EXPECT_EQ(st.message.rfind("bad.yaml", 0), 0u) << c.what << ": " << st.message;
    for (const std::string& e : c.expected) {
      EXPECT_NE(st.message.find(e), std::string::npos) << c.what << ": '" << e << "' not in: " << st.message;
    }
    EXPECT_EQ(map.frame_id, "untouched") << c.what;
  }
}

TEST(TagMap, MissingFileAndNullOutput) {
  TagMap map;
  Status st = loadTagMap("/nonexistent/dir/tags.yaml", &map);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message.find("/nonexistent/dir/tags.yaml"), std::string::npos);
  EXPECT_NE(st.message.find("cannot open"), std::string::npos);
  EXPECT_FALSE(loadTagMap("x.yaml", nullptr).ok());
  EXPECT_FALSE(parseTagMap("tags: []", "x", nullptr).ok());
}

TEST(TagMap, GarbageNeverCrashes) {
  // Bytes that are no YAML, deep nesting and odd scalars: an error, never a throw or a crash.
  const std::vector<std::string> inputs = {std::string("\x00\xff\xfe", 3), "[[[[[[[[[[", "{{{", "tags: !!binary xyz",
                                           "tags: [{id: 99999999999999999999, size: 0.1}]", "&a [*a]", "%YAML 9.9\n---\n"};
  for (const std::string& in : inputs) {
    TagMap map;
    EXPECT_FALSE(parseTagMap(in, "garbage.yaml", &map).ok()) << in;
  }
}

TEST(TagMap, TransformHelpers) {
  const RigidTransform a = transformFromQuaternion(1, 2, 3, 0.9, 0.1, -0.3, 0.2);
  const RigidTransform b = transformFromQuaternion(-0.5, 0.2, 4, 0.2, 0.7, 0.1, -0.4);
  const RigidTransform ab = composeTransforms(a, b);
  const RigidTransform back = composeTransforms(invertTransform(a), ab);
  for (size_t i = 0; i < 9; ++i) EXPECT_NEAR(back.R[i], b.R[i], 1e-12);
  for (size_t i = 0; i < 3; ++i) EXPECT_NEAR(back.t[i], b.t[i], 1e-12);
  // Corners in Detection's order: counter-clockwise seen from the front (+z), p[0] bottom-left.
  const auto c = tagCornersInTagFrame(0.2);
  EXPECT_DOUBLE_EQ(c[0][0], -0.1);
  EXPECT_DOUBLE_EQ(c[0][1], -0.1);
  EXPECT_DOUBLE_EQ(c[2][0], 0.1);
  EXPECT_DOUBLE_EQ(c[2][1], 0.1);
  const double cross = (c[1][0] - c[0][0]) * (c[2][1] - c[1][1]) - (c[1][1] - c[0][1]) * (c[2][0] - c[1][0]);
  EXPECT_GT(cross, 0);
}

}  // namespace
}  // namespace ravven_tag
