// Golden tests on real photos (see test/data/README.md).
//  * test/data/apriltag-test/: AprilTag 3's own regression photos and its expected corners (in
//    the repository: these tests always run).
//  * visp-apriltag/: ViSP's photo of 12 tags with ground-truth corners and poses (GPL-2, not in
//    the repository: read from ../shared/peer-data/visp-apriltag when present, skipped with a
//    message when absent).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <numeric>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "ravven_tag/apriltag3_reference.h"
#include "ravven_tag/detector.h"
#include "ravven_tag/pose.h"

using namespace ravven_tag;

namespace {

const std::string kAprilTagTest = std::string(RAVVEN_SOURCE_DIR) + "/test/data/apriltag-test";
const std::string kVisp = std::string(RAVVEN_SHARED_DIR) + "/peer-data/visp-apriltag";

bool exists(const std::string& p) { return std::ifstream(p).good(); }

struct Expected {
  int id;
  std::array<Point2d, 4> p;  // our pixel convention
};

// "id, (x0 y0), (x1 y1), (x2 y2), (x3 y3)" in AprilTag 3's convention (centres at +0.5).
std::vector<Expected> readAprilTagExpected(const std::string& path) {
  std::vector<Expected> out;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    for (char& c : line)
      if (c == ',' || c == '(' || c == ')') c = ' ';
    std::istringstream ss(line);
    Expected e;
    if (!(ss >> e.id)) continue;
    for (auto& p : e.p) ss >> p.x >> p.y, p.x -= 0.5, p.y -= 0.5;
    if (ss) out.push_back(e);
  }
  return out;
}

// Largest corner distance between two corner sets in the same order.
double maxCornerError(const std::array<Point2d, 4>& a, const std::array<Point2d, 4>& b) {
  double w = 0;
  for (int k = 0; k < 4; ++k) w = std::max(w, std::hypot(a[k].x - b[k].x, a[k].y - b[k].y));
  return w;
}

cv::Mat readGray(const std::string& path) { return cv::imread(path, cv::IMREAD_GRAYSCALE); }

// AprilTag 3's regression photos in apriltag-test/ (each with its expected file).
const char* const kRegressionPhotos[] = {"33369213973_9d9bb4cc96_c", "34085369442_304b6bafd9_c", "34139872896_defdb2f8d9_c"};

ImageView<const uint8_t> viewOf(const cv::Mat& m) { return ImageView<const uint8_t>(m.data, m.cols, m.rows, m.step); }

}  // namespace

