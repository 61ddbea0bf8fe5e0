// Synthetic AprilTag scenes: ideal tag images from libapriltag's code books warped through a
// pinhole camera onto a supersampled canvas, then lighting, blur and noise (see sim/scene.h).
#include "ravven_tag/sim/scene.h"

#include "ravven_tag/decode.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include <apriltag/apriltag.h>
#include <opencv2/imgproc.hpp>

namespace ravven_tag {
namespace sim {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr int kMaxSceneSide = 8192;
constexpr int kMaxCanvasSide = 16384;  // supersampled canvas, float: at most 1 GiB
constexpr int kMaxPixelsPerCell = 64;
constexpr double kMinDepthM = 1e-3;

// The renderer draws every family decode.h's TagFamily creates (libapriltag's own constructors),
// in apriltag_to_image's layout (tagCells).
bool renderable(const std::string& name) {
  const std::vector<std::string> names = TagFamily::knownNames();
  return std::find(names.begin(), names.end(), name) != names.end();
}

bool finite3(const cv::Vec3d& v) {
  return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
}

// Rodrigues vector -> rotation matrix (written out: the sim library does not link calib3d).
cv::Matx33d rotationOf(const cv::Vec3d& rvec) {
  const double angle = cv::norm(rvec);
  if (angle < 1e-12) return cv::Matx33d::eye();
  const cv::Vec3d k = rvec / angle;
  const cv::Matx33d kx(0.0, -k[2], k[1], k[2], 0.0, -k[0], -k[1], k[0], 0.0);
  return cv::Matx33d::eye() + std::sin(angle) * kx + (1.0 - std::cos(angle)) * (kx * kx);
}

// Unit quaternion (w, x, y, z) helpers for composing rotations without a matrix logarithm.
cv::Vec4d quatMul(const cv::Vec4d& a, const cv::Vec4d& b) {
  return cv::Vec4d(a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
                   a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
                   a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
                   a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]);
}
cv::Vec4d quatAxis(int axis, double angle) {
  cv::Vec4d q(std::cos(angle / 2), 0.0, 0.0, 0.0);
  q[1 + axis] = std::sin(angle / 2);
  return q;
}
cv::Vec3d rvecFromQuat(cv::Vec4d q) {
  if (q[0] < 0.0) q = -q;  // the shorter of the two equivalent rotations
  const double vn = std::sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (vn < 1e-15) return cv::Vec3d(0.0, 0.0, 0.0);
  const double angle = 2.0 * std::atan2(vn, q[0]);
  return cv::Vec3d(q[1], q[2], q[3]) * (angle / vn);
}

cv::Matx33d cameraMatrix(const CameraModel& c) {
  return cv::Matx33d(c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0);
}

// The tag in cells, as libapriltag's apriltag_to_image draws it (total_width x total_width:
// black background, a one-cell white ring `white_border_width` wide, the data bits white where
// set, MSB first), padded with `quiet` white cells on every side. 0 = ink, 1 = paper.
cv::Mat tagCells(const apriltag_family_t& fam, int id, int quiet) {
  const int n = fam.total_width;
  const int side = n + 2 * quiet;
  cv::Mat cells(side, side, CV_8UC1, cv::Scalar(1));
  cv::Mat inner = cells(cv::Rect(quiet, quiet, n, n));
  inner.setTo(0);
  const int white_width = fam.width_at_border + (fam.reversed_border ? 0 : 2);
  const int white_start = (n - white_width) / 2;
  const int white_end = white_start + white_width - 1;
  for (int i = white_start; i <= white_end; ++i) {
    inner.at<uint8_t>(white_start, i) = 1;
    inner.at<uint8_t>(white_end, i) = 1;
    inner.at<uint8_t>(i, white_start) = 1;
    inner.at<uint8_t>(i, white_end) = 1;
  }
  const int border_start = (n - fam.width_at_border) / 2;
  const uint64_t code = fam.codes[id];
  for (uint32_t i = 0; i < fam.nbits; ++i) {
    if (code & (uint64_t{1} << (fam.nbits - i - 1))) {
      inner.at<uint8_t>(static_cast<int>(fam.bit_y[i]) + border_start,
                        static_cast<int>(fam.bit_x[i]) + border_start) = 1;
    }
  }
  return cells;
}

Status checkSpec(const SceneSpec& spec) {
  const CameraModel& c = spec.camera;
  auto bad = [](const std::string& m) { return Status::Error(StatusCode::kInvalidArgument, m); };
  if (c.width <= 0 || c.height <= 0 || c.width > kMaxSceneSide || c.height > kMaxSceneSide) {
    return bad("scene size " + std::to_string(c.width) + "x" + std::to_string(c.height) +
               " outside 1.." + std::to_string(kMaxSceneSide));
  }
  if (!(c.fx > 0.0) || !(c.fy > 0.0) || !std::isfinite(c.fx) || !std::isfinite(c.fy) ||
      !std::isfinite(c.cx) || !std::isfinite(c.cy)) {
    return bad("camera intrinsics must be finite with fx, fy > 0");
  }
  if (spec.supersample < 1 || spec.supersample > 8) return bad("supersample must be 1..8");
  if (!spec.background.empty() &&
      (spec.background.type() != CV_32FC1 || spec.background.rows != c.height * spec.supersample ||
       spec.background.cols != c.width * spec.supersample)) {
    return bad("background must be CV_32FC1 at the canvas size (camera size times supersample)");
  }
  if (static_cast<int64_t>(c.width) * spec.supersample > kMaxCanvasSide ||
      static_cast<int64_t>(c.height) * spec.supersample > kMaxCanvasSide) {
    return bad("scene size times supersample exceeds " + std::to_string(kMaxCanvasSide) + " px");
  }
  if (spec.pixels_per_cell < 0 || spec.pixels_per_cell > kMaxPixelsPerCell) {
    return bad("pixels_per_cell must be 0 (auto) .. " + std::to_string(kMaxPixelsPerCell));
  }
  if (spec.quiet_zone_cells < 0 || spec.quiet_zone_cells > 16) {
    return bad("quiet_zone_cells must be 0..16");
  }
  if (!(spec.blur_sigma_px >= 0.0) || spec.blur_sigma_px > 50.0) {
    return bad("blur_sigma_px must be 0..50");
  }
  if (!(spec.noise_sigma >= 0.0) || spec.noise_sigma > 255.0) {
    return bad("noise_sigma must be 0..255");
  }
  if (!(spec.gain_start > 0.0) || !(spec.gain_end > 0.0) || !std::isfinite(spec.gain_start) ||
      !std::isfinite(spec.gain_end) || !std::isfinite(spec.gain_direction_deg)) {
    return bad("lighting gains must be finite and > 0");
  }
  if (!(spec.texture_amplitude >= 0.0) || !std::isfinite(spec.texture_amplitude) ||
      !(spec.texture_scale_px >= 1.0) || !std::isfinite(spec.texture_scale_px)) {
    return bad("texture amplitude must be >= 0 and texture scale >= 1 px");
  }
  for (double g : {spec.background_gray, spec.paper_gray, spec.ink_gray, spec.occluder.gray}) {
    if (!std::isfinite(g)) return bad("gray levels must be finite");
  }
  return Status::Ok();
}

// Supersampled canvas pixel of a final-image pixel coordinate: canvas pixels s*u .. s*u+s-1
// average into image pixel u, whose centre is therefore at s*u + (s-1)/2.
cv::Matx33d canvasFromImage(int s) {
  const double o = 0.5 * (s - 1);
  return cv::Matx33d(s, 0.0, o, 0.0, s, o, 0.0, 0.0, 1.0);
}

void paintBackgroundTexture(const SceneSpec& spec, cv::Mat* canvas) {
  if (spec.texture_amplitude <= 0.0) return;
  cv::RNG rng(spec.seed * 0x9E3779B97F4A7C15ull + 0x5851F42D4C957F2Dull);
  const int gw = std::max(2, static_cast<int>(std::ceil(spec.camera.width / spec.texture_scale_px)) + 1);
  const int gh = std::max(2, static_cast<int>(std::ceil(spec.camera.height / spec.texture_scale_px)) + 1);
  cv::Mat grid(gh, gw, CV_32FC1);
  rng.fill(grid, cv::RNG::UNIFORM, -spec.texture_amplitude, spec.texture_amplitude);
  cv::Mat smooth;
  cv::resize(grid, smooth, canvas->size(), 0.0, 0.0, cv::INTER_CUBIC);
  *canvas += smooth;
}

// Composites one tag onto the canvas (premultiplied coverage: warped paper/ink values over a
// warped all-ones mask, both zero outside the sheet).
void paintTag(const SceneSpec& spec, const apriltag_family_t& fam, const TagPlacement& tag,
              const cv::Matx33d& canvas_k, cv::Mat* canvas) {
  const int quiet = spec.quiet_zone_cells;
  const int n = fam.total_width;
  const int cells_side = n + 2 * quiet;
  const double cell_m = tag.size_m / fam.width_at_border;
  const int border_start = (n - fam.width_at_border) / 2;

  const cv::Matx33d r = rotationOf(tag.rvec);
  const cv::Matx33d plane(r(0, 0), r(0, 1), tag.tvec[0], r(1, 0), r(1, 1), tag.tvec[1], r(2, 0),
                          r(2, 1), tag.tvec[2]);
  const cv::Matx33d canvas_from_plane = canvas_k * plane;

  // Sheet corners on the canvas, to size the ideal image and to bound the warp.
  const double x_min = -tag.size_m / 2 - (border_start + quiet) * cell_m;
  const double x_max = x_min + cells_side * cell_m;
  std::vector<cv::Point2d> sheet;
  for (double y : {x_min, x_max}) {
    for (double x : {x_min, x_max}) {
      const cv::Vec3d p = canvas_from_plane * cv::Vec3d(x, y, 1.0);
      sheet.emplace_back(p[0] / p[2], p[1] / p[2]);
    }
  }
  double longest_edge = 0.0;
  const int order[4] = {0, 1, 3, 2};
  for (int i = 0; i < 4; ++i) {
    const cv::Point2d d = sheet[order[i]] - sheet[order[(i + 1) % 4]];
    longest_edge = std::max(longest_edge, std::hypot(d.x, d.y));
  }
  // Auto resolution: about one ideal pixel per canvas pixel on the largest side, so the linear
  // interpolation of the warp neither blurs (too coarse) nor aliases much (too fine).
  int ppc = spec.pixels_per_cell;
  if (ppc == 0) {
    ppc = static_cast<int>(std::clamp(std::ceil(longest_edge / cells_side), 4.0,
                                      static_cast<double>(kMaxPixelsPerCell)));
  }

  double bx0 = 1e300, by0 = 1e300, bx1 = -1e300, by1 = -1e300;
  for (const cv::Point2d& p : sheet) {
    bx0 = std::min(bx0, p.x);
    by0 = std::min(by0, p.y);
    bx1 = std::max(bx1, p.x);
    by1 = std::max(by1, p.y);
  }
  // Clamped before the integer conversion: a sheet close to the camera plane projects far out.
  const double lim = 4.0 * kMaxCanvasSide;
  bx0 = std::clamp(bx0, -lim, lim);
  by0 = std::clamp(by0, -lim, lim);
  bx1 = std::clamp(bx1, -lim, lim);
  by1 = std::clamp(by1, -lim, lim);
  const cv::Rect canvas_rect(0, 0, canvas->cols, canvas->rows);
  const cv::Rect roi = cv::Rect(cv::Point(static_cast<int>(std::floor(bx0)) - 2,
                                          static_cast<int>(std::floor(by0)) - 2),
                                cv::Point(static_cast<int>(std::ceil(bx1)) + 3,
                                          static_cast<int>(std::ceil(by1)) + 3)) &
                       canvas_rect;
  if (roi.empty()) return;

  cv::Mat cells = tagCells(fam, tag.id, quiet);
  cv::Mat levels(cells.size(), CV_32FC1);
  for (int y = 0; y < cells.rows; ++y) {
    for (int x = 0; x < cells.cols; ++x) {
      levels.at<float>(y, x) =
          static_cast<float>(cells.at<uint8_t>(y, x) ? spec.paper_gray : spec.ink_gray);
    }
  }
  cv::Mat ideal;
  cv::resize(levels, ideal, cv::Size(), ppc, ppc, cv::INTER_NEAREST);
  const cv::Mat ones(ideal.size(), CV_32FC1, cv::Scalar(1.0));

  // Ideal pixel (u, v) covers [u - 0.5, u + 0.5]; the sheet's left edge is at u = -0.5.
  const double a = cell_m / ppc;
  const double b = x_min + 0.5 * a;
  const cv::Matx33d plane_from_ideal(a, 0.0, b, 0.0, a, b, 0.0, 0.0, 1.0);
  const cv::Matx33d roi_shift(1.0, 0.0, -roi.x, 0.0, 1.0, -roi.y, 0.0, 0.0, 1.0);
  const cv::Matx33d h = roi_shift * canvas_from_plane * plane_from_ideal;

  cv::Mat warped, coverage;
  cv::warpPerspective(ideal, warped, cv::Mat(h), roi.size(), cv::INTER_LINEAR,
                      cv::BORDER_CONSTANT, cv::Scalar(0));
  cv::warpPerspective(ones, coverage, cv::Mat(h), roi.size(), cv::INTER_LINEAR,
                      cv::BORDER_CONSTANT, cv::Scalar(0));
  cv::Mat dst = (*canvas)(roi);
  cv::Mat keep = 1.0 - coverage;
  dst = dst.mul(keep) + warped;
  dst.copyTo((*canvas)(roi));
}

void applyLighting(const SceneSpec& spec, cv::Mat* image) {
  if (spec.gain_start == spec.gain_end) {
    if (spec.gain_start != 1.0) *image *= spec.gain_start;
    return;
  }
  const double th = spec.gain_direction_deg * kPi / 180.0;
  const double dx = std::cos(th), dy = std::sin(th);
  const int w = image->cols, h = image->rows;
  // Projections of the four corners onto the direction give the range mapped to start..end.
  double lo = 1e300, hi = -1e300;
  for (double cx : {0.0, w - 1.0}) {
    for (double cy : {0.0, h - 1.0}) {
      const double p = cx * dx + cy * dy;
      lo = std::min(lo, p);
      hi = std::max(hi, p);
    }
  }
  const double span = hi > lo ? hi - lo : 1.0;
  for (int y = 0; y < h; ++y) {
    float* row = image->ptr<float>(y);
    for (int x = 0; x < w; ++x) {
      const double t = (x * dx + y * dy - lo) / span;
      row[x] = static_cast<float>(row[x] * (spec.gain_start + (spec.gain_end - spec.gain_start) * t));
    }
  }
}

}  // namespace

