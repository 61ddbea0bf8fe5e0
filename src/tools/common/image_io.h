// Image files for the tools: robust loading (one reason string per bad file, never an exception
// or a decoder's own message on stderr) and conversion of any decoded image to mono8 / bgr8.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/core/utils/logger.hpp>

#include "ravven_tag/preprocess.h"

namespace ravven_tag {
namespace tools {

struct InputImage {
  cv::Mat pixels;  // CV_8UC1 or CV_8UC3 (BGR)
  PixelFormat format = PixelFormat::kMono8;
  std::string note;  // how the file was converted, when it was
};

// The largest image the tools decode: 2^25 pixels (e.g. 8192 x 4096; a 12 MP photo is 4000 x
// 3000). A PNG, JPEG, BMP or PNM file that declares more is refused before it is decoded (OpenCV
// would allocate the declared size first: a 2 KB JPEG declaring 44352 x 8192 took 1 GB).
constexpr uint64_t kMaxImagePixels = uint64_t(1) << 25;

// Reads and decodes `path`; false with a one-line `reason` (missing, a directory, empty, not an
// image, truncated, declares more than kMaxImagePixels, unsupported channels).
bool loadImage(const std::string& path, InputImage* img, std::string* reason);

// The same for the bytes of an image file already in memory (loadImage reads the file, then
// decodes here): false with a one-line `reason` (empty, not an image, truncated, too large ...).
bool decodeImage(const std::vector<uchar>& bytes, InputImage* img, std::string* reason);

// Any decoded image -> 8-bit mono or BGR (16-bit scaled, alpha dropped ...).
bool toEightBit(const cv::Mat& in, InputImage* out, std::string* reason);

// Restores OpenCV's log level when it goes out of scope (the tools mute OpenCV's own warnings).
class ScopedOpenCvLogLevel {
 public:
  explicit ScopedOpenCvLogLevel(cv::utils::logging::LogLevel level)
      : saved_(cv::utils::logging::setLogLevel(level)) {}
  ~ScopedOpenCvLogLevel() { cv::utils::logging::setLogLevel(saved_); }

 private:
  cv::utils::logging::LogLevel saved_;
};

}  // namespace tools
}  // namespace ravven_tag
