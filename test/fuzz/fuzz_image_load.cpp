// Fuzz harness: the tools' image loading path (src/tools/common/image_io.h): a file of any
// bytes -> loadImage (OpenCV's decoders behind one reason string) -> the 8-bit conversion, and
// then what detect and stages do with a loaded image: the Detector on it. A bad file must give
// false and a one-line reason, never an exception, a crash or a decoder's message.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>

#include <opencv2/core.hpp>

#include "common/image_io.h"
#include "ravven_tag/detector.h"

// Only in a sanitizer build (RAVVEN_SANITIZE defines RAVVEN_SANITIZED): elsewhere the header may
// exist while no sanitizer runtime is linked (a cross build of the replay without ASan).
#if defined(RAVVEN_SANITIZED) && defined(__has_include)
#if __has_include(<sanitizer/common_interface_defs.h>)
#include <sanitizer/common_interface_defs.h>
#define RAVVEN_HAVE_SANITIZER_REPORT_FD 1
#endif
#endif

using namespace ravven_tag;

// loadImage points stderr at /dev/null while a decoder runs (image_io.cpp); a sanitizer report
// from inside a decoder must still be seen, so the sanitizers write to a copy of stderr.
extern "C" int LLVMFuzzerInitialize(int*, char***) {
#ifdef RAVVEN_HAVE_SANITIZER_REPORT_FD
  const int fd = ::dup(2);
  if (fd >= 0) __sanitizer_set_report_fd(reinterpret_cast<void*>(static_cast<intptr_t>(fd)));
#endif
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  static const std::string path = "/tmp/ravven_fuzz_image_" + std::to_string(::getpid());
  static std::unique_ptr<Detector> detector = [] {
    std::unique_ptr<Detector> d;
    Detector::create(DetectorOptions(), &d);
    return d;
  }();
  static const tools::ScopedOpenCvLogLevel quiet(cv::utils::logging::LOG_LEVEL_SILENT);
  if (std::FILE* f = std::fopen(path.c_str(), "wb")) {
    if (size > 0) std::fwrite(data, 1, size, f);
    std::fclose(f);
  } else {
    return 0;
  }
  tools::InputImage img;
  std::string reason;
  if (!tools::loadImage(path, &img, &reason)) {
    if (reason.empty() || reason.find('\n') != std::string::npos) __builtin_trap();
    return 0;
  }
  const cv::Mat& m = img.pixels;
  if (m.depth() != CV_8U || (m.channels() != 1 && m.channels() != 3)) __builtin_trap();
  if ((m.channels() == 1) != (img.format == PixelFormat::kMono8)) __builtin_trap();
  if (detector && static_cast<long>(m.cols) * m.rows <= 2048L * 2048L) {
    DetectionResult r;
    detector->detect(ImageView<const uint8_t>(m.data, m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step)),
                     img.format, nullptr, &r);
  }
  return 0;
}