// Every tag AprilTag 3 finds in its own regression photos should be found by ravven with the
// right id and corners within 1.0 px of AprilTag 3's expected file. All 45 are found. The 41 px
// tag on the shadowed side of a box in 34139872896 (centre near (422, 305)) needs the shadow
// compensation (BinarizeOptions::shadow_floor_q8): its left and right edges are too faint for
// the frame's thresholds. Not there yet: one 18 px tag in 34085369442 (corner at
// (319, 390)) is 1.22 px from the file, see below. The test holds what is reached as a floor, so
// that it can only go up.
TEST(Golden, AprilTagRegressionPhotos) {
  const std::string dir = kAprilTagTest;
  ASSERT_TRUE(exists(dir + "/" + kRegressionPhotos[0] + ".txt")) << "test data missing from the checkout: " << dir;
  std::unique_ptr<Detector> det;
  ASSERT_TRUE(Detector::create(DetectorOptions(), &det).ok());
  std::unique_ptr<AprilTag3Detector> ref;
  ASSERT_TRUE(AprilTag3Detector::create(AprilTag3Options(), &ref).ok());
  int at3_found = 0, ours_of_at3 = 0, ours_total = 0, expected_total = 0, beyond = 0;
  double worst = 0, worst_small = 0;
  for (const char* stem : kRegressionPhotos) {
    const auto expected = readAprilTagExpected(dir + "/" + stem + ".txt");
    const cv::Mat gray = readGray(dir + "/" + stem + ".jpg");
    ASSERT_FALSE(gray.empty()) << stem;
    expected_total += static_cast<int>(expected.size());
    DetectionResult r;
    ASSERT_TRUE(det->detect(viewOf(gray), PixelFormat::kMono8, nullptr, &r).ok());
    std::vector<Detection> at3;
    ASSERT_TRUE(ref->detect(viewOf(gray), &at3).ok());
    // Each of our detections that is one of the expected tags must have the right id and its
    // corners close to the file's. (Detections beyond the file are tags AprilTag 3 missed: the
    // file is AprilTag 3's output, not a hand labelling; they are counted, not judged.)
    for (const auto& d : r.detections) {
      double best = 1e9;
      const Expected* match = nullptr;
      for (const auto& e : expected) {
        const double err = maxCornerError(d.p, e.p);
        if (err < best) best = err, match = &e;
      }
      ++ours_total;
      if (match == nullptr || best > 3.0) {
        ++beyond;
        continue;
      }
      EXPECT_EQ(d.id, match->id) << stem;
      const double side = std::hypot(d.p[0].x - d.p[1].x, d.p[0].y - d.p[1].y);
      // 1.0 px for tags of 24 px and more; the smaller ones (16-20 px on the far boxes) are held
      // at 1.3 px. One of them, at (309, 400) in 34085369442, is 1.22 px from the file: there
      // the file's top edge lies a pixel outside the black border (column 315: rows 389..392 read
      // 153 127 66 23, the margin is 150 on the tag's sides, so the black/margin midpoint is at
      // row 390.7, where ours is; the file has 389.8), pulled by the box's lit edge at row 386
      // (255) through AprilTag 3's local min/max threshold.
      EXPECT_LE(best, side >= 24 ? 1.0 : 1.3) << stem << ": tag at (" << d.c.x << ", " << d.c.y << "), " << side << " px";
      (side >= 24 ? worst : worst_small) = std::max(side >= 24 ? worst : worst_small, best);
    }
    for (const auto& a : at3) {
      const Expected* e = nullptr;
      for (const auto& x : expected)
        if (x.id == a.id && maxCornerError(a.p, x.p) < 2.0) e = &x;
      if (e == nullptr) continue;  // AprilTag 3 through OpenCV's decoder differs slightly from the file
      ++at3_found;
      for (const auto& d : r.detections)
        if (d.id == e->id && maxCornerError(d.p, e->p) <= 2.0) {
          ++ours_of_at3;
          break;
        }
    }
  }
  std::printf("[golden] apriltag-test: expected %d tags; AprilTag 3 finds %d of them; ravven finds %d of those; "
              "%d ravven detections, %d of them real tags beyond the file; worst corner error %.3f px (tags >= 24 px), "
              "%.3f px (smaller)\n",
              expected_total, at3_found, ours_of_at3, ours_total, beyond, worst, worst_small);
  EXPECT_GE(ours_of_at3, 45);
}

