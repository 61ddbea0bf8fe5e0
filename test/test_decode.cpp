// Tests of stage 7 `decode` (include/ravven_tag/decode.h; thesis 2.5, Olson 2011, AprilTag 3):
// families, the pigeonhole Hamming lookup against brute force, decoding synthetic tags from
// their ground-truth corners (rotations, tilt, blur, noise, light), every id of the small
// families, bit errors, libapriltag's own quads and margins, real photos (peer data), false
// positives on noise and checkerboards, hostile quads, de-duplication, threads and timing.
#include <apriltag/apriltag.h>
#include <apriltag/common/image_u8.h>
#include <apriltag/common/zarray.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "ravven_tag/decode.h"
#include "ravven_tag/sim/scene.h"

namespace ravven_tag {
namespace {

using sim::RenderedScene;
using sim::SceneSpec;
using sim::TagGroundTruth;
using sim::TagPlacement;

constexpr double kDeg = M_PI / 180.0;

ImageView<const uint8_t> viewOf(const cv::Mat& m) {
  return ImageView<const uint8_t>(m.data, m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step));
}

Quad quadOf(const TagGroundTruth& t) {
  Quad q;
  for (int k = 0; k < 4; ++k) q.p[k] = Point2d{t.corners[k].x, t.corners[k].y};
  return q;
}

// The quad given `shift` corners later (p'[k] = p[k + shift]).
Quad shifted(const Quad& q, int shift) {
  Quad r;
  for (int k = 0; k < 4; ++k) r.p[k] = q.p[(k + shift) % 4];
  return r;
}

Decoder makeDecoder(const std::vector<std::string>& names, DecoderOptions opt = DecoderOptions()) {
  std::vector<TagFamily> fams;
  for (const std::string& n : names) {
    TagFamily f;
    const Status st = TagFamily::create(n, &f);
    EXPECT_TRUE(st.ok()) << st.toString();
    fams.push_back(std::move(f));
  }
  return Decoder(std::move(fams), opt);
}

// One tag on a small clean camera: `size_m` at depth `z`, turned by roll / pitch / yaw.
SceneSpec oneTag(const std::string& family, int id, double size_m, double z, double roll_deg = 0,
                 double pitch_deg = 0, double yaw_deg = 0, int width = 320, int height = 240) {
  SceneSpec spec;
  spec.camera.width = width;
  spec.camera.height = height;
  spec.camera.fx = spec.camera.fy = 500.0;
  spec.camera.cx = width / 2.0;
  spec.camera.cy = height / 2.0;
  TagPlacement t;
  t.family = family;
  t.id = id;
  t.size_m = size_m;
  t.tvec = cv::Vec3d(0.0, 0.0, z);
  t.rvec = sim::rvecFromRollPitchYaw(roll_deg * kDeg, pitch_deg * kDeg, yaw_deg * kDeg);
  spec.tags.push_back(t);
  return spec;
}

void expectSameCorners(const std::array<Point2d, 4>& got, const Quad& want, double tol,
                       const std::string& what) {
  for (int k = 0; k < 4; ++k) {
    EXPECT_NEAR(got[k].x, want.p[k].x, tol) << what << " corner " << k;
    EXPECT_NEAR(got[k].y, want.p[k].y, tol) << what << " corner " << k;
  }
}

// Projects tag coordinates through a detection's homography.
Point2d project(const std::array<double, 9>& H, double x, double y) {
  const double w = H[6] * x + H[7] * y + H[8];
  return Point2d{(H[0] * x + H[1] * y + H[2]) / w, (H[3] * x + H[4] * y + H[5]) / w};
}

// apriltag_to_image's result, freed as test_scene.cpp explains (Debian's libapriltag does not
// export image_u8_destroy; the image is two calloc'ed blocks).
cv::Mat familyCells(const apriltag_family_t* fam, int id) {
  image_u8_t* im = apriltag_to_image(const_cast<apriltag_family_t*>(fam), id);
  cv::Mat cells(im->height, im->width, CV_8UC1);
  for (int y = 0; y < im->height; ++y) {
    for (int x = 0; x < im->width; ++x) cells.at<uint8_t>(y, x) = im->buf[y * im->stride + x];
  }
  std::free(im->buf);
  std::free(im);
  return cells;
}

// Any libapriltag family drawn from apriltag_to_image (for the layouts the sim does not draw):
// the cells, 2 white quiet cells around, warped onto `dst` (the border's outer corners in
// detection order) on a 3x supersampled canvas, then box-downsampled; gray background.
cv::Mat renderFromLibapriltag(const apriltag_family_t* fam, int id, const Quad& dst,
                              cv::Size size) {
  constexpr int kQuiet = 2;
  constexpr int kPx = 12;  // pixels per cell of the flat tag image
  const cv::Mat cells = familyCells(fam, id);
  const int side = fam->total_width + 2 * kQuiet;
  cv::Mat flat(side, side, CV_8UC1, cv::Scalar(215));
  for (int y = 0; y < fam->total_width; ++y) {
    for (int x = 0; x < fam->total_width; ++x) {
      flat.at<uint8_t>(y + kQuiet, x + kQuiet) = cells.at<uint8_t>(y, x) ? 215 : 28;
    }
  }
  cv::Mat big;
  cv::resize(flat, big, cv::Size(side * kPx, side * kPx), 0, 0, cv::INTER_NEAREST);
  const int border_start = kQuiet + (fam->total_width - fam->width_at_border) / 2;
  const double lo = border_start * kPx - 0.5;
  const double hi = (border_start + fam->width_at_border) * kPx - 0.5;
  const std::vector<cv::Point2f> src = {{float(lo), float(hi)},
                                        {float(hi), float(hi)},
                                        {float(hi), float(lo)},
                                        {float(lo), float(lo)}};
  std::vector<cv::Point2f> dst_canvas;
  for (const Point2d& p : dst.p) {
    dst_canvas.emplace_back(static_cast<float>(3 * p.x + 1), static_cast<float>(3 * p.y + 1));
  }
  const cv::Mat w = cv::getPerspectiveTransform(src, dst_canvas);
  cv::Mat canvas;
  cv::warpPerspective(big, canvas, w, cv::Size(size.width * 3, size.height * 3), cv::INTER_LINEAR,
                      cv::BORDER_CONSTANT, cv::Scalar(120));
  cv::Mat out;
  cv::resize(canvas, out, size, 0, 0, cv::INTER_AREA);
  return out;
}

// A convex quad: a square of `side` px centred at (cx, cy), turned by `angle`, corners moved by
// up to `jitter` * side.
Quad randomQuad(std::mt19937_64* rng, double cx, double cy, double side, double jitter) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_real_distribution<double> ang(0.0, 2 * M_PI);
  const double a = ang(*rng);
  Quad q;
  const double tx[4] = {-1, 1, 1, -1};
  const double ty[4] = {1, 1, -1, -1};
  for (int k = 0; k < 4; ++k) {
    const double x = tx[k] * side / 2 + u(*rng) * jitter * side;
    const double y = ty[k] * side / 2 + u(*rng) * jitter * side;
    q.p[k] =
        Point2d{cx + std::cos(a) * x - std::sin(a) * y, cy + std::sin(a) * x + std::cos(a) * y};
  }
  return q;
}