std::vector<std::string> knownFamilies() { return TagFamily::knownNames(); }

cv::Vec3d rvecFromRollPitchYaw(double roll, double pitch, double yaw) {
  return rvecFromQuat(quatMul(quatAxis(1, yaw), quatMul(quatAxis(0, pitch), quatAxis(2, roll))));
}

cv::Point2d projectPoint(const CameraModel& camera, const cv::Vec3d& p) {
  return cv::Point2d(camera.fx * p[0] / p[2] + camera.cx, camera.fy * p[1] / p[2] + camera.cy);
}

Status renderScene(const SceneSpec& spec, RenderedScene* out) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "null output");
  out->image.release();
  out->truth.clear();
  Status st = checkSpec(spec);
  if (!st.ok()) return st;

  // Validate every tag and compute its ground truth before drawing anything.
  std::vector<TagGroundTruth> truth;
  std::vector<double> depth;
  for (size_t i = 0; i < spec.tags.size(); ++i) {
    const TagPlacement& tag = spec.tags[i];
    const std::string where = "tag " + std::to_string(i) + " (id " + std::to_string(tag.id) + "): ";
    if (!renderable(tag.family)) {
      return Status::Error(StatusCode::kInvalidArgument, where + "unknown family '" + tag.family + "'");
    }
    if (!(tag.size_m > 0.0) || !std::isfinite(tag.size_m)) {
      return Status::Error(StatusCode::kInvalidArgument, where + "size must be > 0 m");
    }
    if (!finite3(tag.rvec) || !finite3(tag.tvec)) {
      return Status::Error(StatusCode::kInvalidArgument, where + "pose must be finite");
    }
    TagFamily fam;
    if (!TagFamily::create(tag.family, &fam).ok()) {
      return Status::Error(StatusCode::kInvalidArgument, where + "cannot create family " + tag.family);
    }
    if (tag.id < 0 || static_cast<uint32_t>(tag.id) >= fam.get()->ncodes) {
      return Status::Error(StatusCode::kInvalidArgument,
                           where + "id outside " + tag.family + " (0.." +
                               std::to_string(fam.get()->ncodes - 1) + ")");
    }
    const cv::Matx33d r = rotationOf(tag.rvec);
    const int n = fam.get()->total_width;
    const double cell_m = tag.size_m / fam.get()->width_at_border;
    const double half_sheet = tag.size_m / 2 +
        ((n - fam.get()->width_at_border) / 2 + spec.quiet_zone_cells) * cell_m;
    for (double sy : {-1.0, 1.0}) {
      for (double sx : {-1.0, 1.0}) {
        const cv::Vec3d p = r * cv::Vec3d(sx * half_sheet, sy * half_sheet, 0.0) + tag.tvec;
        if (p[2] < kMinDepthM) {
          return Status::Error(StatusCode::kInvalidArgument,
                               where + "not entirely in front of the camera");
        }
      }
    }
    TagGroundTruth gt;
    gt.id = tag.id;
    gt.family = tag.family;
    gt.size_m = tag.size_m;
    gt.rvec = tag.rvec;
    gt.tvec = tag.tvec;
    const double h = tag.size_m / 2;
    const cv::Vec3d corner_tag[4] = {{-h, h, 0.0}, {h, h, 0.0}, {h, -h, 0.0}, {-h, -h, 0.0}};
    gt.fully_visible = true;
    double bx0 = 1e300, by0 = 1e300, bx1 = -1e300, by1 = -1e300;
    for (int k = 0; k < 4; ++k) {
      gt.corners[k] = projectPoint(spec.camera, r * corner_tag[k] + tag.tvec);
      const cv::Point2d& c = gt.corners[k];
      if (c.x < 0.5 || c.y < 0.5 || c.x > spec.camera.width - 1.5 ||
          c.y > spec.camera.height - 1.5) {
        gt.fully_visible = false;
      }
      bx0 = std::min(bx0, c.x);
      by0 = std::min(by0, c.y);
      bx1 = std::max(bx1, c.x);
      by1 = std::max(by1, c.y);
    }
    gt.centre = projectPoint(spec.camera, tag.tvec);
    if (spec.occluder.enabled && !spec.occluder.rect.empty()) {
      const cv::Rect2d o(spec.occluder.rect.x - 0.5, spec.occluder.rect.y - 0.5,
                         spec.occluder.rect.width, spec.occluder.rect.height);
      gt.occluded = (o & cv::Rect2d(bx0, by0, bx1 - bx0, by1 - by0)).area() > 0.0;
    }
    truth.push_back(gt);
    depth.push_back(cv::norm(tag.tvec));
  }

  try {
    const int s = spec.supersample;
    const CameraModel& cam = spec.camera;
    cv::Mat canvas;
    if (spec.background.empty()) {
      canvas = cv::Mat(cam.height * s, cam.width * s, CV_32FC1, cv::Scalar(spec.background_gray));
    } else {
      canvas = spec.background.clone();
    }
    paintBackgroundTexture(spec, &canvas);

    const cv::Matx33d canvas_k = canvasFromImage(s) * cameraMatrix(cam);
    std::vector<size_t> order(spec.tags.size());
    for (size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(),
                     [&](size_t a, size_t b) { return depth[a] > depth[b]; });
    for (size_t i : order) {
      const TagPlacement& tag = spec.tags[i];
      TagFamily fam;
      if (!TagFamily::create(tag.family, &fam).ok()) {
        return Status::Error(StatusCode::kInvalidArgument, "cannot create family " + tag.family);
      }
      paintTag(spec, *fam.get(), tag, canvas_k, &canvas);
    }

    if (spec.occluder.enabled) {
      const cv::Rect r(spec.occluder.rect.x * s, spec.occluder.rect.y * s,
                       spec.occluder.rect.width * s, spec.occluder.rect.height * s);
      const cv::Rect clipped = r & cv::Rect(0, 0, canvas.cols, canvas.rows);
      if (!clipped.empty()) canvas(clipped).setTo(cv::Scalar(spec.occluder.gray));
    }

    cv::Mat image;
    if (s > 1) {
      cv::resize(canvas, image, cv::Size(cam.width, cam.height), 0.0, 0.0, cv::INTER_AREA);
    } else {
      image = canvas;
    }
    applyLighting(spec, &image);
    if (spec.blur_sigma_px > 0.0) {
      cv::GaussianBlur(image, image, cv::Size(0, 0), spec.blur_sigma_px, spec.blur_sigma_px,
                       cv::BORDER_REFLECT);
    }
    if (spec.noise_sigma > 0.0) {
      cv::RNG rng(spec.seed);
      cv::Mat noise(image.size(), CV_32FC1);
      rng.fill(noise, cv::RNG::NORMAL, 0.0, spec.noise_sigma);
      image += noise;
    }
    image.convertTo(out->image, CV_8UC1);  // rounds to nearest, saturates to 0..255
  } catch (const cv::Exception& e) {
    out->image.release();
    return Status::Error(StatusCode::kInvalidArgument, std::string("OpenCV: ") + e.what());
  }
  out->truth = std::move(truth);
  return Status::Ok();
}