namespace {

double bilinear(const cv::Mat& g, double x, double y) {
  const int ix = static_cast<int>(std::floor(x)), iy = static_cast<int>(std::floor(y));
  const double fx = x - ix, fy = y - iy;
  auto at = [&](int u, int v) { return static_cast<double>(g.at<uint8_t>(std::clamp(v, 0, g.rows - 1), std::clamp(u, 0, g.cols - 1))); };
  return (1 - fy) * ((1 - fx) * at(ix, iy) + fx * at(ix + 1, iy)) + fy * ((1 - fx) * at(ix, iy + 1) + fx * at(ix + 1, iy + 1));
}

// An oracle for one edge of a tag, independent of the detector's refinement (which takes the
// centroid of the gradient peak): along the edge's middle 60%, where the profile across it
// crosses halfway between the black border (2 px inside) and the margin (1.5 px outside), as in
// an edge-spread model; a least-squares line through those points (point, unit direction).
std::pair<Point2d, Point2d> halfLevelEdge(const cv::Mat& g, const Point2d& a, const Point2d& b, const Point2d& centre) {
  const double len = std::hypot(b.x - a.x, b.y - a.y);
  const Point2d u{(b.x - a.x) / len, (b.y - a.y) / len};
  Point2d n{-u.y, u.x};
  const Point2d mid{(a.x + b.x) / 2, (a.y + b.y) / 2};
  if ((mid.x - centre.x) * n.x + (mid.y - centre.y) * n.y < 0) n = {-n.x, -n.y};  // outward
  std::vector<Point2d> pts;
  for (double t = 0.2; t <= 0.8001; t += 0.05) {
    const Point2d q{a.x + t * (b.x - a.x), a.y + t * (b.y - a.y)};
    auto prof = [&](double s) { return bilinear(g, q.x + s * n.x, q.y + s * n.y); };
    const double level = 0.5 * (prof(-2.0) + prof(1.5));
    for (double s = -2.0; s < 1.5; s += 0.05) {
      const double v0 = prof(s), v1 = prof(s + 0.05);
      if (v0 < level && v1 >= level) {
        const double c = s + 0.05 * (level - v0) / (v1 - v0);
        pts.push_back({q.x + c * n.x, q.y + c * n.y});
        break;
      }
    }
  }
  Point2d m{0, 0};
  for (const auto& p : pts) m.x += p.x / pts.size(), m.y += p.y / pts.size();
  double sxx = 0, syy = 0, sxy = 0;
  for (const auto& p : pts) sxx += (p.x - m.x) * (p.x - m.x), syy += (p.y - m.y) * (p.y - m.y), sxy += (p.x - m.x) * (p.y - m.y);
  const double angle = 0.5 * std::atan2(2 * sxy, sxx - syy);
  return {m, {std::cos(angle), std::sin(angle)}};
}

Point2d meet(const std::pair<Point2d, Point2d>& l1, const std::pair<Point2d, Point2d>& l2) {
  const Point2d d{l2.first.x - l1.first.x, l2.first.y - l1.first.y};
  const double den = l1.second.x * l2.second.y - l1.second.y * l2.second.x;
  const double t = (d.x * l2.second.y - d.y * l2.second.x) / den;
  return {l1.first.x + t * l1.second.x, l1.first.y + t * l1.second.y};
}

// The oracle's four corners of a tag: its edges from the given corners, then again from its own
// until they settle (the profile levels are read 2 px inside and 1.5 px outside the current
// edge); corner k lies between edge k-1 and edge k.
std::array<Point2d, 4> halfLevelCorners(const cv::Mat& g, const std::array<Point2d, 4>& start) {
  Point2d centre{0, 0};
  for (const auto& p : start) centre.x += p.x / 4, centre.y += p.y / 4;
  std::array<Point2d, 4> q = start;
  for (int pass = 0; pass < 4; ++pass) {
    std::array<std::pair<Point2d, Point2d>, 4> edge;
    for (int k = 0; k < 4; ++k) edge[k] = halfLevelEdge(g, q[k], q[(k + 1) % 4], centre);
    for (int k = 0; k < 4; ++k) q[k] = meet(edge[(k + 3) % 4], edge[k]);
  }
  return q;
}

}  // namespace