// ---- Families ----------------------------------------------------------------------------------

TEST(Decode, EveryKnownFamilyIsCreatedFromLibapriltag) {
  const std::vector<std::string> names = TagFamily::knownNames();
  EXPECT_GE(names.size(), 9u);
  for (const std::string& n : names) {
    TagFamily f;
    const Status st = TagFamily::create(n, &f);
    ASSERT_TRUE(st.ok()) << st.toString();
    ASSERT_TRUE(f.valid());
    EXPECT_EQ(f.name(), n);
    EXPECT_EQ(std::string(f.get()->name), n);
    EXPECT_GT(f.get()->ncodes, 0u);
  }
  TagFamily f;
  const Status st = TagFamily::create("tag99h99", &f);
  EXPECT_EQ(st.code, StatusCode::kInvalidArgument);
  EXPECT_NE(st.message.find("tag99h99"), std::string::npos) << st.message;
  EXPECT_NE(st.message.find("tag36h11"), std::string::npos) << st.message;
  EXPECT_NE(st.message.find("tagStandard41h12"), std::string::npos) << st.message;
  EXPECT_FALSE(f.valid());
  EXPECT_EQ(TagFamily::create("tag36h11", nullptr).code, StatusCode::kInvalidArgument);
}

TEST(Decode, TagFamilyMovesOwnership) {
  TagFamily a;
  ASSERT_TRUE(TagFamily::create("tag25h9", &a).ok());
  const apriltag_family_t* raw = a.get();
  TagFamily b(std::move(a));
  EXPECT_FALSE(a.valid());
  EXPECT_EQ(b.get(), raw);
  TagFamily c;
  ASSERT_TRUE(TagFamily::create("tag16h5", &c).ok());
  c = std::move(b);  // destroys c's tag16h5
  EXPECT_EQ(c.get(), raw);
  EXPECT_EQ(c.name(), "tag25h9");
  EXPECT_FALSE(b.valid());
}

TEST(Decode, BadOptionsAndArgumentsAreErrors) {
  DecoderOptions opt;
  opt.max_hamming = 4;
  Decoder d = makeDecoder({"tag36h11"}, opt);
  EXPECT_EQ(d.status().code, StatusCode::kInvalidArgument);
  cv::Mat img(64, 64, CV_8UC1, cv::Scalar(128));
  std::vector<Detection> out;
  EXPECT_EQ(d.decode(viewOf(img), Quad(), &out).code, StatusCode::kInvalidArgument);
  opt = DecoderOptions();
  opt.decode_sharpening = std::nan("");
  EXPECT_FALSE(makeDecoder({"tag36h11"}, opt).status().ok());
  opt = DecoderOptions();
  opt.max_border_error_fraction = 1.5;
  EXPECT_FALSE(makeDecoder({"tag36h11"}, opt).status().ok());
  EXPECT_FALSE(Decoder(std::vector<TagFamily>()).status().ok());
  std::vector<TagFamily> empty(1);
  EXPECT_FALSE(Decoder(std::move(empty)).status().ok());

  Decoder good = makeDecoder({"tag36h11"});
  ASSERT_TRUE(good.status().ok());
  EXPECT_EQ(good.decode(viewOf(img), Quad(), nullptr).code, StatusCode::kInvalidArgument);
  EXPECT_EQ(good.decode(ImageView<const uint8_t>(), Quad(), &out).code,
            StatusCode::kInvalidArgument);
  cv::Mat tiny(1, 1, CV_8UC1, cv::Scalar(0));
  EXPECT_EQ(good.decode(viewOf(tiny), Quad(), &out).code, StatusCode::kInvalidArgument);
  EXPECT_TRUE(out.empty());
}

// ---- Hamming lookup ----------------------------------------------------------------------------

int bruteForceNearest(const apriltag_family_t* f, uint64_t word, int max_hamming, int* hamming) {
  int best = -1, best_d = max_hamming + 1;
  bool tie = false;
  for (uint32_t i = 0; i < f->ncodes; ++i) {
    const int d = __builtin_popcountll(f->codes[i] ^ word);
    if (d < best_d) {
      best_d = d;
      best = static_cast<int>(i);
      tie = false;
    } else if (d == best_d) {
      tie = true;
    }
  }
  if (best < 0 || tie) return -1;
  *hamming = best_d;
  return best;
}

// Each family corrects at most one bit less than half its minimum distance: tag16h5 (h = 5) 1,
// tagCircle21h7 (h = 7) 2, the others 2 at max_hamming 2 and 3 at 3 (h >= 9).
TEST(Decode, FamilyHammingLimit) {
  const std::vector<std::pair<std::string, int>> want_at_3 = {
      {"tag16h5", 1}, {"tagCircle21h7", 2}, {"tag25h9", 3}, {"tag36h11", 3}, {"tagStandard41h12", 3}};
  for (const auto& w : want_at_3) {
    Decoder d = makeDecoder({w.first}, DecoderOptions());
    ASSERT_TRUE(d.status().ok()) << w.first;
    EXPECT_EQ(familyHammingLimit(d.families()[0], 3), w.second) << w.first;
    EXPECT_EQ(familyHammingLimit(d.families()[0], 2), std::min(2, w.second)) << w.first;
    EXPECT_EQ(familyHammingLimit(d.families()[0], 0), 0) << w.first;
  }
}

