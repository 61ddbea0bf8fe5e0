// A grid of lines as tests draw it: n x n cells `pitch` px apart, lines `line` px wide, dark lines
// (40) on light cells (200) or the other way round, on a mid-gray (128) 752x480 frame, rotated by
// 20 degrees about the frame's centre (so that no edge lies along a Kirsch axis), blurred (sigma
// 0.8).
#pragma once

#include <opencv2/imgproc.hpp>

namespace ravven_tag {
namespace test {

inline cv::Mat drawGrid(int n, int pitch, int line, bool dark_lines) {
  const int side = n * pitch + line;
  cv::Mat grid(side, side, CV_8UC1, cv::Scalar(dark_lines ? 200 : 40));
  const cv::Scalar ink(dark_lines ? 40 : 200);
  for (int k = 0; k <= n; ++k) {
    cv::rectangle(grid, cv::Rect(k * pitch, 0, line, side), ink, cv::FILLED);
    cv::rectangle(grid, cv::Rect(0, k * pitch, side, line), ink, cv::FILLED);
  }
  cv::Mat frame(480, 752, CV_8UC1, cv::Scalar(128));
  cv::Mat m = cv::getRotationMatrix2D(cv::Point2f(0.5f * side, 0.5f * side), 20, 1.0);
  m.at<double>(0, 2) += 376 - 0.5 * side;
  m.at<double>(1, 2) += 240 - 0.5 * side;
  cv::warpAffine(grid, frame, m, frame.size(), cv::INTER_LINEAR, cv::BORDER_TRANSPARENT);
  cv::GaussianBlur(frame, frame, cv::Size(0, 0), 0.8);
  return frame;
}

}  // namespace test
}  // namespace ravven_tag