SceneSpec defaultDemoScene() {
  SceneSpec spec;
  spec.camera = CameraModel();  // 752x480, fx = fy = 600, (376, 240)
  spec.background_gray = 128.0;
  spec.paper_gray = 212.0;
  spec.ink_gray = 26.0;
  spec.texture_amplitude = 10.0;
  spec.texture_scale_px = 36.0;
  spec.gain_start = 0.6;
  spec.gain_end = 1.15;
  spec.gain_direction_deg = 25.0;  // darker at the top left, brighter at the bottom right
  spec.blur_sigma_px = 0.8;
  spec.noise_sigma = 2.0;
  spec.seed = 20240611;

  const double deg = kPi / 180.0;
  // Places a tag by the pixel its centre projects to and its distance from the camera.
  auto place = [&](int id, double u, double v, double dist, double roll_deg, double pitch_deg,
                   double yaw_deg) {
    TagPlacement t;
    t.id = id;
    t.family = "tag36h11";
    t.size_m = 0.16;
    const cv::Vec3d ray((u - spec.camera.cx) / spec.camera.fx,
                        (v - spec.camera.cy) / spec.camera.fy, 1.0);
    t.tvec = ray * (dist / cv::norm(ray));
    t.rvec = rvecFromRollPitchYaw(roll_deg * deg, pitch_deg * deg, yaw_deg * deg);
    spec.tags.push_back(t);
  };
  place(0, 165.0, 175.0, 0.62, 8.0, 0.0, 25.0);
  place(1, 420.0, 135.0, 1.0, 35.0, 15.0, 0.0);
  place(2, 625.0, 105.0, 1.5, 0.0, 0.0, -55.0);
  place(5, 640.0, 330.0, 2.5, -20.0, 0.0, 10.0);
  place(7, 430.0, 370.0, 1.2, 0.0, -60.0, 0.0);
  place(11, 180.0, 400.0, 2.0, 80.0, -20.0, 40.0);
  return spec;
}