TEST(Decode, PigeonholeLookupEqualsBruteForce) {
  std::mt19937_64 rng(7);
  for (const std::string& name :
       std::vector<std::string>{"tag36h11", "tag16h5", "tag25h9", "tagStandard41h12"}) {
    for (int mh = 0; mh <= 3; ++mh) {
      DecoderOptions opt;
      opt.max_hamming = mh;
      const auto t0 = std::chrono::steady_clock::now();
      Decoder d = makeDecoder({name}, opt);
      const double build_ms =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      ASSERT_TRUE(d.status().ok()) << d.status().toString();
      EXPECT_LT(build_ms, 500.0);
      const apriltag_family_t* f = d.families()[0].get();
      if (name == "tag36h11") {
        std::printf("[ lookup   ] %s max_hamming %d: %zu bytes, built in %.2f ms\n", name.c_str(),
                    mh, d.lookupBytes(), build_ms);
      }
      const uint64_t mask = (uint64_t{1} << f->nbits) - 1;
      int checked = 0, matched = 0;
      for (int trial = 0; trial < 3000; ++trial) {
        uint64_t word;
        if (trial % 3 == 0) {
          word = rng() & mask;  // mostly no match
        } else {
          // A code with 0..4 random bits flipped.
          word = f->codes[rng() % f->ncodes];
          const int flips = static_cast<int>(rng() % 5);
          for (int k = 0; k < flips; ++k) word ^= uint64_t{1} << (rng() % f->nbits);
        }
        int want_h = -1, got_id = -1, got_h = -1;
        // The lookup corrects at most familyHammingLimit() bits (tag16h5: 1).
        const int want = bruteForceNearest(f, word, familyHammingLimit(d.families()[0], mh), &want_h);
        const bool found = d.matchCode(0, word, &got_id, &got_h);
        ++checked;
        ASSERT_EQ(found, want >= 0) << name << " mh " << mh << " word " << word;
        if (found) {
          ++matched;
          EXPECT_EQ(got_id, want);
          EXPECT_EQ(got_h, want_h);
        }
      }
      EXPECT_GT(matched, 0) << name << " mh " << mh;
      (void)checked;
    }
  }
  // The big families build fast too, and stay small (no neighbour tables).
  for (const std::string& name :
       std::vector<std::string>{"tagCircle49h12", "tagStandard52h13", "tagCustom48h12"}) {
    DecoderOptions opt;
    opt.max_hamming = 3;
    const auto t0 = std::chrono::steady_clock::now();
    Decoder d = makeDecoder({name}, opt);
    const double build_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    ASSERT_TRUE(d.status().ok());
    std::printf("[ lookup   ] %s max_hamming 3: %zu bytes, built in %.2f ms\n", name.c_str(),
                d.lookupBytes(), build_ms);
    EXPECT_LT(build_ms, 500.0);
    EXPECT_LT(d.lookupBytes(), 4u << 20);
    const apriltag_family_t* f = d.families()[0].get();
    for (uint32_t i = 0; i < f->ncodes; i += 97) {
      int id = -1, h = -1;
      ASSERT_TRUE(d.matchCode(0, f->codes[i] ^ 0x7, &id, &h));  // 3 bits off
      EXPECT_EQ(id, static_cast<int>(i));
      EXPECT_EQ(h, 3);
    }
  }
}

// ---- Synthetic tags from ground truth ----------------------------------------------------------

struct Case {
  double roll, pitch, yaw;
};

TEST(Decode, SingleTagsInEveryPoseDecodeWithCanonicalCorners) {
  Decoder dec = makeDecoder({"tag36h11"});
  ASSERT_TRUE(dec.status().ok());
  const std::vector<Case> cases = {{0, 0, 0},  {90, 0, 0},    {180, 0, 0},    {270, 0, 0},
                                   {33, 0, 0}, {-127, 0, 0},  {0, 60, 0},     {0, -60, 0},
                                   {0, 0, 60}, {20, 45, -30}, {200, -35, 50}, {75, 0, -60}};
  int n = 0;
  double min_margin = 1e9;
  for (const Case& c : cases) {
    for (int effects = 0; effects < 2; ++effects) {
      const int id = (n * 53 + 11) % 587;
      SceneSpec spec = oneTag("tag36h11", id, 0.16, 0.8, c.roll, c.pitch, c.yaw);
      if (effects) {
        spec.blur_sigma_px = 0.8;
        spec.noise_sigma = 2.0;
        spec.gain_start = 0.6;
        spec.gain_end = 1.2;
        spec.gain_direction_deg = 30.0 * n;
        spec.seed = 100 + n;
      }
      ++n;
      RenderedScene scene;
      ASSERT_TRUE(sim::renderScene(spec, &scene).ok());
      const Quad gt = quadOf(scene.truth[0]);
      const std::string what = "id " + std::to_string(id) + " roll " + std::to_string(c.roll) +
                               " pitch " + std::to_string(c.pitch) + " yaw " +
                               std::to_string(c.yaw) + (effects ? " +effects" : "");
      for (int shift = 0; shift < 4; ++shift) {
        std::vector<Detection> out;
        ASSERT_TRUE(dec.decode(viewOf(scene.image), shifted(gt, shift), &out).ok());
        ASSERT_EQ(out.size(), 1u) << what << " shift " << shift;
        const Detection& d = out[0];
        EXPECT_EQ(d.family, "tag36h11");
        EXPECT_EQ(d.id, id) << what;
        EXPECT_EQ(d.hamming, 0) << what;
        EXPECT_GT(d.decision_margin, 40.0) << what;
        min_margin = std::min(min_margin, d.decision_margin);
        expectSameCorners(d.p, gt, 1e-12, what + " shift " + std::to_string(shift));
        // H is the rotated homography: it takes the tag's corners and centre to the pixels.
        const double tx[4] = {-1, 1, 1, -1}, ty[4] = {1, 1, -1, -1};
        for (int k = 0; k < 4; ++k) {
          const Point2d p = project(d.H, tx[k], ty[k]);
          EXPECT_NEAR(p.x, gt.p[k].x, 1e-6);
          EXPECT_NEAR(p.y, gt.p[k].y, 1e-6);
        }
        EXPECT_NEAR(d.c.x, scene.truth[0].centre.x, 1e-6) << what;
        EXPECT_NEAR(d.c.y, scene.truth[0].centre.y, 1e-6) << what;
      }
    }
  }
  std::printf("[ poses    ] %d scenes x 4 corner starts, smallest margin %.1f\n", n, min_margin);
}

TEST(Decode, ClockwiseQuadIsReorderedAndAMirroredTagIsNot) {
  Decoder dec = makeDecoder({"tag36h11"});
  for (int id : {0, 42, 300, 586}) {
    RenderedScene scene;
    ASSERT_TRUE(sim::renderScene(oneTag("tag36h11", id, 0.16, 0.8, 15, 20, 0), &scene).ok());
    const Quad gt = quadOf(scene.truth[0]);
    Quad cw;  // the same corners, clockwise
    for (int k = 0; k < 4; ++k) cw.p[k] = gt.p[(4 - k) % 4];
    std::vector<Detection> out;
    ASSERT_TRUE(dec.decode(viewOf(scene.image), cw, &out).ok());
    ASSERT_EQ(out.size(), 1u);
    EXPECT_EQ(out[0].id, id);
    expectSameCorners(out[0].p, gt, 1e-12, "clockwise input");

    // A tag seen in a mirror reads as a mirrored code, which is not in the family.
    cv::Mat mirrored;
    cv::flip(scene.image, mirrored, 1);
    Quad m;
    for (int k = 0; k < 4; ++k) m.p[k] = Point2d{scene.image.cols - 1 - gt.p[k].x, gt.p[k].y};
    out.clear();
    ASSERT_TRUE(dec.decode(viewOf(mirrored), m, &out).ok());
    EXPECT_TRUE(out.empty()) << "mirrored id " << id << " decoded as " << out[0].id;
  }
}

TEST(Decode, MultiFamilyDecoderReportsOnlyTheRightFamily) {
  Decoder dec = makeDecoder({"tag36h11", "tag25h9", "tag16h5", "tagCircle21h7"});
  ASSERT_TRUE(dec.status().ok());
  for (const std::string fam : {"tag36h11", "tag25h9", "tag16h5", "tagCircle21h7"}) {
    RenderedScene scene;
    ASSERT_TRUE(sim::renderScene(oneTag(fam, 3, 0.16, 0.8, 40, 10, 20), &scene).ok());
    std::vector<Detection> out;
    ASSERT_TRUE(dec.decode(viewOf(scene.image), quadOf(scene.truth[0]), &out).ok());
    ASSERT_EQ(out.size(), 1u) << fam;
    EXPECT_EQ(out[0].family, fam);
    EXPECT_EQ(out[0].id, 3);
    EXPECT_EQ(out[0].hamming, 0);
  }
}

