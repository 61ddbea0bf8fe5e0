// OpenCV plot of a flight (flight_plot.h).
#include "ros_tools/flight_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace ravven_tag {
namespace flight {
namespace {

constexpr int kLeft = 80, kRight = 20, kTop = 28, kBottom = 26;
const cv::Scalar kAxis(90, 90, 90), kGrid(225, 225, 225), kText(20, 20, 20);

// A "nice" tick step (1, 2 or 5 times a power of ten) for about `n` ticks over `span`.
double tickStep(double span, int n) {
  const double raw = span / std::max(1, n);
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    if (m * p >= raw) return m * p;
  }
  return 10.0 * p;
}

std::string fmt(double v) {
  char b[32];
  std::snprintf(b, sizeof(b), std::abs(v) < 10 ? "%.2g" : "%.0f", std::abs(v) < 1e-12 ? 0.0 : v);
  return b;
}

}  // namespace

cv::Scalar backendColor(const std::string& backend) {
  if (backend == "chain") return cv::Scalar(200, 110, 20);     // blue
  if (backend == "fused") return cv::Scalar(40, 160, 40);      // green
  if (backend == "apriltag3") return cv::Scalar(30, 60, 220);  // red
  return cv::Scalar(160, 60, 160);
}

Status writePlot(const std::string& path, const std::string& title, const std::vector<PlotPanel>& panels,
                 int width, int panel_height) {
  if (panels.empty()) return Status::Error(StatusCode::kInvalidArgument, "plot: no panels");
  try {
    double t0 = 1e300, t1 = -1e300;
    for (const PlotPanel& p : panels) {
      for (const PlotSeries& s : p.series) {
        for (double t : s.t) t0 = std::min(t0, t), t1 = std::max(t1, t);
      }
    }
    if (!(t1 > t0)) t0 = 0.0, t1 = 1.0;
    const int header = 30;
    cv::Mat img(header + panel_height * static_cast<int>(panels.size()), width, CV_8UC3,
                cv::Scalar(255, 255, 255));
    cv::putText(img, title, cv::Point(kLeft, 21), cv::FONT_HERSHEY_SIMPLEX, 0.6, kText, 1, cv::LINE_AA);
    const int pw = width - kLeft - kRight;
    for (size_t k = 0; k < panels.size(); ++k) {
      const PlotPanel& panel = panels[k];
      const int y0 = header + static_cast<int>(k) * panel_height + kTop;
      const int ph = panel_height - kTop - kBottom;
      double v0 = 1e300, v1 = -1e300;
      for (const PlotSeries& s : panel.series) {
        for (double v : s.v) {
          if (std::isfinite(v)) v0 = std::min(v0, v), v1 = std::max(v1, v);
        }
      }
      if (!(v1 > v0)) v0 -= 0.5, v1 += 0.5;
      const double pad = 0.05 * (v1 - v0);
      v0 -= pad, v1 += pad;
      auto px = [&](double t, double v) {
        return cv::Point(kLeft + static_cast<int>(std::lround((t - t0) / (t1 - t0) * pw)),
                         y0 + ph - static_cast<int>(std::lround((v - v0) / (v1 - v0) * ph)));
      };
      // Grid and ticks.
      const double vs = tickStep(v1 - v0, 4), ts = tickStep(t1 - t0, 10);
      for (double v = std::ceil(v0 / vs) * vs; v <= v1; v += vs) {
        cv::line(img, px(t0, v), px(t1, v), kGrid, 1);
        cv::putText(img, fmt(v), px(t0, v) + cv::Point(-60, 4), cv::FONT_HERSHEY_SIMPLEX, 0.4, kText, 1, cv::LINE_AA);
      }
      for (double t = std::ceil(t0 / ts) * ts; t <= t1; t += ts) {
        cv::line(img, px(t, v0), px(t, v1), kGrid, 1);
        cv::putText(img, fmt(t), px(t, v0) + cv::Point(-8, 15), cv::FONT_HERSHEY_SIMPLEX, 0.4, kText, 1, cv::LINE_AA);
      }
      cv::rectangle(img, cv::Rect(kLeft, y0, pw, ph), kAxis, 1);
      cv::putText(img, panel.title, cv::Point(kLeft + 6, y0 - 7), cv::FONT_HERSHEY_SIMPLEX, 0.5, kText, 1, cv::LINE_AA);
      // Series in order (the truth first, under the estimates), then the legend along the panel's
      // top right.
      for (const PlotSeries& s : panel.series) {
        std::vector<cv::Point> poly;
        for (size_t i = 0; i < s.t.size() && i < s.v.size(); ++i) {
          if (!std::isfinite(s.v[i])) continue;
          const double v = std::clamp(s.v[i], v0, v1);
          if (s.line) {
            poly.push_back(px(s.t[i], v));
          } else {
            cv::circle(img, px(s.t[i], v), 1, s.color, cv::FILLED, cv::LINE_AA);
          }
        }
        if (poly.size() > 1) cv::polylines(img, poly, false, s.color, 1, cv::LINE_AA);
      }
      int legend_x = width - kRight - 10;
      for (auto it = panel.series.rbegin(); it != panel.series.rend(); ++it) {
        int base = 0;
        const cv::Size size = cv::getTextSize(it->label, cv::FONT_HERSHEY_SIMPLEX, 0.45, 1, &base);
        legend_x -= size.width + 24;
        cv::rectangle(img, cv::Rect(legend_x, y0 - 15, 12, 8), it->color, cv::FILLED);
        cv::putText(img, it->label, cv::Point(legend_x + 16, y0 - 7), cv::FONT_HERSHEY_SIMPLEX, 0.45, kText, 1, cv::LINE_AA);
      }
    }
    cv::putText(img, "time (s)", cv::Point(8, img.rows - 8), cv::FONT_HERSHEY_SIMPLEX, 0.45, kText, 1, cv::LINE_AA);
    if (!cv::imwrite(path, img)) {
      return Status::Error(StatusCode::kIoError, "plot: cannot write " + path);
    }
  } catch (const cv::Exception& e) {
    return Status::Error(StatusCode::kIoError, std::string("plot: OpenCV: ") + e.what());
  }
  return Status::Ok();
}

}  // namespace flight
}  // namespace ravven_tag
