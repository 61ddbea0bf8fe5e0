// Tests of the synthetic scene renderer (include/ravven_tag/sim/scene.h): determinism, ground
// truth geometry (corner order, pixel convention, bit layout against libapriltag's own
// apriltag_to_image and its detector), effects and error handling.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <map>

#include <apriltag/apriltag.h>
#include <apriltag/common/image_u8.h>
#include <apriltag/common/zarray.h>
#include <apriltag/tag36h11.h>

#include "ravven_tag/sim/scene.h"

namespace ravven_tag {
namespace sim {
namespace {

// One tag of `size_m` facing the camera at depth z, centred on the principal point, on a clean
// scene (no blur, no noise, flat light).
SceneSpec faceOnScene(int id, double size_m, double z) {
  SceneSpec spec;
  spec.camera.width = 320;
  spec.camera.height = 240;
  spec.camera.fx = spec.camera.fy = 500.0;
  spec.camera.cx = 160.0;
  spec.camera.cy = 120.0;
  TagPlacement t;
  t.id = id;
  t.size_m = size_m;
  t.tvec = cv::Vec3d(0.0, 0.0, z);
  spec.tags.push_back(t);
  return spec;
}

uint8_t pixelAt(const cv::Mat& img, cv::Point2d p) {
  return img.at<uint8_t>(static_cast<int>(std::lround(p.y)), static_cast<int>(std::lround(p.x)));
}

TEST(Scene, DefaultDemoSceneHasTheRightSizeAndTags) {
  const SceneSpec spec = defaultDemoScene();
  RenderedScene scene;
  const Status st = renderScene(spec, &scene);
  ASSERT_TRUE(st.ok()) << st.toString();
  EXPECT_EQ(scene.image.cols, 752);
  EXPECT_EQ(scene.image.rows, 480);
  EXPECT_EQ(scene.image.type(), CV_8UC1);
  ASSERT_EQ(scene.truth.size(), 6u);
  for (const TagGroundTruth& t : scene.truth) {
    EXPECT_TRUE(t.fully_visible) << "id " << t.id;
    EXPECT_EQ(t.family, "tag36h11");
    const double dist = cv::norm(t.tvec);
    EXPECT_GE(dist, 0.6 - 1e-9);
    EXPECT_LE(dist, 2.5 + 1e-9);
  }
}

TEST(Scene, SameSeedSameBytesDifferentSeedDifferentNoise) {
  SceneSpec spec = defaultDemoScene();
  RenderedScene a, b, c;
  ASSERT_TRUE(renderScene(spec, &a).ok());
  ASSERT_TRUE(renderScene(spec, &b).ok());
  ASSERT_EQ(a.image.total(), b.image.total());
  EXPECT_EQ(0, std::memcmp(a.image.data, b.image.data, a.image.total()));
  spec.seed += 1;
  ASSERT_TRUE(renderScene(spec, &c).ok());
  const int differing = cv::countNonZero(a.image != c.image);
  EXPECT_GT(differing, static_cast<int>(a.image.total() / 4));
  // Noise only: the mean absolute difference stays of the order of the noise sigma.
  cv::Mat diff;
  cv::absdiff(a.image, c.image, diff);
  EXPECT_LT(cv::mean(diff)[0], 6.0);
}

TEST(Scene, FaceOnCornersFollowThePinholeModel) {
  // 0.16 m at 1 m with f = 500: 80 px, so the corners are at (160 +- 40, 120 +- 40).
  RenderedScene scene;
  ASSERT_TRUE(renderScene(faceOnScene(3, 0.16, 1.0), &scene).ok());
  ASSERT_EQ(scene.truth.size(), 1u);
  const auto& c = scene.truth[0].corners;
  // AprilTag 3 order: bottom-left, bottom-right, top-right, top-left.
  EXPECT_NEAR(c[0].x, 120.0, 1e-9);
  EXPECT_NEAR(c[0].y, 160.0, 1e-9);
  EXPECT_NEAR(c[1].x, 200.0, 1e-9);
  EXPECT_NEAR(c[1].y, 160.0, 1e-9);
  EXPECT_NEAR(c[2].x, 200.0, 1e-9);
  EXPECT_NEAR(c[2].y, 80.0, 1e-9);
  EXPECT_NEAR(c[3].x, 120.0, 1e-9);
  EXPECT_NEAR(c[3].y, 80.0, 1e-9);
  EXPECT_NEAR(scene.truth[0].centre.x, 160.0, 1e-9);
  EXPECT_NEAR(scene.truth[0].centre.y, 120.0, 1e-9);
}

TEST(Scene, InsideEachCornerIsBorderOutsideIsPaper) {
  RenderedScene scene;
  const SceneSpec spec = faceOnScene(0, 0.16, 1.0);
  ASSERT_TRUE(renderScene(spec, &scene).ok());
  const TagGroundTruth& t = scene.truth[0];
  const int ink_max = static_cast<int>(spec.ink_gray) + 3;
  const int paper_min = static_cast<int>(spec.paper_gray) - 3;
  for (int k = 0; k < 4; ++k) {
    const cv::Point2d d = t.centre - t.corners[k];
    const cv::Point2d unit = d / std::hypot(d.x, d.y);
    // One pixel in the diagonal direction is 0.7 px along each axis: 1.5 px diagonally lands
    // the nearest pixel centre strictly on the intended side of both edges.
    const cv::Point2d inside = t.corners[k] + unit * 1.5;
    const cv::Point2d outside = t.corners[k] - unit * 1.5;
    EXPECT_LE(pixelAt(scene.image, inside), ink_max) << "corner " << k;
    EXPECT_GE(pixelAt(scene.image, outside), paper_min) << "corner " << k;
  }
  // Pixel convention: with the corner on a pixel centre (x = 120), the pixel at the corner's
  // column straddles the edge and is half ink, half paper.
  const int edge = scene.image.at<uint8_t>(120, 120);
  EXPECT_NEAR(edge, (spec.ink_gray + spec.paper_gray) / 2, 3.0);
  EXPECT_LE(scene.image.at<uint8_t>(120, 121), ink_max);
  EXPECT_GE(scene.image.at<uint8_t>(120, 119), paper_min);
}

TEST(Scene, BitsMatchLibapriltagsOwnRendering) {
  // 0.2 m at 1 m with f = 500: 100 px for the 8 border cells, 12.5 px per cell. Sample every
  // cell centre of the 10x10 total_width grid and compare with apriltag_to_image.
  apriltag_family_t* fam = tag36h11_create();
  for (int id : {0, 1, 17, 586}) {
    SceneSpec spec = faceOnScene(id, 0.2, 1.0);
    RenderedScene scene;
    ASSERT_TRUE(renderScene(spec, &scene).ok());
    image_u8_t* ref = apriltag_to_image(fam, id);
    ASSERT_EQ(ref->width, fam->total_width);
    const double cell = 100.0 / fam->width_at_border;
    const double origin = scene.truth[0].corners[3].x -
                          cell * (fam->total_width - fam->width_at_border) / 2;  // top-left
    const double origin_y = scene.truth[0].corners[3].y -
                            cell * (fam->total_width - fam->width_at_border) / 2;
    int mismatches = 0;
    for (int cy = 0; cy < ref->height; ++cy) {
      for (int cx = 0; cx < ref->width; ++cx) {
        const cv::Point2d p(origin + (cx + 0.5) * cell, origin_y + (cy + 0.5) * cell);
        const bool white = pixelAt(scene.image, p) > 128;
        const bool ref_white = ref->buf[cy * ref->stride + cx] > 128;
        mismatches += white != ref_white;
      }
    }
    EXPECT_EQ(mismatches, 0) << "id " << id;
    // Debian's libapriltag does not export image_u8_destroy; apriltag_to_image's image is two
    // calloc'ed blocks (struct and pixels), which is all image_u8_destroy frees.
    std::free(ref->buf);
    std::free(ref);
  }
  tag36h11_destroy(fam);
}

TEST(Scene, Libapriltag3DetectsEveryDemoTagAtItsGroundTruthCorners) {
  RenderedScene scene;
  ASSERT_TRUE(renderScene(defaultDemoScene(), &scene).ok());
  apriltag_family_t* fam = tag36h11_create();
  apriltag_detector_t* det = apriltag_detector_create();
  apriltag_detector_add_family(det, fam);
  det->quad_decimate = 1.0f;
  det->refine_edges = 1;
  det->nthreads = 1;
  image_u8_t im = {scene.image.cols, scene.image.rows, static_cast<int32_t>(scene.image.step),
                   scene.image.data};
  zarray_t* found = apriltag_detector_detect(det, &im);
  std::map<int, apriltag_detection_t*> by_id;
  for (int i = 0; i < zarray_size(found); ++i) {
    apriltag_detection_t* d = nullptr;
    zarray_get(found, i, &d);
    by_id[d->id] = d;
  }
  for (const TagGroundTruth& t : scene.truth) {
    auto it = by_id.find(t.id);
    ASSERT_NE(it, by_id.end()) << "id " << t.id << " not detected";
    for (int k = 0; k < 4; ++k) {
      // AprilTag 3 puts pixel centres at +0.5; ours (OpenCV's) at integers.
      const double ex = it->second->p[k][0] - 0.5 - t.corners[k].x;
      const double ey = it->second->p[k][1] - 0.5 - t.corners[k].y;
      EXPECT_LT(std::hypot(ex, ey), 1.0) << "id " << t.id << " corner " << k;
    }
  }
  apriltag_detections_destroy(found);
  apriltag_detector_destroy(det);
  tag36h11_destroy(fam);
}

TEST(Scene, OccluderCoversTheTagAndIsFlagged) {
  SceneSpec spec = faceOnScene(0, 0.16, 1.0);
  spec.occluder.enabled = true;
  spec.occluder.rect = cv::Rect(150, 100, 30, 100);
  spec.occluder.gray = 77.0;
  RenderedScene scene;
  ASSERT_TRUE(renderScene(spec, &scene).ok());
  EXPECT_TRUE(scene.truth[0].occluded);
  EXPECT_EQ(scene.image.at<uint8_t>(150, 165), 77);
  spec.occluder.rect = cv::Rect(0, 0, 20, 20);
  ASSERT_TRUE(renderScene(spec, &scene).ok());
  EXPECT_FALSE(scene.truth[0].occluded);
}

TEST(Scene, LightingGradientAndBlurApply) {
  SceneSpec spec = faceOnScene(0, 0.05, 1.0);
  spec.gain_start = 0.6;
  spec.gain_end = 1.2;
  spec.gain_direction_deg = 0.0;
  RenderedScene scene;
  ASSERT_TRUE(renderScene(spec, &scene).ok());
  EXPECT_NEAR(scene.image.at<uint8_t>(5, 0), spec.background_gray * 0.6, 1.0);
  EXPECT_NEAR(scene.image.at<uint8_t>(5, 319), spec.background_gray * 1.2, 1.0);
  spec.gain_start = spec.gain_end = 1.0;
  spec.blur_sigma_px = 2.0;
  ASSERT_TRUE(renderScene(faceOnScene(0, 0.16, 1.0), &scene).ok());
  const int sharp = scene.image.at<uint8_t>(120, 122);
  ASSERT_TRUE(renderScene(spec, &scene).ok());
  EXPECT_GT(scene.image.at<uint8_t>(120, 122), sharp + 20);
}

TEST(Scene, RollPitchYawConvention) {
  // Yaw 90 degrees about the camera's y axis turns the tag's x axis onto the camera's -z.
  const cv::Vec3d r = rvecFromRollPitchYaw(0.0, 0.0, M_PI / 2);
  EXPECT_NEAR(r[1], M_PI / 2, 1e-12);
  EXPECT_NEAR(r[0], 0.0, 1e-12);
  EXPECT_NEAR(r[2], 0.0, 1e-12);
  const cv::Vec3d zero = rvecFromRollPitchYaw(0.0, 0.0, 0.0);
  EXPECT_EQ(cv::norm(zero), 0.0);
  // A tilted tag is foreshortened along the tilt: pitch -60 degrees (the top edge away, as a
  // tag on the floor) halves its height.
  SceneSpec spec = faceOnScene(0, 0.16, 1.0);
  spec.tags[0].rvec = rvecFromRollPitchYaw(0.0, -M_PI / 3, 0.0);
  RenderedScene scene;
  ASSERT_TRUE(renderScene(spec, &scene).ok());
  const auto& c = scene.truth[0].corners;
  EXPECT_LT(c[2].y - c[3].y, 1e-9);  // top edge still horizontal
  const double height = c[0].y - c[3].y;
  EXPECT_GT(height, 30.0);
  EXPECT_LT(height, 50.0);
  EXPECT_LT(c[2].x - c[3].x, c[1].x - c[0].x);  // top edge farther, so shorter
}

TEST(Scene, BadSpecsReturnAnErrorNotACrash) {
  RenderedScene scene;
  SceneSpec spec = faceOnScene(0, 0.16, 1.0);
  spec.tags[0].family = "tag99h99";
  Status st = renderScene(spec, &scene);
  EXPECT_EQ(st.code, StatusCode::kInvalidArgument);
  EXPECT_NE(st.message.find("tag99h99"), std::string::npos) << st.message;
  EXPECT_TRUE(scene.image.empty());

  spec = faceOnScene(0, 0.0, 1.0);
  EXPECT_EQ(renderScene(spec, &scene).code, StatusCode::kInvalidArgument);
  spec = faceOnScene(0, -0.1, 1.0);
  EXPECT_EQ(renderScene(spec, &scene).code, StatusCode::kInvalidArgument);
  spec = faceOnScene(587, 0.16, 1.0);  // tag36h11 has 587 codes
  EXPECT_EQ(renderScene(spec, &scene).code, StatusCode::kInvalidArgument);
  spec = faceOnScene(-1, 0.16, 1.0);
  EXPECT_EQ(renderScene(spec, &scene).code, StatusCode::kInvalidArgument);
  spec = faceOnScene(0, 0.16, -1.0);  // behind the camera
  EXPECT_EQ(renderScene(spec, &scene).code, StatusCode::kInvalidArgument);
  spec = faceOnScene(0, 0.16, 1.0);
  spec.tags[0].rvec = rvecFromRollPitchYaw(0.0, M_PI / 2 - 0.01, 0.0);
  spec.tags[0].tvec = cv::Vec3d(0.0, 0.0, 0.05);  // the sheet reaches behind the camera
  EXPECT_EQ(renderScene(spec, &scene).code, StatusCode::kInvalidArgument);
  spec = faceOnScene(0, 0.16, 1.0);
  spec.tags[0].tvec[0] = NAN;
  EXPECT_EQ(renderScene(spec, &scene).code, StatusCode::kInvalidArgument);
  spec = faceOnScene(0, 0.16, 1.0);
  spec.camera.width = 0;
  EXPECT_EQ(renderScene(spec, &scene).code, StatusCode::kInvalidArgument);
  spec = faceOnScene(0, 0.16, 1.0);
  spec.camera.fx = 0.0;
  EXPECT_EQ(renderScene(spec, &scene).code, StatusCode::kInvalidArgument);
  spec = faceOnScene(0, 0.16, 1.0);
  spec.noise_sigma = -1.0;
  EXPECT_EQ(renderScene(spec, &scene).code, StatusCode::kInvalidArgument);
  spec = faceOnScene(0, 0.16, 1.0);
  spec.camera.width = 8000;
  spec.supersample = 8;  // a 64000 px wide canvas
  EXPECT_EQ(renderScene(spec, &scene).code, StatusCode::kInvalidArgument);
  spec = faceOnScene(0, 0.16, 1.0);
  spec.supersample = 0;
  EXPECT_EQ(renderScene(spec, &scene).code, StatusCode::kInvalidArgument);
  EXPECT_EQ(renderScene(faceOnScene(0, 0.16, 1.0), nullptr).code, StatusCode::kInvalidArgument);
}

TEST(Scene, EveryKnownFamilyRendersAndTagsOffScreenAreAllowed) {
  for (const std::string& name : knownFamilies()) {
    SceneSpec spec = faceOnScene(0, 0.16, 1.0);
    spec.tags[0].family = name;
    RenderedScene scene;
    EXPECT_TRUE(renderScene(spec, &scene).ok()) << name;
  }
  SceneSpec spec = faceOnScene(0, 0.16, 1.0);
  spec.tags[0].tvec = cv::Vec3d(5.0, 0.0, 1.0);  // far outside the image
  RenderedScene scene;
  ASSERT_TRUE(renderScene(spec, &scene).ok());
  EXPECT_FALSE(scene.truth[0].fully_visible);
  EXPECT_EQ(cv::countNonZero(scene.image != static_cast<uint8_t>(spec.background_gray)), 0);
}

TEST(Scene, GroundTruthTextHasOneLinePerTag) {
  const SceneSpec spec = defaultDemoScene();
  RenderedScene scene;
  ASSERT_TRUE(renderScene(spec, &scene).ok());
  const std::string text = formatGroundTruth(spec, scene);
  int data_lines = 0;
  size_t pos = 0;
  while (pos < text.size()) {
    const size_t end = text.find('\n', pos);
    const std::string line = text.substr(pos, end - pos);
    if (!line.empty() && line[0] != '#') {
      ++data_lines;
      EXPECT_EQ(line.rfind("tag36h11 ", 0), 0u) << line;
    }
    pos = end == std::string::npos ? text.size() : end + 1;
  }
  EXPECT_EQ(data_lines, 6);
}

}  // namespace
}  // namespace sim
}  // namespace ravven_tag