// Every id of the families the sim draws, small (about 4 px per cell) and turned a little.
void decodeAllIds(const std::string& family, int stride) {
  DecoderOptions opt;
  Decoder dec = makeDecoder({family}, opt);
  ASSERT_TRUE(dec.status().ok());
  const apriltag_family_t* f = dec.families()[0].get();
  int tried = 0, good = 0;
  double min_margin = 1e9;
  for (uint32_t id = 0; id < f->ncodes; id += stride) {
    // Tag edge ~ 4.5 px per border cell.
    const double size = 0.01 * f->width_at_border * 0.9;
    SceneSpec spec = oneTag(family, static_cast<int>(id), size, 1.0, (id * 37) % 360,
                            (id % 7) * 5.0, 0.0, 96, 96);
    spec.blur_sigma_px = 0.6;
    spec.noise_sigma = 1.0;
    spec.seed = id + 1;
    RenderedScene scene;
    ASSERT_TRUE(sim::renderScene(spec, &scene).ok());
    std::vector<Detection> out;
    ASSERT_TRUE(dec.decode(viewOf(scene.image), quadOf(scene.truth[0]), &out).ok());
    ++tried;
    if (out.size() == 1 && out[0].id == static_cast<int>(id) && out[0].hamming == 0) {
      ++good;
      min_margin = std::min(min_margin, out[0].decision_margin);
    } else {
      ADD_FAILURE() << family << " id " << id << ": " << out.size() << " detections"
                    << (out.empty() ? "" : ", id " + std::to_string(out[0].id));
    }
  }
  std::printf("[ all ids  ] %s: %d / %d decode with hamming 0, smallest margin %.1f\n",
              family.c_str(), good, tried, min_margin);
}

TEST(Decode, AllIdsTag36h11) { decodeAllIds("tag36h11", 1); }
TEST(Decode, AllIdsTag25h9) { decodeAllIds("tag25h9", 1); }
TEST(Decode, AllIdsTag16h5) { decodeAllIds("tag16h5", 1); }
TEST(Decode, AllIdsTagCircle21h7) { decodeAllIds("tagCircle21h7", 1); }
TEST(Decode, SomeIdsTag36h10) { decodeAllIds("tag36h10", 7); }

// The layouts with bits outside the border, drawn from apriltag_to_image (the sim does not draw
// them), plus the classic ones through the same path.
TEST(Decode, EveryFamilyThroughLibapriltagsOwnRendering) {
  std::mt19937_64 rng(11);
  for (const std::string& name : TagFamily::knownNames()) {
    Decoder dec = makeDecoder({name});
    ASSERT_TRUE(dec.status().ok());
    const apriltag_family_t* f = dec.families()[0].get();
    int good = 0, tried = 0;
    for (int trial = 0; trial < 40; ++trial) {
      const int id = trial == 0   ? 0
                     : trial == 1 ? static_cast<int>(f->ncodes) - 1
                                  : static_cast<int>(rng() % f->ncodes);
      // ~7 px per border cell, turned and with some perspective.
      const double side = 7.0 * f->width_at_border;
      const Quad q = randomQuad(&rng, 80, 80, side, 0.08);
      const cv::Mat img = renderFromLibapriltag(f, id, q, cv::Size(160, 160));
      for (int shift = 0; shift < 4; shift += 3) {
        std::vector<Detection> out;
        ASSERT_TRUE(dec.decode(viewOf(img), shifted(q, shift), &out).ok());
        ++tried;
        if (out.size() == 1 && out[0].id == id && out[0].hamming == 0) {
          ++good;
          expectSameCorners(out[0].p, q, 1e-12, name);
        } else {
          ADD_FAILURE() << name << " id " << id << " shift " << shift << ": " << out.size()
                        << " detections";
        }
      }
    }
    std::printf("[ family   ] %-17s (reversed_border %d): %d / %d\n", name.c_str(),
                f->reversed_border ? 1 : 0, good, tried);
  }
}

// Quads from a real `quads` stage are off by a fraction of a pixel: 1 px of random corner error
// on the demo scene (its smallest tag has 4.8 px cells) must not lose tags.
TEST(Decode, ToleratesCornerErrors) {
  Decoder dec = makeDecoder({"tag36h11"});
  RenderedScene scene;
  ASSERT_TRUE(sim::renderScene(sim::defaultDemoScene(), &scene).ok());
  std::mt19937_64 rng(21);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (double err : {0.5, 1.0}) {
    int tried = 0, good = 0;
    for (int trial = 0; trial < 100; ++trial) {
      for (const TagGroundTruth& t : scene.truth) {
        Quad q = quadOf(t);
        for (Point2d& p : q.p) {
          p.x += err * u(rng);
          p.y += err * u(rng);
        }
        std::vector<Detection> out;
        ASSERT_TRUE(dec.decode(viewOf(scene.image), q, &out).ok());
        ++tried;
        if (out.size() == 1) {
          EXPECT_EQ(out[0].id, t.id);  // never a wrong id
          good += out[0].id == t.id;
        }
      }
    }
    std::printf("[ jitter   ] corners +-%.1f px: %d / %d decoded\n", err, good, tried);
    EXPECT_GE(good, tried * (err <= 0.5 ? 1.0 : 0.95));
  }
}

// ---- Bit errors --------------------------------------------------------------------------------

// Paints data cells of a tag (ground-truth quad `gt` of `fam`) with the opposite colour.
void flipCells(const apriltag_family_t* fam, const Quad& gt, const std::vector<int>& bits,
               cv::Mat* img) {
  const std::vector<cv::Point2f> src = {{-1, 1}, {1, 1}, {1, -1}, {-1, -1}};
  std::vector<cv::Point2f> dst;
  for (const Point2d& p : gt.p) dst.emplace_back(float(p.x), float(p.y));
  const cv::Matx33d h(cv::getPerspectiveTransform(src, dst));
  const int wab = fam->width_at_border;
  for (int b : bits) {
    const int bx = static_cast<int>(fam->bit_x[b]);
    const int by = static_cast<int>(fam->bit_y[b]);
    auto at = [&](double cx, double cy) {
      const double x = 2.0 * cx / wab - 1.0, y = 2.0 * cy / wab - 1.0;
      const cv::Vec3d p = h * cv::Vec3d(x, y, 1.0);
      return cv::Point2d(p[0] / p[2], p[1] / p[2]);
    };
    const cv::Point2d centre = at(bx + 0.5, by + 0.5);
    const bool white =
        img->at<uint8_t>(int(std::lround(centre.y)), int(std::lround(centre.x))) > 120;
    const double e = 0.02;  // a hair inside the cell
    std::vector<cv::Point> poly;
    for (const cv::Point2d& p : {at(bx + e, by + e), at(bx + 1 - e, by + e),
                                 at(bx + 1 - e, by + 1 - e), at(bx + e, by + 1 - e)}) {
      poly.emplace_back(int(std::lround(p.x * 16)), int(std::lround(p.y * 16)));
    }
    cv::fillConvexPoly(*img, poly, cv::Scalar(white ? 28 : 215), cv::LINE_AA, 4);
  }
}