// The one corner of the regression photos that ravven places more than 1.0 px from AprilTag 3's
// expected file: corner 0 of the 18 px tag at (309, 400) in 34085369442. The file is
// the reference there, not the photo: by the half-level oracle above the corner of the black
// border lies 1.16 px from the file's and 0.16 px from ravven's, while over the 68 corners of the
// tags of 24 px and more the oracle agrees with the file to 0.27 px (median; p90 0.52 px). The box's lit top face (255) runs 5 px above
// the tag's top edge; the file's top edge sits a pixel up, in the margin. The test pins that
// explanation: if the file or ravven's corner moves, it says so.
TEST(Golden, TheOneCornerBeyondOnePixelIsTheFilesError) {
  const std::string dir = kAprilTagTest;
  const std::string stem = "34085369442_304b6bafd9_c";
  ASSERT_TRUE(exists(dir + "/" + stem + ".txt")) << "test data missing from the checkout: " << dir;
  const auto expected = readAprilTagExpected(dir + "/" + stem + ".txt");
  const cv::Mat gray = readGray(dir + "/" + stem + ".jpg");
  ASSERT_FALSE(gray.empty());
  const Expected* tag = nullptr;
  for (const auto& e : expected)
    if (std::hypot(e.p[0].x - 318.58, e.p[0].y - 389.56) < 1.0) tag = &e;  // (319.08, 390.06) in the file
  ASSERT_NE(tag, nullptr) << "the file no longer has the tag at (309, 400)";
  const Point2d oracle = halfLevelCorners(gray, tag->p)[0];
  // The oracle itself, over every tag of 24 px and more in the three photos: its corners against
  // the file's (where the file is right, they should agree to a few tenths of a pixel).
  std::vector<double> agree;
  for (const char* s : kRegressionPhotos) {
    const cv::Mat g = readGray(dir + "/" + s + ".jpg");
    for (const auto& e : readAprilTagExpected(dir + "/" + s + ".txt")) {
      if (std::hypot(e.p[0].x - e.p[1].x, e.p[0].y - e.p[1].y) < 24) continue;
      const std::array<Point2d, 4> o = halfLevelCorners(g, e.p);
      for (int k = 0; k < 4; ++k) agree.push_back(std::hypot(o[k].x - e.p[k].x, o[k].y - e.p[k].y));
    }
  }
  std::sort(agree.begin(), agree.end());
  ASSERT_FALSE(agree.empty());
  std::printf("[golden] half-level oracle against the file, %zu corners of tags >= 24 px: median %.2f px, p90 %.2f px\n",
              agree.size(), agree[agree.size() / 2], agree[agree.size() * 9 / 10]);
  EXPECT_LT(agree[agree.size() / 2], 0.4) << "the oracle does not agree with the file where the file is right";
  std::unique_ptr<Detector> det;
  ASSERT_TRUE(Detector::create(DetectorOptions(), &det).ok());
  DetectionResult r;
  ASSERT_TRUE(det->detect(viewOf(gray), PixelFormat::kMono8, nullptr, &r).ok());
  const Detection* ours = nullptr;
  for (const auto& d : r.detections)
    if (maxCornerError(d.p, tag->p) < 2.0) ours = &d;
  ASSERT_NE(ours, nullptr);
  const double file_off = std::hypot(tag->p[0].x - oracle.x, tag->p[0].y - oracle.y);
  const double ours_off = std::hypot(ours->p[0].x - oracle.x, ours->p[0].y - oracle.y);
  const double ours_file = std::hypot(ours->p[0].x - tag->p[0].x, ours->p[0].y - tag->p[0].y);
  std::printf("[golden] 34085369442 tag at (309, 400), corner 0: half-level oracle (%.2f, %.2f); file %.2f px from it, "
              "ravven %.2f px (%.2f px from the file)\n",
              oracle.x + 0.5, oracle.y + 0.5, file_off, ours_off, ours_file);
  EXPECT_GT(file_off, 1.0);
  EXPECT_LT(ours_off, 0.35);
  EXPECT_GT(ours_file, 1.0) << "ravven is now within 1.0 px of the file here: tighten AprilTagRegressionPhotos";
}

// The same photos at a higher resolution (upscaled x2 and x3, bicubic), as from a camera of more
// megapixels: 1598 x 1066 is beyond the hardware's 2048 segments per direction (the capacity
// grows with the area), 2397 x 1599 beyond its 2048 x 2048 (decimated by 2; quads refined and
// decoded at full resolution). Over the three photos ravven finds at least as many of the file's
// tags as AprilTag 3 (decimate 1) on the same upscaled images, with the right ids and the corners
// within 1.0 px of the file's in the photo's own pixels for tags of 24 px and more (1.5 px for
// the 13-20 px ones, where AprilTag 3 is up to 1.5 px off too).
TEST(Golden, AprilTagRegressionPhotosUpscaled) {
  const std::string dir = kAprilTagTest;
  ASSERT_TRUE(exists(dir + "/" + kRegressionPhotos[0] + ".txt")) << "test data missing from the checkout: " << dir;
  std::unique_ptr<Detector> det;
  ASSERT_TRUE(Detector::create(DetectorOptions(), &det).ok());
  std::unique_ptr<AprilTag3Detector> ref;
  ASSERT_TRUE(AprilTag3Detector::create(AprilTag3Options(), &ref).ok());
  for (const int scale : {2, 3}) {
    int ours = 0, theirs = 0;
    double worst = 0, worst_small = 0;
    for (const char* stem : kRegressionPhotos) {
      const cv::Mat photo = readGray(dir + "/" + stem + ".jpg");
      ASSERT_FALSE(photo.empty()) << stem;
      cv::Mat big;
      cv::resize(photo, big, cv::Size(), scale, scale, cv::INTER_CUBIC);
      // Continuous coordinates scale by `scale`; ours put pixel centres at integers.
      auto expected = readAprilTagExpected(dir + "/" + stem + ".txt");
      for (auto& e : expected)
        for (auto& p : e.p) p = {(p.x + 0.5) * scale - 0.5, (p.y + 0.5) * scale - 0.5};
      DetectionResult r;
      ASSERT_TRUE(det->detect(viewOf(big), PixelFormat::kMono8, nullptr, &r).ok());
      EXPECT_EQ(det->lastDecimation(), big.cols > kMaxImageWidth ? 2 : 1);
      std::vector<Detection> at3;
      ASSERT_TRUE(ref->detect(viewOf(big), &at3).ok());
      for (const auto& e : expected) {
        double best = 1e9, best_at3 = 1e9;
        for (const auto& d : r.detections) best = std::min(best, maxCornerError(d.p, e.p) / scale + (d.id == e.id ? 0 : 1e6));
        for (const auto& d : at3) best_at3 = std::min(best_at3, maxCornerError(d.p, e.p) / scale + (d.id == e.id ? 0 : 1e6));
        theirs += best_at3 <= 2.0;
        if (best > 2.0) continue;
        ++ours;
        const double side = std::hypot(e.p[0].x - e.p[1].x, e.p[0].y - e.p[1].y) / scale;
        EXPECT_LE(best, side >= 24 ? 1.0 : 1.5) << stem << " x" << scale << ": tag " << side << " px";
        (side >= 24 ? worst : worst_small) = std::max(side >= 24 ? worst : worst_small, best);
      }
    }
    std::printf("[golden] apriltag-test upscaled x%d: ravven finds %d of the file's tags, AprilTag 3 %d; worst corner "
                "error %.3f px (tags >= 24 px), %.3f px (smaller), in the photos' own pixels\n",
                scale, ours, theirs, worst, worst_small);
    EXPECT_GE(ours, theirs) << "x" << scale;
  }
}

