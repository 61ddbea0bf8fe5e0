// The synthetic flight (flight_scenario.h): trajectory, lighting, motion blur; frames rendered
// by sim/scene.h.
#include "ros_tools/flight_scenario.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>

#include <opencv2/imgproc.hpp>

namespace ravven_tag {
namespace flight {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
// A tag is drawn only when every corner of its sheet is at least this far in front of the camera
// (the renderer refuses a sheet that crosses the camera plane).
constexpr double kMinDepthM = 0.05;
// Motion smear below this length is left out (it is below the lens blur).
constexpr double kMinSmearPx = 0.3;

// One pose of the trajectory: position in the map and the camera's heading and tilts.
struct Keyframe {
  double t;
  double x, y, z;            // metres
  double yaw, pitch, roll;   // degrees; see cameraPoseAt
};

// The flight, in segments (a segment runs between two keyframes, eased in and out):
//   0 - 3 s      hover 1.2 m above the middle of the floor, looking straight down (face-on tags;
//                the pose ambiguity of pose.h shows here)
//   3 - 8.5 s    climb to 2.2 m while yawing 90 degrees and tilting up to 18 degrees
//   8.5 - 9.7 s  fast pass: 3.2 m in 1.2 s at 1.5 m (peak ~4 m/s, ~10 px of smear at 8 ms)
//   9.7 - 11.5 s climb to 2.8 m (the smallest tags, ~26 px) during the second darkening
//   11.5 - 15 s  descend to 1.0 m and hover, turned 180 degrees
// Past the last keyframe the camera hovers there.
const Keyframe kTrajectory[] = {
    {0.0, 0.0, 0.0, 1.2, 0.0, 0.0, 0.0},
    {3.0, 0.0, 0.0, 1.2, 0.0, 0.0, 0.0},
    {5.5, 0.8, 0.5, 1.6, 25.0, 12.0, 8.0},
    {7.5, 1.5, -0.3, 2.2, 60.0, 18.0, -10.0},
    {8.5, 1.6, 0.0, 1.5, 90.0, 0.0, 0.0},
    {9.7, -1.6, 0.1, 1.5, 100.0, 5.0, 0.0},
    {11.5, -1.0, -0.6, 2.8, 140.0, -10.0, 5.0},
    {13.5, -0.3, 0.0, 1.0, 180.0, 0.0, 0.0},
    {15.0, 0.0, 0.0, 1.0, 180.0, 0.0, 0.0},
};

double smoothstep(double a, double b, double t) {
  if (t <= a) return 0.0;
  if (t >= b) return 1.0;
  const double u = (t - a) / (b - a);
  return u * u * (3.0 - 2.0 * u);
}

// 0 outside [a, d], 1 on [b, c], eased in between.
double window(double t, double a, double b, double c, double d) {
  return smoothstep(a, b, t) * (1.0 - smoothstep(c, d, t));
}

Keyframe interpolate(double t) {
  const int n = static_cast<int>(sizeof(kTrajectory) / sizeof(kTrajectory[0]));
  if (t <= kTrajectory[0].t) return kTrajectory[0];
  for (int i = 0; i + 1 < n; ++i) {
    const Keyframe& a = kTrajectory[i];
    const Keyframe& b = kTrajectory[i + 1];
    if (t <= b.t) {
      const double s = smoothstep(a.t, b.t, t);
      auto mix = [s](double u, double v) { return u + s * (v - u); };
      return {t, mix(a.x, b.x), mix(a.y, b.y), mix(a.z, b.z), mix(a.yaw, b.yaw),
              mix(a.pitch, b.pitch), mix(a.roll, b.roll)};
    }
  }
  Keyframe last = kTrajectory[n - 1];
  last.t = t;
  return last;
}

struct Lighting {
  double gain_start, gain_end, direction_deg;
};

// Slowly drifting gains across the image (a window on one side), plus two darkenings: a quick
// one (0.4 s ramps, as a cloud or an auto-exposure step: hardware-mode binarize then runs one
// frame on the old statistics) and a slow one during the high climb.
Lighting lightingAt(double t) {
  const double dip = 1.0 - 0.4 * window(t, 5.0, 5.4, 6.0, 6.4) - 0.35 * window(t, 10.2, 10.8, 11.6, 12.2);
  Lighting l;
  l.gain_start = dip * (0.85 + 0.10 * std::sin(0.7 * t));
  l.gain_end = dip * (1.10 + 0.08 * std::sin(1.3 * t + 1.0));
  l.direction_deg = std::fmod(20.0 * t, 360.0);
  return l;
}

Eigen::Vector2d project(const sim::CameraModel& cam, const Eigen::Isometry3d& map_from_camera,
                        const Eigen::Vector3d& p_map) {
  const Eigen::Vector3d p = map_from_camera.inverse() * p_map;
  return {cam.fx * p.x() / p.z() + cam.cx, cam.fy * p.y() / p.z() + cam.cy};
}

// Smear of the image over the exposure, pixels, measured where the optical axis meets the floor
// (a single kernel for the whole frame: exact for translation parallel to the floor, an
// approximation for rotation, which smears the edges of the image more than its centre).
cv::Vec2d smearAt(const FlightSpec& spec, double t) {
  const Eigen::Isometry3d pose = cameraPoseAt(t);
  const Eigen::Vector3d dir = pose.linear() * Eigen::Vector3d(0.0, 0.0, 1.0);
  if (dir.z() > -1e-3) return {0.0, 0.0};
  const Eigen::Vector3d floor_point = pose.translation() - dir * (pose.translation().z() / dir.z());
  const double h = 0.5 * spec.exposure_s;
  const Eigen::Vector2d a = project(spec.camera, cameraPoseAt(t - h), floor_point);
  const Eigen::Vector2d b = project(spec.camera, cameraPoseAt(t + h), floor_point);
  return {b.x() - a.x(), b.y() - a.y()};
}

// A line kernel along `smear` (bilinear splats of points along the segment, normalized).
cv::Mat smearKernel(const cv::Vec2d& smear) {
  const double len = std::hypot(smear[0], smear[1]);
  const int half = static_cast<int>(std::ceil(len / 2.0)) + 1;
  cv::Mat k = cv::Mat::zeros(2 * half + 1, 2 * half + 1, CV_32FC1);
  const int samples = std::max(2, static_cast<int>(std::ceil(len * 4.0)));
  for (int i = 0; i < samples; ++i) {
    const double s = (i + 0.5) / samples - 0.5;
    const double x = half + s * smear[0], y = half + s * smear[1];
    const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
    const double fx = x - x0, fy = y - y0;
    k.at<float>(y0, x0) += static_cast<float>((1 - fx) * (1 - fy));
    k.at<float>(y0, x0 + 1) += static_cast<float>(fx * (1 - fy));
    k.at<float>(y0 + 1, x0) += static_cast<float>((1 - fx) * fy);
    k.at<float>(y0 + 1, x0 + 1) += static_cast<float>(fx * fy);
  }
  k /= cv::sum(k)[0];
  return k;
}

uint64_t frameSeed(uint64_t seed, int index) {
  uint64_t z = seed * 0x9E3779B97F4A7C15ull + static_cast<uint64_t>(index) * 0xD1B54A32D192ED03ull + 1;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

bool parseDouble(const std::string& s, double* v) {
  char* end = nullptr;
  *v = std::strtod(s.c_str(), &end);
  return !s.empty() && end != nullptr && *end == '\0' && std::isfinite(*v);
}

}  // namespace

std::vector<FlightTag> flightTags(const FlightSpec& spec) {
  std::vector<FlightTag> tags;
  for (int r = 0; r < spec.grid_rows; ++r) {
    for (int c = 0; c < spec.grid_cols; ++c) {
      FlightTag t;
      t.id = r * spec.grid_cols + c;
      t.size_m = spec.tag_size_m;
      t.map_from_tag.translation() =
          Eigen::Vector3d((c - 0.5 * (spec.grid_cols - 1)) * spec.grid_spacing_m,
                          (r - 0.5 * (spec.grid_rows - 1)) * spec.grid_spacing_m, 0.0);
      tags.push_back(t);
    }
  }
  return tags;
}

int frameCount(const FlightSpec& spec) {
  return std::max(1, static_cast<int>(std::lround(spec.seconds * spec.rate_hz)));
}

// Looking straight down with yaw 0: image right = map +x, image down = map -y (so a tag on the
// floor reads upright). Yaw turns about the map's z; pitch tilts the view forward (about the
// camera's x), roll sideways (about the camera's y).
Eigen::Isometry3d cameraPoseAt(double t) {
  const Keyframe k = interpolate(t);
  Eigen::Matrix3d down;
  down << 1, 0, 0, 0, -1, 0, 0, 0, -1;
  // A few millimetres of sway while hovering, so no two frames are the same.
  const double sway = 0.004 * std::sin(2.0 * kPi * 0.5 * t);
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = Eigen::AngleAxisd(k.yaw * kDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
                  down * Eigen::AngleAxisd(k.pitch * kDeg, Eigen::Vector3d::UnitX()).toRotationMatrix() *
                  Eigen::AngleAxisd(k.roll * kDeg, Eigen::Vector3d::UnitY()).toRotationMatrix();
  pose.translation() = Eigen::Vector3d(k.x + sway, k.y + 0.5 * sway, k.z);
  return pose;
}

Status renderFrame(const FlightSpec& spec, int index, cv::Mat* image, FrameTruth* truth) {
  if (image == nullptr || truth == nullptr) {
    return Status::Error(StatusCode::kInvalidArgument, "null output");
  }
  if (index < 0 || index >= frameCount(spec)) {
    return Status::Error(StatusCode::kInvalidArgument, "frame " + std::to_string(index) +
                                                           " outside the flight's " +
                                                           std::to_string(frameCount(spec)));
  }
  const double t = spec.start_s + index / spec.rate_hz;
  *truth = FrameTruth();
  truth->index = index;
  truth->t_s = t;
  truth->stamp_s = spec.stamp0_s + index / spec.rate_hz;
  truth->map_from_camera = cameraPoseAt(t);
  const Eigen::Isometry3d camera_from_map = truth->map_from_camera.inverse();

  const Lighting light = lightingAt(t);
  sim::SceneSpec scene;
  scene.camera = spec.camera;
  scene.background_gray = 125.0;
  scene.paper_gray = 215.0;
  scene.ink_gray = 28.0;
  scene.texture_amplitude = 8.0;
  scene.texture_scale_px = 40.0;
  scene.gain_start = light.gain_start;
  scene.gain_end = light.gain_end;
  scene.gain_direction_deg = light.direction_deg;
  scene.blur_sigma_px = spec.lens_blur_px;
  scene.noise_sigma = 0.0;  // added after the motion smear, below
  scene.supersample = spec.supersample;
  scene.seed = frameSeed(spec.seed, index);
  truth->gain = 0.5 * (light.gain_start + light.gain_end);

  // The sheet (tag + white ring + one quiet cell) is 12/8 of the tag for tag36h11.
  const double half_sheet = 0.75 * spec.tag_size_m;
  const Eigen::Matrix3d ros_to_apriltag3 = Eigen::Vector3d(1.0, -1.0, -1.0).asDiagonal();
  for (const FlightTag& tag : flightTags(spec)) {
    const Eigen::Isometry3d camera_from_tag = camera_from_map * tag.map_from_tag;
    bool in_front = true;
    double bx0 = 1e300, by0 = 1e300, bx1 = -1e300, by1 = -1e300;
    for (double sx : {-1.0, 1.0}) {
      for (double sy : {-1.0, 1.0}) {
        const Eigen::Vector3d p = camera_from_tag * Eigen::Vector3d(sx * half_sheet, sy * half_sheet, 0.0);
        if (p.z() < kMinDepthM) {
          in_front = false;
          continue;
        }
        const double u = spec.camera.fx * p.x() / p.z() + spec.camera.cx;
        const double v = spec.camera.fy * p.y() / p.z() + spec.camera.cy;
        bx0 = std::min(bx0, u), by0 = std::min(by0, v);
        bx1 = std::max(bx1, u), by1 = std::max(by1, v);
      }
    }
    if (!in_front || bx1 < -2.0 || by1 < -2.0 || bx0 > spec.camera.width + 1.0 ||
        by0 > spec.camera.height + 1.0) {
      continue;
    }
    sim::TagPlacement placement;
    placement.id = tag.id;
    placement.family = spec.family;
    placement.size_m = tag.size_m;
    const Eigen::AngleAxisd aa(Eigen::Matrix3d(camera_from_tag.linear() * ros_to_apriltag3));
    const Eigen::Vector3d rvec = aa.axis() * aa.angle();
    placement.rvec = cv::Vec3d(rvec.x(), rvec.y(), rvec.z());
    const Eigen::Vector3d tvec = camera_from_tag.translation();
    placement.tvec = cv::Vec3d(tvec.x(), tvec.y(), tvec.z());
    scene.tags.push_back(placement);
  }

  sim::RenderedScene rendered;
  Status st = sim::renderScene(scene, &rendered);
  if (!st.ok()) return st;
  for (const sim::TagGroundTruth& gt : rendered.truth) {
    if (gt.fully_visible) truth->visible_ids.push_back(gt.id);
  }

  try {
    cv::Mat img;
    rendered.image.convertTo(img, CV_32FC1);
    const cv::Vec2d smear = smearAt(spec, t);
    truth->blur_px = std::hypot(smear[0], smear[1]);
    if (truth->blur_px >= kMinSmearPx) {
      cv::filter2D(img, img, -1, smearKernel(smear), cv::Point(-1, -1), 0.0, cv::BORDER_REFLECT);
    }
    if (spec.noise_sigma > 0.0) {
      cv::RNG rng(frameSeed(spec.seed ^ 0x6A09E667F3BCC909ull, index));
      cv::Mat noise(img.size(), CV_32FC1);
      rng.fill(noise, cv::RNG::NORMAL, 0.0, spec.noise_sigma);
      img += noise;
    }
    img.convertTo(*image, CV_8UC1);
  } catch (const cv::Exception& e) {
    return Status::Error(StatusCode::kInvalidArgument, std::string("OpenCV: ") + e.what());
  }
  return Status::Ok();
}

bool parseFlightFlag(const std::string& flag, const std::string& value, FlightSpec* spec,
                     std::string* error) {
  double v = 0.0;
  if (!parseDouble(value, &v)) {
    *error = flag + ": not a number: '" + value + "'";
    return false;
  }
  if (flag == "--seconds") {
    if (!(v > 0.0) || v > 600.0) { *error = "--seconds must be in (0, 600]"; return false; }
    spec->seconds = v;
  } else if (flag == "--start") {
    if (!(v >= 0.0) || v > 600.0) { *error = "--start must be in [0, 600]"; return false; }
    spec->start_s = v;
  } else if (flag == "--seed") {
    if (v < 0.0 || v != std::floor(v)) { *error = "--seed must be a non-negative integer"; return false; }
    spec->seed = static_cast<uint64_t>(v);
  } else if (flag == "--supersample") {
    if (v < 1.0 || v > 8.0 || v != std::floor(v)) { *error = "--supersample must be 1..8"; return false; }
    spec->supersample = static_cast<int>(v);
  }
  return true;
}

}  // namespace flight
}  // namespace ravven_tag