TEST(Decode, BitErrorsAreCorrectedUpToMaxHamming) {
  DecoderOptions opt2;
  Decoder dec2 = makeDecoder({"tag36h11"}, opt2);
  DecoderOptions opt3;
  opt3.max_hamming = 3;
  Decoder dec3 = makeDecoder({"tag36h11"}, opt3);
  DecoderOptions opt0;
  opt0.max_hamming = 0;
  Decoder dec0 = makeDecoder({"tag36h11"}, opt0);
  const apriltag_family_t* fam = dec2.families()[0].get();
  std::mt19937_64 rng(5);
  for (int trial = 0; trial < 12; ++trial) {
    const int id = static_cast<int>(rng() % 587);
    RenderedScene scene;
    SceneSpec spec = oneTag("tag36h11", id, 0.2, 1.0, trial * 31.0, trial % 2 ? 30 : 0, 0);
    spec.blur_sigma_px = 0.5;
    spec.noise_sigma = 1.0;
    ASSERT_TRUE(sim::renderScene(spec, &scene).ok());
    const Quad gt = quadOf(scene.truth[0]);
    std::vector<int> bits;
    while (bits.size() < 3) {
      const int b = static_cast<int>(rng() % 36);
      if (std::find(bits.begin(), bits.end(), b) == bits.end()) bits.push_back(b);
    }
    for (int flips = 1; flips <= 3; ++flips) {
      cv::Mat img = scene.image.clone();
      flipCells(fam, gt, std::vector<int>(bits.begin(), bits.begin() + flips), &img);
      std::vector<Detection> out2, out3, out0;
      ASSERT_TRUE(dec2.decode(viewOf(img), gt, &out2).ok());
      ASSERT_TRUE(dec3.decode(viewOf(img), gt, &out3).ok());
      ASSERT_TRUE(dec0.decode(viewOf(img), gt, &out0).ok());
      EXPECT_TRUE(out0.empty()) << "max_hamming 0, " << flips << " flips";
      if (flips <= 2) {
        ASSERT_EQ(out2.size(), 1u) << "id " << id << " flips " << flips;
        EXPECT_EQ(out2[0].id, id);
        EXPECT_EQ(out2[0].hamming, flips);
        expectSameCorners(out2[0].p, gt, 1e-12, "flipped");
      } else {
        EXPECT_TRUE(out2.empty()) << "3 flips must be rejected at max_hamming 2";
      }
      ASSERT_EQ(out3.size(), 1u) << "id " << id << " flips " << flips;
      EXPECT_EQ(out3[0].id, id);
      EXPECT_EQ(out3[0].hamming, flips);
    }
  }
}

// ---- Against libapriltag -----------------------------------------------------------------------

struct AprilDetection {
  int id, hamming;
  double margin;
  Quad quad;  // OpenCV pixel convention
};

std::vector<AprilDetection> runLibapriltag(const cv::Mat& gray, const std::string& family) {
  TagFamily fam;
  EXPECT_TRUE(TagFamily::create(family, &fam).ok());
  apriltag_detector_t* det = apriltag_detector_create();
  apriltag_detector_add_family_bits(det, const_cast<apriltag_family_t*>(fam.get()), 2);
  det->quad_decimate = 1.0f;
  det->refine_edges = true;
  det->nthreads = 1;
  image_u8_t im = {gray.cols, gray.rows, static_cast<int32_t>(gray.step), gray.data};
  zarray_t* found = apriltag_detector_detect(det, &im);
  std::vector<AprilDetection> result;
  for (int i = 0; i < zarray_size(found); ++i) {
    apriltag_detection_t* d = nullptr;
    zarray_get(found, i, &d);
    AprilDetection a;
    a.id = d->id;
    a.hamming = d->hamming;
    a.margin = d->decision_margin;
    // AprilTag 3 puts pixel centres at +0.5.
    for (int k = 0; k < 4; ++k) a.quad.p[k] = Point2d{d->p[k][0] - 0.5, d->p[k][1] - 0.5};
    result.push_back(a);
  }
  apriltag_detections_destroy(found);
  apriltag_detector_destroy(det);
  return result;
}

SceneSpec gridScene(uint64_t seed) {
  SceneSpec spec = sim::defaultDemoScene();
  spec.tags.clear();
  spec.seed = seed;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int row = 0; row < 3; ++row) {
    for (int col = 0; col < 4; ++col) {
      TagPlacement t;
      t.id = static_cast<int>(rng() % 587);
      t.size_m = 0.1 + 0.06 * u(rng);
      const double z = 0.9 + 1.2 * u(rng);
      const double px = 100 + col * 180.0, py = 90 + row * 150.0;
      t.tvec = cv::Vec3d((px - 376) / 600 * z, (py - 240) / 600 * z, z);
      t.rvec = sim::rvecFromRollPitchYaw(360 * u(rng) * kDeg, (u(rng) - 0.5) * 80 * kDeg,
                                         (u(rng) - 0.5) * 80 * kDeg);
      spec.tags.push_back(t);
    }
  }
  return spec;
}

TEST(Decode, AgreesWithLibapriltagOnItsOwnQuads) {
  Decoder dec = makeDecoder({"tag36h11"});
  std::vector<SceneSpec> specs = {sim::defaultDemoScene(), gridScene(1), gridScene(2),
                                  gridScene(3)};
  specs[3].blur_sigma_px = 1.2;
  specs[3].noise_sigma = 4.0;
  int compared = 0;
  double ratio_sum = 0, ratio_min = 1e9, ratio_max = 0;
  for (size_t s = 0; s < specs.size(); ++s) {
    RenderedScene scene;
    ASSERT_TRUE(sim::renderScene(specs[s], &scene).ok());
    const std::vector<AprilDetection> ref = runLibapriltag(scene.image, "tag36h11");
    EXPECT_GE(ref.size(), specs[s].tags.size() - 2) << "scene " << s;
    for (const AprilDetection& a : ref) {
      std::vector<Detection> out;
      ASSERT_TRUE(dec.decode(viewOf(scene.image), a.quad, &out).ok());
      ASSERT_EQ(out.size(), 1u) << "scene " << s << " id " << a.id;
      EXPECT_EQ(out[0].id, a.id);
      EXPECT_EQ(out[0].hamming, a.hamming);
      // libapriltag's corners are already in the canonical order: no rotation.
      expectSameCorners(out[0].p, a.quad, 1e-12, "libapriltag quad");
      const double ratio = out[0].decision_margin / a.margin;
      ratio_sum += ratio;
      ratio_min = std::min(ratio_min, ratio);
      ratio_max = std::max(ratio_max, ratio);
      ++compared;
      EXPECT_GT(ratio, 0.75) << "id " << a.id << " ours " << out[0].decision_margin << " theirs "
                             << a.margin;
      EXPECT_LT(ratio, 1.33) << "id " << a.id << " ours " << out[0].decision_margin << " theirs "
                             << a.margin;
    }
  }
  ASSERT_GT(compared, 30);
  std::printf(
      "[ apriltag ] %d detections: same ids and hamming; margin ours/libapriltag mean "
      "%.3f, min %.3f, max %.3f\n",
      compared, ratio_sum / compared, ratio_min, ratio_max);
}