// The photos under-exposed (gray x 0.3) and in haze (x 0.35 + 90): the Kirsch thresholds follow
// the frame, and the contrast compensation (BinarizeOptions::contrast_floor_q8) lowers the
// absolute magnitude gate with the frame's gray range. Measured (tags within 2 px of the file):
// dark 45 (42 without the compensation), low contrast 44 (43); AprilTag 3 45 in both. Held:
// within one tag of AprilTag 3 (the one left in the low-contrast photos is the 41 px tag on the
// shadowed side of a box in 34139872896) and more than without the compensation.
TEST(Golden, AprilTagRegressionPhotosDarkAndLowContrast) {
  const std::string dir = kAprilTagTest;
  ASSERT_TRUE(exists(dir + "/" + kRegressionPhotos[0] + ".txt")) << "test data missing from the checkout: " << dir;
  DetectorOptions off;
  off.front_end.binarize.contrast_floor_q8 = 256;
  std::unique_ptr<Detector> det, det_off;
  ASSERT_TRUE(Detector::create(DetectorOptions(), &det).ok());
  ASSERT_TRUE(Detector::create(off, &det_off).ok());
  std::unique_ptr<AprilTag3Detector> ref;
  ASSERT_TRUE(AprilTag3Detector::create(AprilTag3Options(), &ref).ok());
  const struct {
    const char* name;
    double gain, offset;
  } looks[] = {{"dark (x0.3)", 0.3, 0}, {"low contrast (x0.35 + 90)", 0.35, 90}};
  for (const auto& look : looks) {
    int ours = 0, ours_off = 0, theirs = 0;
    for (const char* stem : kRegressionPhotos) {
      cv::Mat g = readGray(dir + "/" + stem + ".jpg");
      ASSERT_FALSE(g.empty()) << stem;
      g.convertTo(g, CV_8U, look.gain, look.offset);
      const auto expected = readAprilTagExpected(dir + "/" + stem + ".txt");
      DetectionResult r, r_off;
      ASSERT_TRUE(det->detect(viewOf(g), PixelFormat::kMono8, nullptr, &r).ok());
      ASSERT_TRUE(det_off->detect(viewOf(g), PixelFormat::kMono8, nullptr, &r_off).ok());
      std::vector<Detection> at3;
      ASSERT_TRUE(ref->detect(viewOf(g), &at3).ok());
      auto found = [](const std::vector<Detection>& ds, const Expected& e) {
        for (const auto& d : ds)
          if (d.id == e.id && maxCornerError(d.p, e.p) <= 2.0) return 1;
        return 0;
      };
      for (const auto& e : expected) ours += found(r.detections, e), ours_off += found(r_off.detections, e), theirs += found(at3, e);
    }
    std::printf("[golden] apriltag-test %s: ravven finds %d of the file's tags (%d without the contrast compensation), "
                "AprilTag 3 %d\n", look.name, ours, ours_off, theirs);
    EXPECT_GE(ours, theirs - 1) << look.name;
    EXPECT_GT(ours, ours_off) << look.name;
  }
}