std::string formatGroundTruth(const SceneSpec& spec, const RenderedScene& scene) {
  std::ostringstream os;
  char buf[512];
  os << "# ravven_tag synthetic scene ground truth\n"
     << "# camera: width height fx fy cx cy = " << spec.camera.width << " " << spec.camera.height
     << " " << spec.camera.fx << " " << spec.camera.fy << " " << spec.camera.cx << " "
     << spec.camera.cy << " (no distortion)\n"
     << "# pixels: OpenCV convention, pixel centre at integer coordinates\n"
     << "# corners: AprilTag 3 order, tag frame (-s/2,+s/2) (+s/2,+s/2) (+s/2,-s/2) (-s/2,-s/2)\n"
     << "#   (bottom-left, bottom-right, top-right, top-left of the upright tag)\n"
     << "# pose: tag frame (x right, y down, z into the tag) -> camera frame (x right, y down,\n"
     << "#   z forward), Rodrigues rotation (rad) and translation (m)\n"
     << "# family id size_m x0 y0 x1 y1 x2 y2 x3 y3 rx ry rz tx ty tz fully_visible occluded\n";
  for (const TagGroundTruth& t : scene.truth) {
    std::snprintf(buf, sizeof(buf),
                  "%s %d %.4f %.3f %.3f %.3f %.3f %.3f %.3f %.3f %.3f %.6f %.6f %.6f %.6f %.6f "
                  "%.6f %d %d\n",
                  t.family.c_str(), t.id, t.size_m, t.corners[0].x, t.corners[0].y,
                  t.corners[1].x, t.corners[1].y, t.corners[2].x, t.corners[2].y, t.corners[3].x,
                  t.corners[3].y, t.rvec[0], t.rvec[1], t.rvec[2], t.tvec[0], t.tvec[1],
                  t.tvec[2], t.fully_visible ? 1 : 0, t.occluded ? 1 : 0);
    os << buf;
  }
  return os.str();
}

}  // namespace sim
}  // namespace ravven_tag