// Real photos: AprilTag 3's own regression images (test/data/apriltag-test) and ViSP's (GPL-2,
// not in the repository: ../shared/peer-data/visp-apriltag when present), with their published
// corners.
TEST(Decode, PeerPhotosDecodeFromTheirPublishedCorners) {
  const std::string data = std::string(RAVVEN_SOURCE_DIR) + "/test/data/apriltag-test";
  const std::string visp_dir = std::string(RAVVEN_SHARED_DIR) + "/peer-data/visp-apriltag";
  Decoder dec = makeDecoder({"tag36h11"});
  int total = 0, decoded = 0, canonical = 0;
  for (const char* stem :
       {"33369213973_9d9bb4cc96_c", "34085369442_304b6bafd9_c", "34139872896_defdb2f8d9_c"}) {
    const cv::Mat img = cv::imread(data + "/" + stem + ".jpg", cv::IMREAD_GRAYSCALE);
    std::ifstream txt(data + "/" + stem + ".txt");
    ASSERT_TRUE(!img.empty() && txt) << "test data missing from the checkout: " << data << "/" << stem;
    std::string line;
    while (std::getline(txt, line)) {
      for (char& ch : line) {
        if (ch == ',' || ch == '(' || ch == ')') ch = ' ';
      }
      std::istringstream is(line);
      int id;
      Quad q;
      if (!(is >> id)) continue;
      for (int k = 0; k < 4; ++k) {
        is >> q.p[k].x >> q.p[k].y;
        q.p[k].x -= 0.5;
        q.p[k].y -= 0.5;
      }
      ++total;
      std::vector<Detection> out;
      ASSERT_TRUE(dec.decode(viewOf(img), q, &out).ok());
      if (out.size() == 1 && out[0].id == id) {
        ++decoded;
        bool same = true;
        for (int k = 0; k < 4; ++k)
          same = same && out[0].p[k].x == q.p[k].x && out[0].p[k].y == q.p[k].y;
        canonical += same;
      }
    }
  }
  // ViSP: `v u` rows (OpenCV pixel convention assumed, as ViSP's), one label line per tag.
  std::ifstream gt(visp_dir + "/ground_truth_detection.txt");
  const cv::Mat visp = gt ? cv::imread(visp_dir + "/AprilTag.png", cv::IMREAD_GRAYSCALE) : cv::Mat();
  int visp_total = 0, visp_decoded = 0;
  if (visp.empty() || !gt) {
    std::printf("[ peer     ] optional ViSP photo (GPL-2, not in the repository) not found at %s: left out\n",
                visp_dir.c_str());
  } else {
    std::string label;
    while (gt >> label) {
      const int id = std::atoi(label.substr(label.rfind('_') + 1).c_str());
      Quad q;
      for (int k = 0; k < 4; ++k) gt >> q.p[k].y >> q.p[k].x;
      ++visp_total;
      std::vector<Detection> out;
      ASSERT_TRUE(dec.decode(viewOf(visp), q, &out).ok());
      visp_decoded += out.size() == 1 && out[0].id == id;
    }
  }
  std::printf(
      "[ peer     ] apriltag-test: %d / %d decoded (%d with libapriltag's corner order "
      "unchanged); visp: %d / %d\n",
      decoded, total, canonical, visp_decoded, visp_total);
  EXPECT_EQ(decoded, total);
  EXPECT_EQ(canonical, decoded);
  EXPECT_EQ(visp_decoded, visp_total);
}

// ---- False positives and hostile quads ---------------------------------------------------------

int countDetections(const Decoder& dec, const cv::Mat& img, int quads, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> ux(0, img.cols), uy(0, img.rows), us(8, 120);
  std::uniform_real_distribution<double> uj(0, 0.3);
  int found = 0;
  for (int i = 0; i < quads; ++i) {
    Quad q = randomQuad(&rng, ux(rng), uy(rng), us(rng), uj(rng));
    if (rng() & 1) std::swap(q.p[1], q.p[3]);  // either winding
    std::vector<Detection> out;
    EXPECT_TRUE(dec.decode(viewOf(img), q, &out).ok());
    found += static_cast<int>(out.size());
  }
  return found;
}

TEST(Decode, NoFalsePositivesOnNoiseCheckerboardsOrBlankQuads) {
  Decoder dec = makeDecoder({"tag36h11"});
  DecoderOptions no_border;
  no_border.max_border_error_fraction = 1.0;  // AprilTag 3's behaviour, for the record
  Decoder dec_nb = makeDecoder({"tag36h11"}, no_border);
  cv::Mat noise(480, 752, CV_8UC1);
  cv::RNG cvrng(3);
  cvrng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  cv::Mat smooth_noise;  // blobs about a cell wide, harder than white noise
  cv::GaussianBlur(noise, smooth_noise, cv::Size(0, 0), 2.0);
  cv::normalize(smooth_noise, smooth_noise, 0, 255, cv::NORM_MINMAX);
  cv::Mat checker(480, 752, CV_8UC1);
  for (int y = 0; y < checker.rows; ++y) {
    for (int x = 0; x < checker.cols; ++x) {
      checker.at<uint8_t>(y, x) = ((x / 12 + y / 12) % 2) ? 220 : 30;
    }
  }
  const int kQuads = 10000;
  const int fp_noise = countDetections(dec, noise, kQuads, 1);
  const int fp_smooth = countDetections(dec, smooth_noise, kQuads, 2);
  const int fp_checker = countDetections(dec, checker, kQuads, 3);
  const int nb_noise = countDetections(dec_nb, noise, kQuads, 1);
  const int nb_smooth = countDetections(dec_nb, smooth_noise, kQuads, 2);
  const int nb_checker = countDetections(dec_nb, checker, kQuads, 3);
  std::printf(
      "[ false +  ] %d quads each: noise %d, smooth noise %d, checkerboard %d "
      "(border check off: %d, %d, %d)\n",
      kQuads, fp_noise, fp_smooth, fp_checker, nb_noise, nb_smooth, nb_checker);
  EXPECT_EQ(fp_noise, 0);
  EXPECT_EQ(fp_smooth, 0);
  EXPECT_EQ(fp_checker, 0);

  // Blank quads never decode: no contrast.
  cv::Mat white(100, 100, CV_8UC1, cv::Scalar(255));
  cv::Mat gray(100, 100, CV_8UC1, cv::Scalar(128));
  Quad q;
  q.p = {Point2d{20, 80}, Point2d{80, 80}, Point2d{80, 20}, Point2d{20, 20}};
  for (const cv::Mat* m : {&white, &gray}) {
    std::vector<Detection> out;
    ASSERT_TRUE(dec_nb.decode(viewOf(*m), q, &out).ok());
    EXPECT_TRUE(out.empty());
  }
}

