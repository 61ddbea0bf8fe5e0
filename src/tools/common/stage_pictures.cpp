// Stage pictures of the front end (thesis Figs. 5.28-5.52), drawn from one FrontEndFrame.
#include "common/stage_pictures.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <opencv2/imgproc.hpp>

#include "ravven_tag/binarize.h"
#include "ravven_tag/fixed_point.h"
#include "ravven_tag/kirsch.h"

namespace ravven_tag {
namespace tools {
namespace {

const char* const kDirectionSuffix[kNumDirections] = {"N", "NW", "W", "SW"};
// segments_all colours (BGR), one per direction: N red, NW green, W light blue, SW yellow.
const cv::Scalar kDirectionColour[kNumDirections] = {
    cv::Scalar(40, 40, 255), cv::Scalar(60, 220, 60), cv::Scalar(255, 170, 40),
    cv::Scalar(0, 230, 255)};

template <typename T>
cv::Mat wrap(const Image<T>& img, int type) {
  return cv::Mat(img.height(), img.width(), type, const_cast<T*>(img.data()));
}

std::string format(const char* fmt, double a, double b = 0.0, double c = 0.0) {
  char buf[160];
  std::snprintf(buf, sizeof(buf), fmt, a, b, c);
  return buf;
}

// A box of text lines in the top-left corner, on a darkened background so it reads over any
// picture. Each line may have its own colour (white by default).
void drawLegend(cv::Mat* bgr, const std::vector<std::string>& lines,
                const std::vector<cv::Scalar>& colours = {}) {
  if (lines.empty() || bgr->cols < 16 || bgr->rows < 12) return;
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  const double scale = bgr->cols >= 320 ? 0.4 : 0.3;
  int baseline = 0;
  int text_w = 0;
  const int line_h = cv::getTextSize("Ag", font, scale, 1, &baseline).height + baseline + 3;
  for (const std::string& l : lines) {
    text_w = std::max(text_w, cv::getTextSize(l, font, scale, 1, &baseline).width);
  }
  const cv::Rect box = cv::Rect(2, 2, text_w + 8, line_h * static_cast<int>(lines.size()) + 4) &
                       cv::Rect(0, 0, bgr->cols, bgr->rows);
  cv::Mat roi = (*bgr)(box);
  roi *= 0.3;
  for (size_t i = 0; i < lines.size(); ++i) {
    const cv::Scalar c = i < colours.size() ? colours[i] : cv::Scalar(255, 255, 255);
    cv::putText(*bgr, lines[i], cv::Point(6, 2 + line_h * static_cast<int>(i + 1) - baseline), font,
                scale, c, 1, cv::LINE_AA);
  }
}

// OpenCV 8-bit hue (0..179) of a Q13 angle in [-pi, pi]: -pi and +pi meet (red).
uint8_t hueOfTheta(int32_t theta_q13) {
  const int64_t num = static_cast<int64_t>(theta_q13 + kQ13Pi) * 180;
  return static_cast<uint8_t>((num / (2 * kQ13Pi)) % 180);
}

cv::Scalar bgrOfHue(uint8_t hue) {
  cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(hue, 255, 255)), bgr;
  cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
  const cv::Vec3b v = bgr.at<cv::Vec3b>(0, 0);
  return cv::Scalar(v[0], v[1], v[2]);
}

// A small colour wheel in the bottom-right corner: the hue at screen angle a is the hue of
// theta = a (theta runs from +x towards +y, i.e. clockwise on the screen).
void drawHueWheel(cv::Mat* bgr) {
  const int r = std::min(18, std::min(bgr->cols, bgr->rows) / 8);
  if (r < 5) return;
  const cv::Point c(bgr->cols - r - 4, bgr->rows - r - 4);
  for (int dy = -r; dy <= r; ++dy) {
    for (int dx = -r; dx <= r; ++dx) {
      const double d = std::hypot(dx, dy);
      if (d > r || d < r * 0.45) continue;
      const double a = std::atan2(static_cast<double>(dy), static_cast<double>(dx));
      const int32_t theta_q13 = static_cast<int32_t>(std::lround(a * kQ13One));
      const cv::Scalar s = bgrOfHue(hueOfTheta(std::clamp(theta_q13, -kQ13Pi, kQ13Pi)));
      bgr->at<cv::Vec3b>(c.y + dy, c.x + dx) =
          cv::Vec3b(static_cast<uint8_t>(s[0]), static_cast<uint8_t>(s[1]), static_cast<uint8_t>(s[2]));
    }
  }
  cv::line(*bgr, c, c + cv::Point(r, 0), cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
}

// The magnitude (Q13) drawn white: fixed, or the 99.5th percentile of the frame.
int magnitudeWhite(const Image<int16_t>& magnitude, int fixed_q13, bool* automatic) {
  *automatic = fixed_q13 <= 0;
  if (!*automatic) return fixed_q13;
  std::vector<uint32_t> hist(32768, 0);
  const size_t n = static_cast<size_t>(magnitude.width()) * magnitude.height();
  int max_v = 0;
  for (size_t i = 0; i < n; ++i) {
    const int v = std::max<int>(0, magnitude.data()[i]);
    ++hist[v];
    max_v = std::max(max_v, v);
  }
  const uint64_t rank = static_cast<uint64_t>(std::ceil(0.995 * static_cast<double>(n)));
  uint64_t acc = 0;
  int p = 0;
  for (int v = 0; v < 32768; ++v) {
    acc += hist[v];
    if (acc >= rank) {
      p = v;
      break;
    }
  }
  if (p == 0) p = max_v;
  return std::max(p, 1);
}

cv::Mat grayBgr(const FrontEndFrame& f, double factor = 1.0) {
  cv::Mat g = wrap(f.gray, CV_8UC1), out;
  if (factor != 1.0) {
    cv::Mat dim;
    g.convertTo(dim, CV_8UC1, factor);
    cv::cvtColor(dim, out, cv::COLOR_GRAY2BGR);
  } else {
    cv::cvtColor(g, out, cv::COLOR_GRAY2BGR);
  }
  return out;
}

cv::Mat smoothedPicture(const FrontEndFrame& f) {
  cv::Mat out8;
  wrap(f.smoothed_q13, CV_16SC1).convertTo(out8, CV_8UC1, 255.0 / kQ13One);
  cv::Mat bgr;
  cv::cvtColor(out8, bgr, cv::COLOR_GRAY2BGR);
  drawLegend(&bgr, {"smoothed (preprocess): Q13 [0, 8192] -> 0..255"});
  return bgr;
}

cv::Mat magnitude8(const FrontEndFrame& f, int white_q13) {
  cv::Mat m8;
  wrap(f.magnitude_q13, CV_16SC1).convertTo(m8, CV_8UC1, 255.0 / white_q13);
  return m8;
}

cv::Mat magnitudePicture(const FrontEndFrame& f, int white_q13, bool automatic) {
  cv::Mat bgr;
  cv::cvtColor(magnitude8(f, white_q13), bgr, cv::COLOR_GRAY2BGR);
  drawLegend(&bgr, {format(automatic ? "magnitude (gradient): white = %.3f (auto, 99.5th pct)"
                                     : "magnitude (gradient): white = %.3f (fixed)",
                           q13ToDouble(white_q13))});
  return bgr;
}

cv::Mat thetaPicture(const FrontEndFrame& f, int white_q13) {
  const cv::Mat value = magnitude8(f, white_q13);
  cv::Mat hsv(f.theta_q13.height(), f.theta_q13.width(), CV_8UC3);
  for (int y = 0; y < hsv.rows; ++y) {
    cv::Vec3b* row = hsv.ptr<cv::Vec3b>(y);
    const uint8_t* v = value.ptr<uint8_t>(y);
    for (int x = 0; x < hsv.cols; ++x) {
      row[x] = cv::Vec3b(hueOfTheta(f.theta_q13.at(x, y)), 255, v[x]);
    }
  }
  cv::Mat bgr;
  cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
  drawHueWheel(&bgr);
  drawLegend(&bgr, {"theta (gradient): hue = direction dark -> bright (wheel),",
                    format("value = magnitude (white = %.3f)", q13ToDouble(white_q13))});
  return bgr;
}

cv::Mat kirschPicture(const FrontEndFrame& f, int d, int max_all) {
  cv::Mat k8;
  wrap(f.kirsch[d], CV_16UC1).convertTo(k8, CV_8UC1, 255.0 / max_all);
  cv::Mat bgr;
  cv::cvtColor(k8, bgr, cv::COLOR_GRAY2BGR);
  drawLegend(&bgr, {std::string("kirsch ") + kDirectionSuffix[d] +
                        format(": white = %.0f (max of the 4; full scale %.0f)", max_all, kKirschMax)});
  return bgr;
}

cv::Mat binaryPicture(const FrontEndFrame& f, int d) {
  cv::Mat bgr = grayBgr(f);
  const Image<uint8_t>& bw = f.binary[d];
  int count = 0;
  for (int y = 0; y < bw.height(); ++y) {
    cv::Vec3b* row = bgr.ptr<cv::Vec3b>(y);
    for (int x = 0; x < bw.width(); ++x) {
      if (bw.at(x, y)) {
        // Value 1 (or the thesis's 0/1 planes) red; value 2, the other edge polarity, orange.
        row[x] = bw.at(x, y) == 2 ? cv::Vec3b(0, 160, 255) : cv::Vec3b(0, 0, 255);
        ++count;
      }
    }
  }
  std::vector<std::string> lines = {std::string("binary ") + kDirectionSuffix[d] +
                                    format(" (red/orange: the two polarities): %.0f px", count)};
  if (f.thresholds_from.valid) {
    const DirectionStatistics& s = f.thresholds_from.direction[d];
    lines.push_back(format("mean %.1f sigma %.1f (Kirsch units)", s.mean_q4 / 16.0, s.sigma_q4 / 16.0));
  } else {
    lines.push_back("no statistics yet (previous-frame mode, first frame)");
  }
  drawLegend(&bgr, lines);
  return bgr;
}

cv::Point endpoint(uint16_t x, uint16_t y) { return cv::Point(x, y); }

cv::Mat segmentsPicture(const FrontEndFrame& f, int d, double dim) {
  cv::Mat bgr = grayBgr(f, dim);
  const SegmentList& list = f.segments[d];
  for (const LineSegment& s : list.segments) {
    cv::line(bgr, endpoint(s.x0, s.y0), endpoint(s.x1, s.y1), bgrOfHue(hueOfTheta(s.theta_q13)),
             1, cv::LINE_AA);
  }
  for (const LineSegment& s : list.segments) {
    for (const cv::Point& p : {endpoint(s.x0, s.y0), endpoint(s.x1, s.y1)}) {
      if (p.x < bgr.cols && p.y < bgr.rows) bgr.at<cv::Vec3b>(p) = cv::Vec3b(255, 255, 255);
    }
  }
  drawHueWheel(&bgr);
  drawLegend(&bgr, {std::string("segments ") + kDirectionSuffix[d] +
                        format(": %.0f (colour = theta, endpoints white)",
                               static_cast<double>(list.segments.size())),
                    format("dropped px %.0f, overflow %.0f", list.dropped_pixels,
                           list.segment_overflow)});
  return bgr;
}

// The shadow compensation (binarize): each tile whose low threshold was scaled down tinted blue,
// the more the lower; the statistics the frame was thresholded with, the floor from the options.
cv::Mat shadowPicture(const FrontEndFrame& f, uint16_t floor_q8) {
  cv::Mat bgr = grayBgr(f);
  const FrameStatistics& s = f.thresholds_from;
  int lowered = 0;
  uint32_t lowest = 256;
  for (int j = 0; j < s.tiles_y; ++j)
    for (int i = 0; i < s.tiles_x; ++i) {
      const uint32_t scale = shadowScaleQ8(s, i, j, floor_q8);
      if (scale >= 256) continue;
      ++lowered;
      lowest = std::min(lowest, scale);
      const double a = 0.5 * (256.0 - scale) / std::max(1.0, 256.0 - floor_q8);
      const cv::Rect tile(i * kShadowTile, j * kShadowTile, kShadowTile, kShadowTile);
      cv::Mat roi = bgr(tile & cv::Rect(0, 0, bgr.cols, bgr.rows));
      cv::addWeighted(roi, 1.0 - a, cv::Mat(roi.size(), roi.type(), cv::Scalar(255, 64, 0)), a, 0.0, roi);
    }
  std::vector<std::string> lines = {"shadow compensation (binarize): low threshold scaled per 16x16 tile"};
  if (s.tiles_x == 0 || floor_q8 >= 256) {
    lines.push_back(floor_q8 >= 256 ? "off (shadow_floor 1)" : "no tiles in these statistics");
  } else {
    lines.push_back(format("floor %.2f: %.0f of %.0f tiles lowered", floor_q8 / 256.0, lowered,
                           static_cast<double>(s.tiles_x) * s.tiles_y));
    if (lowered > 0) lines.push_back(format("lowest scale %.2f (bluest)", lowest / 256.0));
  }
  drawLegend(&bgr, lines);
  return bgr;
}

cv::Mat segmentsAllPicture(const FrontEndFrame& f, double dim) {
  cv::Mat bgr = grayBgr(f, dim);
  size_t total = 0;
  std::vector<std::string> lines(1);
  std::vector<cv::Scalar> colours = {cv::Scalar(255, 255, 255)};
  for (int d = 0; d < kNumDirections; ++d) {
    for (const LineSegment& s : f.segments[d].segments) {
      cv::line(bgr, endpoint(s.x0, s.y0), endpoint(s.x1, s.y1), kDirectionColour[d], 1,
               cv::LINE_AA);
    }
    total += f.segments[d].segments.size();
    lines.push_back(std::string(kDirectionSuffix[d]) +
                    format(": %.0f", static_cast<double>(f.segments[d].segments.size())));
    colours.push_back(kDirectionColour[d]);
  }
  lines[0] = format("segments, all directions: %.0f", static_cast<double>(total));
  drawLegend(&bgr, lines, colours);
  return bgr;
}

}  // namespace

std::vector<std::string> stagePictureNames() {
  std::vector<std::string> names = {"gray", "smoothed", "magnitude", "theta"};
  const auto per_direction = [&](const std::string& prefix) {
    for (const char* d : kDirectionSuffix) names.push_back(prefix + d);
  };
  per_direction("kirsch_");
  per_direction("binary_");
  names.push_back("shadow");
  per_direction("segments_");
  names.push_back("segments_all");
  return names;
}

std::vector<StagePicture> makeStagePictures(const FrontEndFrame& f,
                                            const StagePictureOptions& options) {
  std::vector<StagePicture> out;
  const int w = f.gray.width(), h = f.gray.height();
  if (w <= 0 || h <= 0) return out;
  bool automatic = false;
  const int white_q13 = magnitudeWhite(f.magnitude_q13, options.magnitude_white_q13, &automatic);
  int kirsch_max = 1;
  for (int d = 0; d < kNumDirections; ++d) {
    const size_t n = static_cast<size_t>(f.kirsch[d].width()) * f.kirsch[d].height();
    for (size_t i = 0; i < n; ++i) kirsch_max = std::max<int>(kirsch_max, f.kirsch[d].data()[i]);
  }

  auto add = [&](const std::string& name, cv::Mat bgr) { out.push_back({name, std::move(bgr)}); };
  cv::Mat gray = grayBgr(f);
  drawLegend(&gray, {format("gray (preprocess): %.0fx%.0f", w, h)});
  add("gray", gray);
  add("smoothed", smoothedPicture(f));
  add("magnitude", magnitudePicture(f, white_q13, automatic));
  add("theta", thetaPicture(f, white_q13));
  for (int d = 0; d < kNumDirections; ++d) {
    add(std::string("kirsch_") + kDirectionSuffix[d], kirschPicture(f, d, kirsch_max));
  }
  for (int d = 0; d < kNumDirections; ++d) {
    add(std::string("binary_") + kDirectionSuffix[d], binaryPicture(f, d));
  }
  add("shadow", shadowPicture(f, options.shadow_floor_q8));
  for (int d = 0; d < kNumDirections; ++d) {
    add(std::string("segments_") + kDirectionSuffix[d],
        segmentsPicture(f, d, options.segment_background_dim));
  }
  add("segments_all", segmentsAllPicture(f, options.segment_background_dim));
  return out;
}

}  // namespace tools
}  // namespace ravven_tag