// The photos in the four orientations (rotated by 0, 90, 180, 270 degrees; the expected corners
// rotated with them), with the thesis's one-sided Kirsch planes (the default) and the symmetric
// ones (KirschOptions::symmetric). The one-sided planes mark an edge's band half a pixel to one
// side by its polarity, so what merges with a neighbouring edge depends on the orientation; the
// symmetric planes rotate with the image. Held: the symmetric planes find at least as many over
// the four orientations as the one-sided ones, and their counts differ by at most one tag
// between orientations.
TEST(Golden, AprilTagRegressionPhotosInFourOrientations) {
  const std::string dir = kAprilTagTest;
  ASSERT_TRUE(exists(dir + "/" + kRegressionPhotos[0] + ".txt")) << "test data missing from the checkout: " << dir;
  std::unique_ptr<AprilTag3Detector> ref;
  ASSERT_TRUE(AprilTag3Detector::create(AprilTag3Options(), &ref).ok());
  std::map<bool, std::vector<int>> counts;
  std::vector<int> theirs;
  for (const bool symmetric : {false, true}) {
    DetectorOptions o;
    o.front_end.kirsch.symmetric = symmetric;
    std::unique_ptr<Detector> det;
    ASSERT_TRUE(Detector::create(o, &det).ok());
    for (const int rotation : {-1, static_cast<int>(cv::ROTATE_90_CLOCKWISE), static_cast<int>(cv::ROTATE_180),
                               static_cast<int>(cv::ROTATE_90_COUNTERCLOCKWISE)}) {
      int ours = 0, at3_count = 0;
      for (const char* stem : kRegressionPhotos) {
        const cv::Mat photo = readGray(dir + "/" + stem + ".jpg");
        ASSERT_FALSE(photo.empty()) << stem;
        cv::Mat g = photo;
        if (rotation >= 0) cv::rotate(photo, g, rotation);
        auto expected = readAprilTagExpected(dir + "/" + stem + ".txt");
        const double w = photo.cols, h = photo.rows;
        for (auto& e : expected)
          for (auto& p : e.p) {
            if (rotation == cv::ROTATE_90_CLOCKWISE) p = {h - 1 - p.y, p.x};
            if (rotation == cv::ROTATE_180) p = {w - 1 - p.x, h - 1 - p.y};
            if (rotation == cv::ROTATE_90_COUNTERCLOCKWISE) p = {p.y, w - 1 - p.x};
          }
        DetectionResult r;
        ASSERT_TRUE(det->detect(viewOf(g), PixelFormat::kMono8, nullptr, &r).ok());
        std::vector<Detection> at3;
        if (!symmetric) {
          ASSERT_TRUE(ref->detect(viewOf(g), &at3).ok());
        }
        for (const auto& e : expected) {
          for (const auto& d : r.detections)
            if (d.id == e.id && maxCornerError(d.p, e.p) <= 2.0) {
              ++ours;
              break;
            }
          for (const auto& d : at3)
            if (d.id == e.id && maxCornerError(d.p, e.p) <= 2.0) {
              ++at3_count;
              break;
            }
        }
      }
      counts[symmetric].push_back(ours);
      if (!symmetric) theirs.push_back(at3_count);
    }
  }
  auto sum = [](const std::vector<int>& v) { return std::accumulate(v.begin(), v.end(), 0); };
  std::printf("[golden] apriltag-test rotated 0/90/180/270: ravven one-sided Kirsch %d %d %d %d (%d), symmetric %d %d %d %d "
              "(%d); AprilTag 3 %d %d %d %d (%d)\n",
              counts[false][0], counts[false][1], counts[false][2], counts[false][3], sum(counts[false]),
              counts[true][0], counts[true][1], counts[true][2], counts[true][3], sum(counts[true]), theirs[0], theirs[1],
              theirs[2], theirs[3], sum(theirs));
  EXPECT_GE(sum(counts[true]), sum(counts[false]));
  const auto [lo, hi] = std::minmax_element(counts[true].begin(), counts[true].end());
  EXPECT_LE(*hi - *lo, 1);
}

