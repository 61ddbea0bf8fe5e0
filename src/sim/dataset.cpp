// The seeded synthetic benchmark set (sim/dataset.h): frame descriptions with bin labels, and the
// renderer of the distractor patterns (tag frames go through renderScene).
#include "ravven_tag/sim/dataset.h"

#include <apriltag/apriltag.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <opencv2/imgproc.hpp>

#include "ravven_tag/decode.h"

namespace ravven_tag {
namespace sim {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
// Every non-clipped tag's white ring lies this far inside the image, pixels.
constexpr double kRingMarginPx = 3.0;
// Gap between the bounding boxes of two tags' sheets, pixels.
constexpr double kSheetGapPx = 2.0;
constexpr int kPlaceAttempts = 300;
constexpr int kMaxTexture = 3000;  // texels on a side of a distractor texture

// SplitMix64: a tiny, fully specified PRNG (std distributions differ between standard libraries,
// and the set must be the same everywhere).
class Rng {
 public:
  explicit Rng(uint64_t seed) : state_(seed) {}
  uint64_t next() {
    uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  // Uniform in [lo, hi).
  double uniform(double lo, double hi) {
    return lo + (hi - lo) * static_cast<double>(next() >> 11) * (1.0 / 9007199254740992.0);
  }
  // Uniform integer in [lo, hi].
  int integer(int lo, int hi) {
    return lo + static_cast<int>(next() % static_cast<uint64_t>(hi - lo + 1));
  }
  bool chance(double p) { return uniform(0.0, 1.0) < p; }

 private:
  uint64_t state_;
};

uint64_t mixSeed(uint64_t seed, uint64_t index) {
  Rng r(seed ^ (index * 0xD1B54A32D192ED03ull + 0x8CB92BA72F3D8DD7ull));
  return r.next();
}

// Size of a family's printed square, in multiples of the tag size (the outer edge of the
// border): the white ring (libapriltag's total_width) and the sheet with the quiet zone.
struct FamilyGeometry {
  double ring_half = 0.5;
  double sheet_half = 0.5;
  int ncodes = 0;
};

FamilyGeometry familyGeometry(const std::string& family, int quiet_cells) {
  TagFamily owned;
  FamilyGeometry g;
  if (!TagFamily::create(family, &owned).ok()) return g;
  const apriltag_family_t* fam = owned.get();
  g.ring_half = 0.5 * fam->total_width / fam->width_at_border;
  g.sheet_half = 0.5 * (fam->total_width + 2 * quiet_cells) / fam->width_at_border;
  g.ncodes = static_cast<int>(fam->ncodes);
  return g;
}

cv::Matx33d rotationAbout(const cv::Vec3d& axis, double angle) {
  const double n = cv::norm(axis);
  if (n < 1e-15 || std::abs(angle) < 1e-15) return cv::Matx33d::eye();
  const cv::Vec3d k = axis / n;
  const cv::Matx33d kx(0.0, -k[2], k[1], k[2], 0.0, -k[0], -k[1], k[0], 0.0);
  return cv::Matx33d::eye() + std::sin(angle) * kx + (1.0 - std::cos(angle)) * (kx * kx);
}

// Rotation matrix -> Rodrigues vector, through the quaternion (Shepperd's method: stable for
// every angle, including near 180 degrees).
cv::Vec3d rvecOf(const cv::Matx33d& m) {
  const double tr = m(0, 0) + m(1, 1) + m(2, 2);
  double w, x, y, z;
  if (tr > 0) {
    const double s = 2.0 * std::sqrt(tr + 1.0);
    w = 0.25 * s;
    x = (m(2, 1) - m(1, 2)) / s;
    y = (m(0, 2) - m(2, 0)) / s;
    z = (m(1, 0) - m(0, 1)) / s;
  } else if (m(0, 0) > m(1, 1) && m(0, 0) > m(2, 2)) {
    const double s = 2.0 * std::sqrt(1.0 + m(0, 0) - m(1, 1) - m(2, 2));
    w = (m(2, 1) - m(1, 2)) / s;
    x = 0.25 * s;
    y = (m(0, 1) + m(1, 0)) / s;
    z = (m(0, 2) + m(2, 0)) / s;
  } else if (m(1, 1) > m(2, 2)) {
    const double s = 2.0 * std::sqrt(1.0 + m(1, 1) - m(0, 0) - m(2, 2));
    w = (m(0, 2) - m(2, 0)) / s;
    x = (m(0, 1) + m(1, 0)) / s;
    y = 0.25 * s;
    z = (m(1, 2) + m(2, 1)) / s;
  } else {
    const double s = 2.0 * std::sqrt(1.0 + m(2, 2) - m(0, 0) - m(1, 1));
    w = (m(1, 0) - m(0, 1)) / s;
    x = (m(0, 2) + m(2, 0)) / s;
    y = (m(1, 2) + m(2, 1)) / s;
    z = 0.25 * s;
  }
  if (w < 0) w = -w, x = -x, y = -y, z = -z;
  const double vn = std::sqrt(x * x + y * y + z * z);
  if (vn < 1e-15) return cv::Vec3d(0.0, 0.0, 0.0);
  const double angle = 2.0 * std::atan2(vn, w);
  return cv::Vec3d(x, y, z) * (angle / vn);
}

// A plane's pose looking at pixel (u, v) from `distance`: first turned to face the camera along
// the line of sight (its normal on the ray), then tilted by `tilt` about an axis in its own plane
// at angle `axis_angle` from its x axis, after an in-plane rotation `roll`. The angle between the
// normal and the line of sight is then exactly `tilt`.
void poseLookingAt(const CameraModel& cam, double u, double v, double distance, double tilt,
                   double roll, double axis_angle, cv::Matx33d* r, cv::Vec3d* t) {
  cv::Vec3d ray((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1.0);
  ray /= cv::norm(ray);
  const cv::Vec3d z(0.0, 0.0, 1.0);
  const cv::Matx33d face =
      rotationAbout(z.cross(ray), std::acos(std::clamp(z.dot(ray), -1.0, 1.0)));
  const cv::Vec3d ex = face * cv::Vec3d(1.0, 0.0, 0.0);
  const cv::Vec3d ey = face * cv::Vec3d(0.0, 1.0, 0.0);
  const cv::Vec3d axis = std::cos(axis_angle) * ex + std::sin(axis_angle) * ey;
  *r = rotationAbout(axis, tilt) * face * rotationAbout(z, roll);
  *t = ray * distance;
}

bool project(const CameraModel& cam, const cv::Matx33d& r, const cv::Vec3d& t, double x, double y,
             cv::Point2d* p) {
  const cv::Vec3d q = r * cv::Vec3d(x, y, 0.0) + t;
  if (q[2] < 0.02) return false;
  *p = projectPoint(cam, q);
  return true;
}

// Corners of the square of half-size `half` (metres) on the plane, projected; false when any is
// (nearly) behind the camera.
bool projectSquare(const CameraModel& cam, const cv::Matx33d& r, const cv::Vec3d& t, double half,
                   std::array<cv::Point2d, 4>* out) {
  const double sx[4] = {-1, 1, 1, -1}, sy[4] = {1, 1, -1, -1};
  for (int k = 0; k < 4; ++k) {
    if (!project(cam, r, t, sx[k] * half, sy[k] * half, &(*out)[k])) return false;
  }
  return true;
}

cv::Rect2d boundsOf(const std::array<cv::Point2d, 4>& p) {
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  for (const cv::Point2d& q : p) {
    x0 = std::min(x0, q.x), y0 = std::min(y0, q.y);
    x1 = std::max(x1, q.x), y1 = std::max(y1, q.y);
  }
  return cv::Rect2d(x0, y0, x1 - x0, y1 - y0);
}

bool inside(const CameraModel& cam, const cv::Point2d& p, double margin) {
  return p.x >= margin && p.y >= margin && p.x <= cam.width - 1 - margin &&
         p.y <= cam.height - 1 - margin;
}

struct PlacementRequest {
  std::string family = "tag36h11";
  double size_m = 0.16;
  double dist_lo = 1, dist_hi = 2;
  double tilt_lo_deg = 0, tilt_hi_deg = 15;
  bool clipped = false;
};

// One random placement for `req`, or false when it does not fit (ring outside the image for a
// normal tag, no corner outside or none inside for a clipped one, sheet overlapping `taken`).
bool tryPlace(Rng* rng, const CameraModel& cam, const FamilyGeometry& g,
              const PlacementRequest& req, const std::vector<cv::Rect2d>& taken, TagPlacement* tag,
              DatasetTag* label, cv::Rect2d* sheet_box) {
  const double dist = rng->uniform(req.dist_lo, req.dist_hi);
  const double tilt = rng->uniform(req.tilt_lo_deg, req.tilt_hi_deg);
  const double roll = rng->uniform(0.0, 360.0);
  const double axis = rng->uniform(0.0, 2.0 * kPi);
  double u, v;
  if (!req.clipped) {
    u = rng->uniform(0.0, cam.width - 1.0);
    v = rng->uniform(0.0, cam.height - 1.0);
  } else {
    const double size_px = cam.fx * req.size_m / dist;
    const double across = rng->uniform(-0.35, 0.35) * size_px;
    switch (rng->integer(0, 3)) {
      case 0:
        u = across, v = rng->uniform(0.0, cam.height - 1.0);
        break;
      case 1:
        u = cam.width - 1 + across, v = rng->uniform(0.0, cam.height - 1.0);
        break;
      case 2:
        u = rng->uniform(0.0, cam.width - 1.0), v = across;
        break;
      default:
        u = rng->uniform(0.0, cam.width - 1.0), v = cam.height - 1 + across;
        break;
    }
  }
  cv::Matx33d r;
  cv::Vec3d t;
  poseLookingAt(cam, u, v, dist, tilt * kDeg, roll * kDeg, axis, &r, &t);
  std::array<cv::Point2d, 4> corners, ring, sheet;
  if (!projectSquare(cam, r, t, 0.5 * req.size_m, &corners) ||
      !projectSquare(cam, r, t, g.ring_half * req.size_m, &ring) ||
      !projectSquare(cam, r, t, g.sheet_half * req.size_m, &sheet)) {
    return false;
  }
  if (!req.clipped) {
    for (const cv::Point2d& p : ring) {
      if (!inside(cam, p, kRingMarginPx)) return false;
    }
  } else {
    int in = 0;
    for (const cv::Point2d& p : corners) in += inside(cam, p, 1.0) ? 1 : 0;
    if (in == 0 || in == 4) return false;
  }
  const cv::Rect2d box = boundsOf(sheet) & cv::Rect2d(-0.5, -0.5, cam.width, cam.height);
  if (box.area() <= 0) return false;
  for (const cv::Rect2d& o : taken) {
    const cv::Rect2d grown(o.x - kSheetGapPx, o.y - kSheetGapPx, o.width + 2 * kSheetGapPx,
                           o.height + 2 * kSheetGapPx);
    if ((grown & box).area() > 0) return false;
  }
  tag->family = req.family;
  tag->size_m = req.size_m;
  tag->rvec = rvecOf(r);
  tag->tvec = t;
  label->distance_m = dist;
  label->tilt_deg = tilt;
  label->roll_deg = roll;
  label->distance_bin = distanceBinOf(dist);
  label->angle_bin = angleBinOf(tilt);
  label->clipped = req.clipped;
  *sheet_box = box;
  return true;
}

void randomEffects(Rng* rng, bool effects, SceneSpec* s) {
  s->seed = rng->next();
  s->background_gray = rng->uniform(70.0, 170.0);
  s->paper_gray = rng->uniform(175.0, 235.0);
  s->ink_gray = rng->uniform(15.0, 55.0);
  if (!effects) return;
  s->texture_amplitude = rng->uniform(0.0, 12.0);
  s->texture_scale_px = rng->uniform(20.0, 60.0);
  s->gain_start = rng->uniform(0.5, 1.3);
  s->gain_end = rng->uniform(0.5, 1.3);
  s->gain_direction_deg = rng->uniform(0.0, 360.0);
  s->blur_sigma_px = rng->uniform(0.0, 1.5);
  s->noise_sigma = rng->uniform(0.0, 6.0);
}

// Distinct random ids of a code book of `ncodes`.
int freshId(Rng* rng, int ncodes, const std::vector<TagPlacement>& used) {
  for (;;) {
    const int id = rng->integer(0, ncodes - 1);
    bool dup = false;
    for (const TagPlacement& t : used) dup = dup || t.id == id;
    if (!dup) return id;
  }
}

// Fills frame->scene.tags (and frame->tags) with 2..6 tags of `req` (fewer when they do not fit,
// at least one), then, when asked, an occluder over one of them and an extra clipped tag.
void placeTags(Rng* rng, const PlacementRequest& req, bool extras, DatasetFrame* frame) {
  const CameraModel& cam = frame->scene.camera;
  const FamilyGeometry g = familyGeometry(req.family, frame->scene.quiet_zone_cells);
  const int wanted = rng->integer(2, 6);
  std::vector<cv::Rect2d> taken;
  std::vector<std::array<cv::Point2d, 4>> corner_boxes;
  for (int i = 0; i < wanted; ++i) {
    // The first tag must exist: a near cell fits one tag only at a few places.
    const int attempts = i == 0 ? 20 * kPlaceAttempts : kPlaceAttempts;
    bool placed = false;
    for (int a = 0; a < attempts && !placed; ++a) {
      TagPlacement tag;
      DatasetTag label;
      cv::Rect2d box;
      if (!tryPlace(rng, cam, g, req, taken, &tag, &label, &box)) continue;
      tag.id = freshId(rng, g.ncodes, frame->scene.tags);
      frame->scene.tags.push_back(tag);
      frame->tags.push_back(label);
      taken.push_back(box);
      placed = true;
    }
    if (!placed) break;
  }
  if (!extras || frame->scene.tags.empty()) return;

  if (rng->chance(0.2)) {
    // An occluder over one side of one tag, inside that tag's sheet (so no other tag is touched).
    const int k = rng->integer(0, static_cast<int>(frame->scene.tags.size()) - 1);
    const TagPlacement& tag = frame->scene.tags[k];
    const cv::Matx33d r = rotationAbout(tag.rvec, cv::norm(tag.rvec));
    std::array<cv::Point2d, 4> corners;
    projectSquare(cam, r, tag.tvec, 0.5 * tag.size_m, &corners);
    const cv::Rect2d b = boundsOf(corners);
    const cv::Rect2d sheet = taken[k];
    const double f = rng->uniform(0.2, 0.5);
    cv::Rect2d o;
    switch (rng->integer(0, 3)) {
      case 0:
        o = cv::Rect2d(sheet.x, b.y, b.x + f * b.width - sheet.x, b.height);
        break;
      case 1:
        o = cv::Rect2d(b.br().x - f * b.width, b.y, sheet.br().x - (b.br().x - f * b.width),
                       b.height);
        break;
      case 2:
        o = cv::Rect2d(b.x, sheet.y, b.width, b.y + f * b.height - sheet.y);
        break;
      default:
        o = cv::Rect2d(b.x, b.br().y - f * b.height, b.width,
                       sheet.br().y - (b.br().y - f * b.height));
        break;
    }
    o &= sheet;
    const cv::Rect ri(static_cast<int>(std::ceil(o.x)), static_cast<int>(std::ceil(o.y)),
                      static_cast<int>(std::floor(o.br().x) - std::ceil(o.x)),
                      static_cast<int>(std::floor(o.br().y) - std::ceil(o.y)));
    if (ri.width > 0 && ri.height > 0) {
      frame->scene.occluder.enabled = true;
      frame->scene.occluder.rect = ri;
      frame->scene.occluder.gray = rng->uniform(20.0, 230.0);
      frame->tags[k].occluder_target = true;
    }
  }
  if (rng->chance(0.2)) {
    PlacementRequest clipped = req;
    clipped.clipped = true;
    for (int a = 0; a < kPlaceAttempts; ++a) {
      TagPlacement tag;
      DatasetTag label;
      cv::Rect2d box;
      if (!tryPlace(rng, cam, g, clipped, taken, &tag, &label, &box)) continue;
      tag.id = freshId(rng, g.ncodes, frame->scene.tags);
      frame->scene.tags.push_back(tag);
      frame->tags.push_back(label);
      taken.push_back(box);
      break;
    }
  }
}

// ---- distractor rendering ----------------------------------------------------------------------

cv::Matx33d canvasK(const CameraModel& cam, int s) {
  const double o = 0.5 * (s - 1);
  return cv::Matx33d(s, 0.0, o, 0.0, s, o, 0.0, 0.0, 1.0) *
         cv::Matx33d(cam.fx, 0.0, cam.cx, 0.0, cam.fy, cam.cy, 0.0, 0.0, 1.0);
}

// Longest edge, in canvas pixels, of a plane rectangle of half-sizes (hx, hy) metres; 0 when it
// is not in front of the camera.
double projectedExtent(const cv::Matx33d& canvas_k, const cv::Matx33d& r, const cv::Vec3d& t,
                       double hx, double hy) {
  const double sx[4] = {-1, 1, 1, -1}, sy[4] = {-1, -1, 1, 1};
  cv::Point2d p[4];
  for (int k = 0; k < 4; ++k) {
    const cv::Vec3d q = r * cv::Vec3d(sx[k] * hx, sy[k] * hy, 0.0) + t;
    if (q[2] < 0.05) return 0.0;
    const cv::Vec3d c = canvas_k * q;
    p[k] = cv::Point2d(c[0] / c[2], c[1] / c[2]);
  }
  double longest = 0;
  for (int k = 0; k < 4; ++k) longest = std::max(longest, cv::norm(p[k] - p[(k + 1) % 4]));
  return longest;
}

// Composites `texture` (CV_32F gray levels), lying centred on the plane of pose (r, t) with
// texels of `texel_m` metres, over the canvas (coverage-weighted, as renderScene's tags).
void paintPlane(const cv::Mat& texture, double texel_m, const cv::Matx33d& r, const cv::Vec3d& t,
                const cv::Matx33d& canvas_k, cv::Mat* canvas) {
  const double hx = 0.5 * texture.cols * texel_m, hy = 0.5 * texture.rows * texel_m;
  if (projectedExtent(canvas_k, r, t, hx, hy) <= 0) return;
  const cv::Matx33d plane(r(0, 0), r(0, 1), t[0], r(1, 0), r(1, 1), t[1], r(2, 0), r(2, 1), t[2]);
  const cv::Matx33d plane_from_texel(texel_m, 0.0, -hx + 0.5 * texel_m, 0.0, texel_m,
                                     -hy + 0.5 * texel_m, 0.0, 0.0, 1.0);
  const cv::Matx33d h = canvas_k * plane * plane_from_texel;
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  for (double v : {-0.5, texture.rows - 0.5}) {
    for (double u : {-0.5, texture.cols - 0.5}) {
      const cv::Vec3d c = h * cv::Vec3d(u, v, 1.0);
      x0 = std::min(x0, c[0] / c[2]), y0 = std::min(y0, c[1] / c[2]);
      x1 = std::max(x1, c[0] / c[2]), y1 = std::max(y1, c[1] / c[2]);
    }
  }
  const double lim = 4.0 * std::max(canvas->cols, canvas->rows);
  x0 = std::clamp(x0, -lim, lim), y0 = std::clamp(y0, -lim, lim);
  x1 = std::clamp(x1, -lim, lim), y1 = std::clamp(y1, -lim, lim);
  const cv::Rect roi =
      cv::Rect(
          cv::Point(static_cast<int>(std::floor(x0)) - 2, static_cast<int>(std::floor(y0)) - 2),
          cv::Point(static_cast<int>(std::ceil(x1)) + 3, static_cast<int>(std::ceil(y1)) + 3)) &
      cv::Rect(0, 0, canvas->cols, canvas->rows);
  if (roi.empty()) return;
  const cv::Matx33d shift(1.0, 0.0, -roi.x, 0.0, 1.0, -roi.y, 0.0, 0.0, 1.0);
  cv::Mat warped;
  cv::warpPerspective(texture, warped, cv::Mat(shift * h), roi.size(), cv::INTER_LINEAR,
                      cv::BORDER_REPLICATE);
  // Coverage as a filled polygon (one warp fewer): the supersampled canvas antialiases it.
  cv::Mat mask(roi.size(), CV_8UC1, cv::Scalar(0));
  std::vector<cv::Point> quad;
  for (const cv::Point2d& q : {cv::Point2d(-0.5, -0.5), cv::Point2d(texture.cols - 0.5, -0.5),
                               cv::Point2d(texture.cols - 0.5, texture.rows - 0.5),
                               cv::Point2d(-0.5, texture.rows - 0.5)}) {
    const cv::Vec3d c = shift * h * cv::Vec3d(q.x, q.y, 1.0);
    quad.emplace_back(static_cast<int>(std::lround(std::clamp(c[0] / c[2], -lim, lim))),
                      static_cast<int>(std::lround(std::clamp(c[1] / c[2], -lim, lim))));
  }
  cv::fillConvexPoly(mask, quad, cv::Scalar(255));
  warped.copyTo((*canvas)(roi), mask);
}

// A random pose of a plane in view: its centre at a random pixel (`spread` of the image around
// the centre), `dist_lo .. dist_hi` metres away, tilted up to `max_tilt_deg`.
void randomPlanePose(Rng* rng, const CameraModel& cam, double dist_lo, double dist_hi,
                     double max_tilt_deg, double spread, cv::Matx33d* r, cv::Vec3d* t) {
  const double u = cam.width * (0.5 + spread * rng->uniform(-0.5, 0.5));
  const double v = cam.height * (0.5 + spread * rng->uniform(-0.5, 0.5));
  poseLookingAt(cam, u, v, rng->uniform(dist_lo, dist_hi), rng->uniform(0.0, max_tilt_deg) * kDeg,
                rng->uniform(0.0, 2.0 * kPi), rng->uniform(0.0, 2.0 * kPi), r, t);
}

// Texels per cell so that a cell of a plane covers about one texel per canvas pixel.
int texelsPerCell(double extent_px, int cells) {
  return static_cast<int>(std::clamp(std::ceil(extent_px / std::max(1, cells)), 2.0, 64.0));
}

void drawCheckerboards(Rng* rng, const SceneSpec& sc, const cv::Matx33d& ck, cv::Mat* canvas) {
  const int boards = rng->integer(1, 3);
  for (int b = 0; b < boards; ++b) {
    const int margin = rng->integer(0, 1);  // a white frame of one square around the board
    const int cols = rng->integer(4, 12) + 2 * margin, rows = rng->integer(3, 9) + 2 * margin;
    const double square_m = rng->uniform(0.015, 0.08);
    cv::Matx33d r;
    cv::Vec3d t;
    randomPlanePose(rng, sc.camera, 0.4, 3.0, 60.0, 0.8, &r, &t);
    const double extent = projectedExtent(ck, r, t, 0.5 * cols * square_m, 0.5 * rows * square_m);
    if (extent <= 0) continue;
    const int ppc =
        std::min(texelsPerCell(extent, std::max(cols, rows)), kMaxTexture / std::max(cols, rows));
    cv::Mat cells(rows, cols, CV_32FC1);
    for (int y = 0; y < rows; ++y) {
      for (int x = 0; x < cols; ++x) {
        const bool border = margin && (x == 0 || y == 0 || x == cols - 1 || y == rows - 1);
        cells.at<float>(y, x) =
            static_cast<float>(border || (x + y) % 2 ? sc.paper_gray : sc.ink_gray);
      }
    }
    cv::Mat texture;
    cv::resize(cells, texture, cv::Size(), ppc, ppc, cv::INTER_NEAREST);
    paintPlane(texture, square_m / ppc, r, t, ck, canvas);
  }
}

void drawLineGrids(Rng* rng, const SceneSpec& sc, const cv::Matx33d& ck, cv::Mat* canvas) {
  const int grids = rng->integer(1, 2);
  for (int g = 0; g < grids; ++g) {
    const double w_m = rng->uniform(0.3, 1.6), h_m = rng->uniform(0.3, 1.6);
    const double spacing = rng->uniform(0.01, 0.08);
    const double thick = spacing * rng->uniform(0.06, 0.35);
    const bool both = !rng->chance(0.25);  // else stripes in one direction
    const bool dark_lines = rng->chance(0.6);
    cv::Matx33d r;
    cv::Vec3d t;
    randomPlanePose(rng, sc.camera, 0.5, 3.0, 60.0, 0.6, &r, &t);
    const double extent = projectedExtent(ck, r, t, 0.5 * w_m, 0.5 * h_m);
    if (extent <= 0) continue;
    const double texel =
        std::max(std::max(w_m, h_m) / std::min(extent, static_cast<double>(kMaxTexture)),
                 std::max(w_m, h_m) / kMaxTexture);
    const int tw = std::max(2, static_cast<int>(w_m / texel)),
              th = std::max(2, static_cast<int>(h_m / texel));
    const float line = static_cast<float>(dark_lines ? sc.ink_gray : sc.paper_gray);
    const float gap = static_cast<float>(dark_lines ? sc.paper_gray : sc.ink_gray);
    std::vector<uint8_t> col_line(tw);
    for (int x = 0; x < tw; ++x) col_line[x] = both && std::fmod(x * texel, spacing) < thick;
    cv::Mat texture(th, tw, CV_32FC1);
    for (int y = 0; y < th; ++y) {
      const bool row_line = std::fmod(y * texel, spacing) < thick;
      float* p = texture.ptr<float>(y);
      for (int x = 0; x < tw; ++x) p[x] = row_line || col_line[x] ? line : gap;
    }
    paintPlane(texture, texel, r, t, ck, canvas);
  }
}

void drawText(Rng* rng, const SceneSpec& sc, const cv::Matx33d& ck, cv::Mat* canvas) {
  static const char kChars[] =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789   .,:;-+=#[]()/";
  static const int kFonts[] = {cv::FONT_HERSHEY_SIMPLEX, cv::FONT_HERSHEY_PLAIN,
                               cv::FONT_HERSHEY_DUPLEX,  cv::FONT_HERSHEY_COMPLEX,
                               cv::FONT_HERSHEY_TRIPLEX, cv::FONT_HERSHEY_COMPLEX_SMALL};
  // A page of text (1500 x 1000 texels) spanning most of the image, face-on or in perspective.
  cv::Mat page(1000, 1500, CV_32FC1, cv::Scalar(sc.paper_gray));
  int y = rng->integer(10, 40);
  while (y < page.rows) {
    const double scale = rng->uniform(0.5, 2.2);
    const int font = kFonts[rng->integer(0, 5)];
    const int thickness = rng->integer(1, 3);
    std::string s;
    const int n = rng->integer(8, 70);
    for (int i = 0; i < n; ++i) s += kChars[rng->integer(0, static_cast<int>(sizeof(kChars)) - 2)];
    int base = 0;
    const cv::Size size = cv::getTextSize(s, font, scale, thickness, &base);
    y += size.height;
    const double gray = rng->chance(0.8) ? sc.ink_gray : rng->uniform(sc.ink_gray, sc.paper_gray);
    cv::putText(page, s, cv::Point(rng->integer(0, 80), y), font, scale, cv::Scalar(gray),
                thickness, cv::LINE_8);
    y += base + rng->integer(4, 24);
  }
  const double max_tilt = rng->chance(0.5) ? 10.0 : 40.0;
  for (int attempt = 0; attempt < 50; ++attempt) {
    cv::Matx33d r;
    cv::Vec3d t;
    randomPlanePose(rng, sc.camera, 0.5, 1.5, max_tilt, 0.3, &r, &t);
    const double width_m = cv::norm(t) * rng->uniform(1.0, 1.8);
    const double texel = width_m / page.cols;
    if (projectedExtent(ck, r, t, 0.5 * width_m, 0.5 * page.rows * texel) <= 0) continue;
    paintPlane(page, texel, r, t, ck, canvas);
    break;
  }
}

void drawNoise(Rng* rng, int variant, const SceneSpec& sc, int s, cv::Mat* canvas) {
  const int w = sc.camera.width, h = sc.camera.height;
  cv::RNG cvrng(rng->next());
  int block = 1;  // image pixels per noise sample
  cv::Mat small;
  switch (variant % 3) {
    case 0: {  // pixel noise, uniform between ink and paper, in blocks of 1..3 pixels
      block = rng->integer(1, 3);
      small.create((h + block - 1) / block, (w + block - 1) / block, CV_32FC1);
      cvrng.fill(small, cv::RNG::UNIFORM, sc.ink_gray, sc.paper_gray);
      break;
    }
    case 1: {  // blocky binary noise: random black and white cells of 2..16 pixels
      block = rng->integer(2, 16);
      small.create((h + block - 1) / block, (w + block - 1) / block, CV_32FC1);
      for (int y = 0; y < small.rows; ++y) {
        for (int x = 0; x < small.cols; ++x) {
          small.at<float>(y, x) =
              static_cast<float>(rng->chance(0.5) ? sc.paper_gray : sc.ink_gray);
        }
      }
      break;
    }
    default: {  // thresholded smooth noise: blobs with sharp edges
      const int cell = rng->integer(8, 40);
      cv::Mat grid((h + cell - 1) / cell + 1, (w + cell - 1) / cell + 1, CV_32FC1);
      cvrng.fill(grid, cv::RNG::UNIFORM, -1.0, 1.0);
      cv::Mat smooth;
      cv::resize(grid, smooth, cv::Size(w * s, h * s), 0, 0, cv::INTER_CUBIC);
      small.create(h * s, w * s, CV_32FC1);
      for (int y = 0; y < small.rows; ++y) {
        for (int x = 0; x < small.cols; ++x) {
          small.at<float>(y, x) =
              static_cast<float>(smooth.at<float>(y, x) > 0 ? sc.paper_gray : sc.ink_gray);
        }
      }
      small.copyTo(*canvas);
      return;
    }
  }
  cv::Mat big;
  cv::resize(small, big, cv::Size(), block * s, block * s, cv::INTER_NEAREST);
  big(cv::Rect(0, 0, canvas->cols, canvas->rows)).copyTo(*canvas);
}

void drawBlobs(Rng* rng, const SceneSpec& sc, int s, cv::Mat* canvas) {
  const int n = rng->integer(15, 60);
  const int w = sc.camera.width, h = sc.camera.height;
  auto gray = [&]() { return cv::Scalar(rng->uniform(sc.ink_gray, sc.paper_gray)); };
  for (int i = 0; i < n; ++i) {
    const cv::Point2d c(rng->uniform(0, w), rng->uniform(0, h));
    const double size = rng->uniform(8.0, 150.0);
    const double angle = rng->uniform(0.0, 2 * kPi);
    // Rotated square of half-size `half` about c, in canvas pixels.
    auto square = [&](double half) {
      std::vector<cv::Point> pts;
      for (int k = 0; k < 4; ++k) {
        const double a = angle + k * kPi / 2 + kPi / 4;
        pts.emplace_back(
            static_cast<int>(std::lround((c.x + half * std::sqrt(2.0) * std::cos(a)) * s)),
            static_cast<int>(std::lround((c.y + half * std::sqrt(2.0) * std::sin(a)) * s)));
      }
      return pts;
    };
    switch (rng->integer(0, 4)) {
      case 0: {  // rotated rectangle
        const double ax = 0.5 * size, ay = 0.5 * size * rng->uniform(0.2, 1.0);
        std::vector<cv::Point> pts;
        const double sx[4] = {-1, 1, 1, -1}, sy[4] = {-1, -1, 1, 1};
        for (int k = 0; k < 4; ++k) {
          const double x = sx[k] * ax, y = sy[k] * ay;
          pts.emplace_back(
              static_cast<int>(std::lround((c.x + x * std::cos(angle) - y * std::sin(angle)) * s)),
              static_cast<int>(std::lround((c.y + x * std::sin(angle) + y * std::cos(angle)) * s)));
        }
        cv::fillConvexPoly(*canvas, pts, gray());
        break;
      }
      case 1: {  // nested squares: dark, light ring, dark centre (tag-like, no payload)
        cv::fillConvexPoly(*canvas, square(0.5 * size), cv::Scalar(sc.ink_gray));
        cv::fillConvexPoly(*canvas, square(0.5 * size * rng->uniform(0.55, 0.8)),
                           cv::Scalar(sc.paper_gray));
        if (rng->chance(0.7)) {
          cv::fillConvexPoly(*canvas, square(0.5 * size * rng->uniform(0.2, 0.5)),
                             cv::Scalar(sc.ink_gray));
        }
        break;
      }
      case 2: {  // ellipse
        cv::ellipse(*canvas, cv::Point(static_cast<int>(c.x * s), static_cast<int>(c.y * s)),
                    cv::Size(static_cast<int>(0.5 * size * s),
                             static_cast<int>(0.5 * size * s * rng->uniform(0.3, 1.0))),
                    angle / kDeg, 0, 360, gray(), cv::FILLED);
        break;
      }
      case 3: {  // random convex quadrilateral (a square in perspective)
        std::vector<cv::Point> pts = square(0.5 * size);
        for (cv::Point& p : pts) {
          p.x += static_cast<int>(rng->uniform(-0.2, 0.2) * size * s);
          p.y += static_cast<int>(rng->uniform(-0.2, 0.2) * size * s);
        }
        std::vector<cv::Point> hull;
        cv::convexHull(pts, hull);
        cv::fillConvexPoly(*canvas, hull, gray());
        break;
      }
      default: {  // black square outline
        cv::polylines(*canvas, square(0.5 * size), true, cv::Scalar(sc.ink_gray),
                      std::max(1, static_cast<int>(size * s * rng->uniform(0.05, 0.2))));
        break;
      }
    }
  }
}

void addBackgroundTexture(const SceneSpec& sc, cv::Mat* canvas) {
  if (sc.texture_amplitude <= 0) return;
  cv::RNG rng(sc.seed * 0x9E3779B97F4A7C15ull + 1);
  const int gw =
      std::max(2, static_cast<int>(std::ceil(sc.camera.width / sc.texture_scale_px)) + 1);
  const int gh =
      std::max(2, static_cast<int>(std::ceil(sc.camera.height / sc.texture_scale_px)) + 1);
  cv::Mat grid(gh, gw, CV_32FC1);
  rng.fill(grid, cv::RNG::UNIFORM, -sc.texture_amplitude, sc.texture_amplitude);
  cv::Mat smooth;
  cv::resize(grid, smooth, canvas->size(), 0.0, 0.0, cv::INTER_CUBIC);
  *canvas += smooth;
}

// Lighting gradient, blur and noise on the downsampled image, as renderScene does them.
void applyEffects(const SceneSpec& sc, cv::Mat* image) {
  if (sc.gain_start != sc.gain_end || sc.gain_start != 1.0) {
    const double th = sc.gain_direction_deg * kDeg;
    const double dx = std::cos(th), dy = std::sin(th);
    const int w = image->cols, h = image->rows;
    double lo = 1e300, hi = -1e300;
    for (double cx : {0.0, w - 1.0}) {
      for (double cy : {0.0, h - 1.0}) {
        lo = std::min(lo, cx * dx + cy * dy);
        hi = std::max(hi, cx * dx + cy * dy);
      }
    }
    const double span = hi > lo ? hi - lo : 1.0;
    for (int y = 0; y < h; ++y) {
      float* row = image->ptr<float>(y);
      for (int x = 0; x < w; ++x) {
        const double t = (x * dx + y * dy - lo) / span;
        row[x] = static_cast<float>(row[x] * (sc.gain_start + (sc.gain_end - sc.gain_start) * t));
      }
    }
  }
  if (sc.blur_sigma_px > 0) {
    cv::GaussianBlur(*image, *image, cv::Size(0, 0), sc.blur_sigma_px, sc.blur_sigma_px,
                     cv::BORDER_REFLECT);
  }
  if (sc.noise_sigma > 0) {
    cv::RNG rng(sc.seed);
    cv::Mat noise(image->size(), CV_32FC1);
    rng.fill(noise, cv::RNG::NORMAL, 0.0, sc.noise_sigma);
    *image += noise;
  }
}

// A floor plane under the camera, drawn per canvas pixel by intersecting its ray with the plane
// (exact perspective out to the horizon; the canvas's supersampling antialiases it, and what is
// finer than a canvas pixel near the horizon aliases as it would in a camera). Above the horizon
// the canvas keeps what it had (the wall). `tiles`: square tiles of one random tone each with
// dark grout lines; otherwise a black-and-white checkerboard.
void drawFloor(Rng* rng, bool tiles, const SceneSpec& sc, int s, cv::Mat* canvas) {
  const CameraModel& cam = sc.camera;
  const double height_m = rng->uniform(0.8, 3.0);
  const double pitch = rng->uniform(25.0, 75.0) * kDeg;  // optical axis below the horizontal
  const double roll = rng->uniform(-20.0, 20.0) * kDeg;
  const double yaw = rng->uniform(0.0, 2.0 * kPi);      // of the pattern on the floor
  const double square_m = rng->uniform(0.08, 0.4);
  const double grout = tiles ? rng->uniform(0.03, 0.08) : 0.0;  // of a tile's side
  const bool dark_grout = !tiles || rng->chance(0.7);
  // World "up" in the camera frame (x right, y down, z forward), the camera pitched down and
  // rolled about its axis; e1, e2 span the floor.
  const double cr = std::cos(roll), sr = std::sin(roll);
  const cv::Vec3d up0(0.0, -std::cos(pitch), -std::sin(pitch));
  const cv::Vec3d up(cr * up0[0] - sr * up0[1], sr * up0[0] + cr * up0[1], up0[2]);
  cv::Vec3d e1 = cv::Vec3d(1.0, 0.0, 0.0) - up * up[0];
  e1 /= cv::norm(e1);
  const cv::Vec3d e2 = up.cross(e1);
  const double cy = std::cos(yaw), sy = std::sin(yaw);
  std::vector<float> tone(64 * 64);
  for (float& t : tone)
    t = static_cast<float>(tiles ? rng->uniform(sc.paper_gray * 0.75, sc.paper_gray) : sc.paper_gray);
  const float ink = static_cast<float>(sc.ink_gray);
  const double so = 0.5 * (s - 1);
  for (int y = 0; y < canvas->rows; ++y) {
    float* row = canvas->ptr<float>(y);
    const double ry = ((y - so) / s - cam.cy) / cam.fy;
    for (int x = 0; x < canvas->cols; ++x) {
      const double rx = ((x - so) / s - cam.cx) / cam.fx;
      const double down = -(up[0] * rx + up[1] * ry + up[2]);
      if (down < 1e-3) continue;  // at or above the horizon
      const double t = height_m / down;
      const double px = t * rx, py = t * ry, pz = t;
      const double a = px * e1[0] + py * e1[1] + pz * e1[2], b = px * e2[0] + py * e2[1] + pz * e2[2];
      const double u = (cy * a - sy * b) / square_m, v = (sy * a + cy * b) / square_m;
      const double fu = std::floor(u), fv = std::floor(v);
      const long iu = static_cast<long>(fu), iv = static_cast<long>(fv);
      if (!tiles) {
        row[x] = ((iu + iv) & 1) ? ink : tone[0];
        continue;
      }
      const bool in_grout = u - fu < grout || v - fv < grout;
      row[x] = in_grout ? (dark_grout ? ink : static_cast<float>(sc.paper_gray))
                        : tone[static_cast<std::size_t>(((iu & 63) * 64 + (iv & 63)))];
    }
  }
}

// The clutter `kind` over the canvas (supersampled `s` times), seeded by `rng`.
void drawClutter(Rng* rng, Clutter kind, const SceneSpec& sc, int s, cv::Mat* canvas) {
  const cv::Matx33d ck = canvasK(sc.camera, s);
  switch (kind) {
    case Clutter::kCheckerFloor:
      drawFloor(rng, false, sc, s, canvas);
      break;
    case Clutter::kTiledFloor:
      drawFloor(rng, true, sc, s, canvas);
      break;
    case Clutter::kLineGrid:
      drawLineGrids(rng, sc, ck, canvas);
      break;
    case Clutter::kText:
      drawText(rng, sc, ck, canvas);
      break;
    case Clutter::kRectangles:
      drawBlobs(rng, sc, s, canvas);
      break;
    case Clutter::kFineTexture:
      drawNoise(rng, static_cast<int>(rng->next() % 3), sc, s, canvas);
      break;
    case Clutter::kNone:
      break;
  }
}

Status renderDistractor(const DatasetFrame& frame, RenderedScene* out) {
  const SceneSpec& sc = frame.scene;
  const CameraModel& cam = sc.camera;
  const int s = std::clamp(sc.supersample, 1, 8);
  try {
    cv::Mat canvas(cam.height * s, cam.width * s, CV_32FC1, cv::Scalar(sc.background_gray));
    addBackgroundTexture(sc, &canvas);
    const cv::Matx33d ck = canvasK(cam, s);
    Rng rng(frame.pattern_seed);
    switch (frame.distractor_kind) {
      case DistractorKind::kCheckerboard:
        drawCheckerboards(&rng, sc, ck, &canvas);
        break;
      case DistractorKind::kLineGrid:
        drawLineGrids(&rng, sc, ck, &canvas);
        break;
      case DistractorKind::kText:
        drawText(&rng, sc, ck, &canvas);
        break;
      case DistractorKind::kNoise:
        drawNoise(&rng, static_cast<int>(frame.pattern_seed & 0xFF), sc, s, &canvas);
        break;
      case DistractorKind::kBlobs:
        drawBlobs(&rng, sc, s, &canvas);
        break;
      default:
        return Status::Error(StatusCode::kInvalidArgument, "dataset: not a pattern distractor");
    }
    cv::Mat image;
    if (s > 1) {
      cv::resize(canvas, image, cv::Size(cam.width, cam.height), 0, 0, cv::INTER_AREA);
    } else {
      image = canvas;
    }
    applyEffects(sc, &image);
    image.convertTo(out->image, CV_8UC1);
  } catch (const cv::Exception& e) {
    out->image.release();
    return Status::Error(StatusCode::kInvalidArgument, std::string("dataset: OpenCV: ") + e.what());
  }
  return Status::Ok();
}

std::string numbered(const std::string& stem, int i) {
  char buf[16];
  std::snprintf(buf, sizeof(buf), "_%03d", i);
  return stem + buf;
}

}  // namespace

const char* clutterName(Clutter clutter) {
  switch (clutter) {
    case Clutter::kNone:
      return "none";
    case Clutter::kCheckerFloor:
      return "checker_floor";
    case Clutter::kTiledFloor:
      return "tiled_floor";
    case Clutter::kLineGrid:
      return "line_grid";
    case Clutter::kText:
      return "text";
    case Clutter::kRectangles:
      return "rectangles";
    case Clutter::kFineTexture:
      return "fine_texture";
  }
  return "?";
}

const char* distractorKindName(DistractorKind kind) {
  switch (kind) {
    case DistractorKind::kNone:
      return "none";
    case DistractorKind::kCheckerboard:
      return "checkerboard";
    case DistractorKind::kLineGrid:
      return "line_grid";
    case DistractorKind::kText:
      return "text";
    case DistractorKind::kNoise:
      return "noise";
    case DistractorKind::kBlobs:
      return "blobs";
    case DistractorKind::kFamilyMismatch:
      return "tag25h9";
  }
  return "unknown";
}

const std::vector<double>& distanceBinEdges() {
  static const std::vector<double> edges = {0.3, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0};
  return edges;
}

const std::vector<double>& angleBinEdges() {
  static const std::vector<double> edges = {0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 85.0};
  return edges;
}

namespace {
int binOf(const std::vector<double>& edges, double v) {
  for (std::size_t i = 0; i + 1 < edges.size(); ++i) {
    if (v >= edges[i] && v < edges[i + 1]) return static_cast<int>(i);
  }
  return -1;
}
std::string binLabel(const std::vector<double>& edges, int bin, const char* unit) {
  if (bin < 0 || bin + 1 >= static_cast<int>(edges.size())) return "?";
  char buf[48];
  std::snprintf(buf, sizeof(buf), "%g-%g %s", edges[bin], edges[bin + 1], unit);
  return buf;
}
}  // namespace

int distanceBinOf(double distance_m) { return binOf(distanceBinEdges(), distance_m); }
int angleBinOf(double tilt_deg) { return binOf(angleBinEdges(), tilt_deg); }
std::string distanceBinLabel(int bin) { return binLabel(distanceBinEdges(), bin, "m"); }
std::string angleBinLabel(int bin) { return binLabel(angleBinEdges(), bin, "deg"); }

std::vector<DatasetFrame> makeSyntheticSet(const DatasetSpec& spec) {
  std::vector<DatasetFrame> frames;
  if (spec.frames_per_bin < 0 || spec.distractors_per_kind < 0 || !(spec.tag_size_m > 0))
    return frames;
  CameraIntrinsics k;
  k.fx = spec.camera.fx, k.fy = spec.camera.fy, k.cx = spec.camera.cx, k.cy = spec.camera.cy;
  uint64_t index = 0;
  auto newFrame = [&](Rng* rng) {
    DatasetFrame f;
    f.scene.camera = spec.camera;
    f.intrinsics = k;
    randomEffects(rng, spec.effects, &f.scene);
    return f;
  };

  const std::vector<double>& de = distanceBinEdges();
  const std::vector<double>& ae = angleBinEdges();
  for (int d = 0; d + 1 < static_cast<int>(de.size()); ++d) {
    if (de[d] >= spec.max_distance_m) continue;
    for (int a = 0; a + 1 < static_cast<int>(ae.size()); ++a) {
      if (ae[a] >= spec.max_tilt_deg) continue;
      for (int i = 0; i < spec.frames_per_bin; ++i) {
        Rng rng(mixSeed(spec.seed, index++));
        DatasetFrame f = newFrame(&rng);
        char name[48];
        std::snprintf(name, sizeof(name), "tags_d%d_a%d_%03d", d, a, i);
        f.name = name;
        f.distance_bin = d;
        f.angle_bin = a;
        PlacementRequest req;
        req.size_m = spec.tag_size_m;
        req.dist_lo = de[d], req.dist_hi = de[d + 1];
        req.tilt_lo_deg = ae[a], req.tilt_hi_deg = ae[a + 1];
        placeTags(&rng, req, spec.occlusion_and_clipping, &f);
        frames.push_back(std::move(f));
      }
    }
  }

  const DistractorKind kinds[kNumDistractorKinds] = {
      DistractorKind::kCheckerboard, DistractorKind::kLineGrid, DistractorKind::kText,
      DistractorKind::kNoise,        DistractorKind::kBlobs,    DistractorKind::kFamilyMismatch};
  for (DistractorKind kind : kinds) {
    for (int i = 0; i < spec.distractors_per_kind; ++i) {
      Rng rng(mixSeed(spec.seed, index++));
      DatasetFrame f = newFrame(&rng);
      f.name = numbered(std::string("distractor_") + distractorKindName(kind), i);
      f.distractor = true;
      f.distractor_kind = kind;
      // Sequential within the kind, so the noise variants take turns.
      f.pattern_seed = (rng.next() & ~uint64_t{0xFF}) | static_cast<uint64_t>(i % 3);
      if (kind == DistractorKind::kFamilyMismatch) {
        PlacementRequest req;
        req.family = "tag25h9";
        req.size_m = spec.tag_size_m;
        const int d = rng.integer(0, 3);
        req.dist_lo = de[d], req.dist_hi = de[d + 1];
        req.tilt_lo_deg = 0, req.tilt_hi_deg = 45;
        placeTags(&rng, req, false, &f);
      }
      frames.push_back(std::move(f));
    }
  }

  // The further sets, after the others so that those keep their frames: one tag frame per call,
  // of `family`, in cell (d, a), over `clutter`, named stem_d<d>_a<a>_<i>.
  auto tagFrame = [&](const std::string& stem, const std::string& family, Clutter clutter, int d, int a, int i) {
    Rng rng(mixSeed(spec.seed, index++));
    DatasetFrame f = newFrame(&rng);
    char name[80];
    std::snprintf(name, sizeof(name), "%s_d%d_a%d_%03d", stem.c_str(), d, a, i);
    f.name = name;
    f.distance_bin = d;
    f.angle_bin = a;
    f.family = family;
    f.clutter = clutter;
    f.pattern_seed = rng.next();
    PlacementRequest req;
    req.family = family;
    req.size_m = spec.tag_size_m;
    req.dist_lo = de[d], req.dist_hi = de[d + 1];
    req.tilt_lo_deg = ae[a], req.tilt_hi_deg = ae[a + 1];
    placeTags(&rng, req, spec.occlusion_and_clipping, &f);
    frames.push_back(std::move(f));
  };
  // The cells of the main set (the bins before the last of each, within the spec's limits).
  auto mainCells = [&](const std::function<void(int, int)>& cell) {
    for (int d = 0; d + 2 < static_cast<int>(de.size()); ++d) {
      if (de[d] >= spec.max_distance_m) continue;
      for (int a = 0; a + 2 < static_cast<int>(ae.size()); ++a)
        if (ae[a] < spec.max_tilt_deg) cell(d, a);
    }
  };
  const Clutter clutters[kNumClutters] = {Clutter::kCheckerFloor, Clutter::kTiledFloor, Clutter::kLineGrid,
                                          Clutter::kText,         Clutter::kRectangles, Clutter::kFineTexture};
  for (Clutter c : clutters) {
    mainCells([&](int d, int a) {
      for (int i = 0; i < spec.clutter_frames_per_bin; ++i)
        tagFrame(std::string("clutter_") + clutterName(c), "tag36h11", c, d, a, i);
    });
  }
  if (spec.family_frames_per_bin > 0) {
    for (const std::string& family : TagFamily::knownNames()) {
      if (family == "tag36h11") continue;
      mainCells([&](int d, int a) {
        for (int i = 0; i < spec.family_frames_per_bin; ++i) tagFrame("family_" + family, family, Clutter::kNone, d, a, i);
      });
    }
  }
  const int last_d = static_cast<int>(de.size()) - 2, last_a = static_cast<int>(ae.size()) - 2;
  for (int i = 0; i < spec.small_steep_frames_per_bin; ++i) {
    for (int a = 0; a <= last_a; ++a) tagFrame("small", "tag36h11", Clutter::kNone, last_d, a, i);
    for (int d = 0; d < last_d; ++d) tagFrame("steep", "tag36h11", Clutter::kNone, d, last_a, i);
  }
  return frames;
}

Status renderFrame(const DatasetFrame& frame, RenderedScene* out) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "dataset: null output");
  out->image.release();
  out->truth.clear();
  if (!frame.distractor && frame.clutter != Clutter::kNone) {
    SceneSpec scene = frame.scene;
    const int s = std::clamp(scene.supersample, 1, 8);
    try {
      scene.background = cv::Mat(scene.camera.height * s, scene.camera.width * s, CV_32FC1,
                                 cv::Scalar(scene.background_gray));
      Rng rng(frame.pattern_seed);
      drawClutter(&rng, frame.clutter, scene, s, &scene.background);
    } catch (const cv::Exception& e) {
      return Status::Error(StatusCode::kInvalidArgument, std::string("dataset: OpenCV: ") + e.what());
    }
    return renderScene(scene, out);
  }
  if (!frame.distractor || frame.distractor_kind == DistractorKind::kFamilyMismatch) {
    return renderScene(frame.scene, out);
  }
  return renderDistractor(frame, out);
}

}  // namespace sim
}  // namespace ravven_tag
