// A PNG plot of a flight (bag_bench --out, demo_flight.sh) drawn with OpenCV, since the
// machines this runs on need not have matplotlib: stacked panels sharing the time axis, each a
// true curve and the estimates of one or more backends as dots.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "ravven_tag/status.h"

namespace ravven_tag {
namespace flight {

struct PlotSeries {
  std::string label;
  cv::Scalar color;  // BGR
  bool line = false; // true: a polyline (the truth); false: dots (estimates)
  std::vector<double> t, v;
};

struct PlotPanel {
  std::string title;  // e.g. "camera x in map (m)"
  std::vector<PlotSeries> series;
};

// Draws the panels one above the other (width x panel_height each) and writes `path`.
// Errors: nothing to draw, or the file cannot be written. Never throws.
Status writePlot(const std::string& path, const std::string& title, const std::vector<PlotPanel>& panels,
                 int width = 1200, int panel_height = 230);

// Colours of the backends in every plot (the truth is black).
cv::Scalar backendColor(const std::string& backend);

}  // namespace flight
}  // namespace ravven_tag