TEST(Golden, VispPhotoCornersAndPoses) {
  const std::string dir = kVisp;
  if (!exists(dir + "/ground_truth_pose.txt"))
    GTEST_SKIP() << "optional ViSP photo (GPL-2, not in the repository) not found at " << dir
                 << ": skipped (see test/data/README.md)";
  // Corners: per tag a label "36h11_id:_<n>", then 4 lines "v u" (row first) in AprilTag 3's
  // order and pixel convention (+0.5). Poses: label, then "tx ty tz θux θuy θuz" of the
  // apriltag_ros tag frame (ours turned 180 degrees about x; see pose.h).
  std::map<int, std::array<Point2d, 4>> gt_corners;
  std::map<int, std::array<double, 6>> gt_pose;
  {
    std::ifstream in(dir + "/ground_truth_detection.txt");
    std::string label;
    while (in >> label) {
      const int id = std::stoi(label.substr(label.rfind('_') + 1));
      std::array<Point2d, 4> p;
      for (auto& c : p) in >> c.y >> c.x, c.x -= 0.5, c.y -= 0.5;
      gt_corners[id] = p;
    }
    std::ifstream pin(dir + "/ground_truth_pose.txt");
    while (pin >> label) {
      const int id = std::stoi(label.substr(label.rfind('_') + 1));
      std::array<double, 6> v;
      for (double& x : v) pin >> x;
      gt_pose[id] = v;
    }
  }
  ASSERT_EQ(gt_corners.size(), 12u);
  ASSERT_EQ(gt_pose.size(), 12u);
  const cv::Mat gray = readGray(dir + "/AprilTag.png");
  ASSERT_FALSE(gray.empty());
  DetectorOptions o;
  o.default_tag_size_m = 0.053;
  std::unique_ptr<Detector> det;
  ASSERT_TRUE(Detector::create(o, &det).ok());
  CameraIntrinsics cam;
  cam.fx = 615.1674805, cam.fy = 615.1675415, cam.cx = 312.1889954, cam.cy = 243.4373779;
  DetectionResult r;
  ASSERT_TRUE(det->detect(viewOf(gray), PixelFormat::kMono8, &cam, &r).ok());
  std::set<int> ids;
  double worst_corner = 0, worst_t = 0, worst_r = 0;
  for (std::size_t i = 0; i < r.detections.size(); ++i) {
    const auto& d = r.detections[i];
    ASSERT_TRUE(gt_corners.count(d.id)) << "unexpected id " << d.id;
    ids.insert(d.id);
    const double ce = maxCornerError(d.p, gt_corners[d.id]);
    EXPECT_LE(ce, 1.0) << "tag " << d.id;
    worst_corner = std::max(worst_corner, ce);
    ASSERT_TRUE(r.pose_status[i].ok()) << r.pose_status[i].toString();
    const TagPose ros = toApriltagRosFrame(r.poses[i]);
    const auto& g = gt_pose[d.id];
    const double dt = std::hypot(std::hypot(ros.t[0] - g[0], ros.t[1] - g[1]), ros.t[2] - g[2]);
    const auto Rg = rodriguesToRotation({g[3], g[4], g[5]});
    // Angle of R_gt^T R.
    double tr = 0;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) tr += Rg[b * 3 + a] * ros.R[b * 3 + a];
    const double dr = std::acos(std::min(1.0, std::max(-1.0, (tr - 1) / 2))) * 180 / M_PI;
    EXPECT_LE(dt, 0.01) << "tag " << d.id;
    EXPECT_LE(dr, 1.0) << "tag " << d.id;
    worst_t = std::max(worst_t, dt);
    worst_r = std::max(worst_r, dr);
  }
  std::printf("[golden] visp: %zu of 12 tags, worst corner %.3f px, worst pose error %.4f m / %.3f deg\n", ids.size(),
              worst_corner, worst_t, worst_r);
  EXPECT_EQ(ids.size(), 12u);
  EXPECT_EQ(r.detections.size(), 12u);
}