TEST(Decode, HostileQuadsNeverCrashAndNeverDecode) {
  Decoder dec = makeDecoder(TagFamily::knownNames());
  ASSERT_TRUE(dec.status().ok());
  RenderedScene scene;
  ASSERT_TRUE(sim::renderScene(sim::defaultDemoScene(), &scene).ok());
  const ImageView<const uint8_t> img = viewOf(scene.image);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const Quad gt = quadOf(scene.truth[0]);
  std::vector<Quad> bad;
  auto make = [](std::array<Point2d, 4> p) {
    Quad q;
    q.p = p;
    return q;
  };
  bad.push_back(make({Point2d{nan, 0}, Point2d{10, 10}, Point2d{10, 0}, Point2d{0, 0}}));
  bad.push_back(make({Point2d{0, nan}, Point2d{nan, nan}, Point2d{nan, 0}, Point2d{0, 0}}));
  bad.push_back(make({Point2d{inf, 0}, Point2d{10, 10}, Point2d{10, 0}, Point2d{0, 0}}));
  bad.push_back(make(
      {Point2d{-1e30, 1e30}, Point2d{1e30, 1e30}, Point2d{1e30, -1e30}, Point2d{-1e30, -1e30}}));
  bad.push_back(
      make({Point2d{-1e7, 1e7}, Point2d{1e7, 1e7}, Point2d{1e7, -1e7}, Point2d{-1e7, -1e7}}));
  bad.push_back(make({Point2d{-5e5, 5e5}, Point2d{5e5, 5e5}, Point2d{5e5, -5e5},
                      Point2d{-5e5, -5e5}}));  // covers the whole image
  bad.push_back(make({Point2d{0, 0}, Point2d{10, 10}, Point2d{20, 20}, Point2d{30, 30}}));
  bad.push_back(make({Point2d{50, 50}, Point2d{50, 50}, Point2d{50, 50}, Point2d{50, 50}}));
  bad.push_back(make({Point2d{50, 60}, Point2d{60, 60}, Point2d{60, 60}, Point2d{50, 50}}));
  bad.push_back(make({gt.p[0], gt.p[2], gt.p[1], gt.p[3]}));  // bow tie
  const Point2d mid{(gt.p[0].x + gt.p[2].x) / 2, (gt.p[0].y + gt.p[2].y) / 2};
  bad.push_back(make({gt.p[0], mid, gt.p[2], gt.p[3]}));  // concave (a straight angle)
  const Point2d dent{0.7 * mid.x + 0.3 * gt.p[3].x, 0.7 * mid.y + 0.3 * gt.p[3].y};
  bad.push_back(make({gt.p[0], gt.p[1], gt.p[2], dent}));  // concave
  bad.push_back(make({Point2d{100, 100.01}, Point2d{100.01, 100.01}, Point2d{100.01, 100},
                      Point2d{100, 100}}));  // tiny
  bad.push_back(make({Point2d{-30, 20}, Point2d{20, 20}, Point2d{20, -30}, Point2d{-30, -30}}));
  bad.push_back(make({Point2d{740, 470}, Point2d{800, 470}, Point2d{800, 410}, Point2d{740, 410}}));
  bad.push_back(
      make({Point2d{-900, -100}, Point2d{-800, -100}, Point2d{-800, -200}, Point2d{-900, -200}}));
  // Strong perspective: the vanishing line of the plane crosses the sampled area.
  bad.push_back(
      make({Point2d{100, 300}, Point2d{400, 300}, Point2d{250.2, 100}, Point2d{249.8, 100}}));
  for (size_t i = 0; i < bad.size(); ++i) {
    for (int shift = 0; shift < 4; ++shift) {
      std::vector<Detection> out;
      const Status st = dec.decode(img, shifted(bad[i], shift), &out);
      EXPECT_TRUE(st.ok()) << i;
      EXPECT_TRUE(out.empty()) << "hostile quad " << i;
    }
  }
  // Random garbage, including non-finite values and huge coordinates.
  std::mt19937_64 rng(99);
  std::uniform_real_distribution<double> wide(-2000, 2000);
  int found = 0;
  for (int i = 0; i < 20000; ++i) {
    Quad q;
    for (Point2d& p : q.p) {
      const uint64_t r = rng() % 100;
      p.x = r == 0 ? nan : r == 1 ? inf : r == 2 ? 1e300 : wide(rng);
      p.y = r == 3 ? -inf : r == 4 ? -1e300 : wide(rng);
    }
    std::vector<Detection> out;
    ASSERT_TRUE(dec.decode(img, q, &out).ok());
    found += static_cast<int>(out.size());
  }
  EXPECT_EQ(found, 0);
  // Odd image strides and a 2x2 image.
  cv::Mat two(2, 2, CV_8UC1, cv::Scalar(100));
  std::vector<Detection> out;
  EXPECT_TRUE(dec.decode(viewOf(two), gt, &out).ok());
  Quad inside = make({Point2d{0.2, 0.8}, Point2d{0.8, 0.8}, Point2d{0.8, 0.2}, Point2d{0.2, 0.2}});
  EXPECT_TRUE(dec.decode(viewOf(two), inside, &out).ok());
  EXPECT_TRUE(out.empty());
}

TEST(Decode, TagsCutByTheImageEdge) {
  Decoder dec = makeDecoder({"tag36h11"});
  // Tag fully inside, white ring half outside: still decodes (the outer ring may leave the
  // image); tag crossing the edge: no detection, no error.
  for (double shift_px : {0.0, 3.0, 30.0}) {
    SceneSpec spec = oneTag("tag36h11", 9, 0.16, 1.0);  // 80 px, 10 px per cell
    RenderedScene scene;
    ASSERT_TRUE(sim::renderScene(spec, &scene).ok());
    // Crop the image so that the left border edge sits `shift_px` px left of column 4.
    const int left =
        static_cast<int>(std::lround(scene.truth[0].corners[0].x)) - 4 + static_cast<int>(shift_px);
    const cv::Mat crop =
        scene.image(cv::Rect(left, 0, scene.image.cols - left, scene.image.rows)).clone();
    Quad q = quadOf(scene.truth[0]);
    for (Point2d& p : q.p) p.x -= left;
    std::vector<Detection> out;
    ASSERT_TRUE(dec.decode(viewOf(crop), q, &out).ok());
    if (shift_px == 0.0) {
      ASSERT_EQ(out.size(), 1u);
      EXPECT_EQ(out[0].id, 9);
    } else if (shift_px == 30.0) {
      EXPECT_TRUE(out.empty());
    }
  }
}

// ---- De-duplication ----------------------------------------------------------------------------

Detection det(const std::string& fam, int id, int hamming, double margin, double x, double y,
                 double side) {
  Detection d;
  d.family = fam;
  d.id = id;
  d.hamming = hamming;
  d.decision_margin = margin;
  d.p = {Point2d{x, y + side}, Point2d{x + side, y + side}, Point2d{x + side, y}, Point2d{x, y}};
  d.c = Point2d{x + side / 2, y + side / 2};
  return d;
}

TEST(Decode, DeduplicateKeepsTheBest) {
  std::vector<Detection> d = {
      det("tag36h11", 5, 1, 80, 0, 0, 10),    // 0: overlaps 1 and 2, worse hamming than 2
      det("tag36h11", 5, 0, 30, 2, 2, 10),    // 1: overlaps 0 and 2, hamming 0, low margin
      det("tag36h11", 5, 0, 60, 4, 4, 10),    // 2: best of the cluster
      det("tag36h11", 5, 0, 90, 100, 0, 10),  // 3: same id far away: kept
      det("tag25h9", 5, 2, 10, 1, 1, 10),     // 4: other family: kept
      det("tag36h11", 6, 2, 10, 3, 3, 10),    // 5: other id: kept
      det("tag36h11", 7, 0, 50, 50, 50, 10),  // 6: exact duplicate of 7, equal quality
      det("tag36h11", 7, 0, 50, 50, 50, 10),  // 7: dropped (the earlier one wins)
      det("tag36h11", 8, 0, 50, 200, 200, 10),
      det("tag36h11", 8, 0, 70, 210, 200, 10),  // touches 8 at x = 210: overlaps, wins
  };
  d[6].c.x = 1;  // tell 6 and 7 apart
  d[7].c.x = 2;
  deduplicate(&d);
  ASSERT_EQ(d.size(), 6u);
  EXPECT_EQ(d[0].decision_margin, 60);  // old 2
  EXPECT_EQ(d[1].c.x, 105);             // old 3
  EXPECT_EQ(d[2].family, "tag25h9");
  EXPECT_EQ(d[3].id, 6);
  EXPECT_EQ(d[4].id, 7);
  EXPECT_EQ(d[4].c.x, 1);
  EXPECT_EQ(d[5].id, 8);
  EXPECT_EQ(d[5].decision_margin, 70);

  // Rotated squares that do not overlap although their bounding boxes do.
  std::vector<Detection> r = {det("tag36h11", 1, 0, 10, 0, 0, 10),
                                 det("tag36h11", 1, 0, 20, 0, 0, 10)};
  r[1].p = {Point2d{15, 13}, Point2d{21, 19}, Point2d{27, 13},
            Point2d{21, 7}};  // diamond right of it
  r[0].p = {Point2d{0, 10}, Point2d{10, 10}, Point2d{14.5, 0}, Point2d{0, 0}};
  deduplicate(&r);
  EXPECT_EQ(r.size(), 2u);
  // Non-finite corners never merge; null and tiny inputs are fine.
  std::vector<Detection> n = {det("tag36h11", 1, 0, 10, 0, 0, 10),
                                 det("tag36h11", 1, 0, 20, 0, 0, 10)};
  n[0].p[0].x = std::nan("");
  deduplicate(&n);
  EXPECT_EQ(n.size(), 2u);
  deduplicate(nullptr);
  std::vector<Detection> none;
  deduplicate(&none);
  EXPECT_TRUE(none.empty());
}

TEST(Decode, DeduplicateOnDecodedSceneQuads) {
  // The same tag found as two slightly different quads: one detection survives.
  Decoder dec = makeDecoder({"tag36h11"});
  RenderedScene scene;
  ASSERT_TRUE(sim::renderScene(sim::defaultDemoScene(), &scene).ok());
  std::vector<Detection> all;
  for (const TagGroundTruth& t : scene.truth) {
    Quad q = quadOf(t);
    ASSERT_TRUE(dec.decode(viewOf(scene.image), q, &all).ok());
    for (Point2d& p : q.p) p.x += 0.3;
    ASSERT_TRUE(dec.decode(viewOf(scene.image), shifted(q, 1), &all).ok());
  }
  ASSERT_EQ(all.size(), 2 * scene.truth.size());
  deduplicate(&all);
  ASSERT_EQ(all.size(), scene.truth.size());
  for (size_t i = 0; i < all.size(); ++i) EXPECT_EQ(all[i].id, scene.truth[i].id);
}

// ---- Threads and timing ------------------------------------------------------------------------

TEST(Decode, OneDecoderManyThreads) {
  Decoder dec = makeDecoder({"tag36h11", "tag25h9"});
  RenderedScene scene;
  ASSERT_TRUE(sim::renderScene(sim::defaultDemoScene(), &scene).ok());
  std::atomic<int> wrong{0};
  std::vector<std::thread> threads;
  for (int k = 0; k < 4; ++k) {
    threads.emplace_back([&, k] {
      for (int rep = 0; rep < 200; ++rep) {
        for (size_t i = 0; i < scene.truth.size(); ++i) {
          std::vector<Detection> out;
          const Status st =
              dec.decode(viewOf(scene.image), shifted(quadOf(scene.truth[i]), (rep + k) % 4), &out);
          if (!st.ok() || out.size() != 1 || out[0].id != scene.truth[i].id) ++wrong;
        }
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(wrong.load(), 0);
}

TEST(Decode, Timing) {
  Decoder dec = makeDecoder({"tag36h11"});
  RenderedScene scene;
  ASSERT_TRUE(sim::renderScene(sim::defaultDemoScene(), &scene).ok());
  std::vector<Quad> tags;
  for (const TagGroundTruth& t : scene.truth) tags.push_back(quadOf(t));
  std::mt19937_64 rng(4);
  std::vector<Quad> random;
  for (int i = 0; i < 1000; ++i)
    random.push_back(
        randomQuad(&rng, 100 + (rng() % 550), 100 + (rng() % 280), 20 + (rng() % 80), 0.1));
  std::vector<Detection> out;
  out.reserve(1 << 16);
#ifdef RAVVEN_SANITIZED
  const int reps = 20;
#else
  const int reps = 2000;
#endif
  auto time = [&](const std::vector<Quad>& quads, int r) {
    const auto t0 = std::chrono::steady_clock::now();
    for (int k = 0; k < r; ++k) {
      for (const Quad& q : quads) {
        dec.decode(viewOf(scene.image), q, &out);
      }
      out.clear();
    }
    const double us =
        std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
    return us / (static_cast<double>(r) * quads.size());
  };
  const double tag_us = time(tags, reps);
  const double random_us = time(random, std::max(1, reps / 100));
  Decoder all = makeDecoder(TagFamily::knownNames());
  const auto t0 = std::chrono::steady_clock::now();
  for (int k = 0; k < reps / 10 + 1; ++k) {
    for (const Quad& q : tags) all.decode(viewOf(scene.image), q, &out);
    out.clear();
  }
  const double all_us =
      std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count() /
      ((reps / 10 + 1) * tags.size());
  std::printf(
      "[ timing   ] tag36h11: %.2f us per decode of a tag quad, %.2f us per random quad; "
      "all %zu families: %.2f us per tag quad\n",
      tag_us, random_us, TagFamily::knownNames().size(), all_us);
  SUCCEED();
}

}  // namespace
}  // namespace ravven_tag
