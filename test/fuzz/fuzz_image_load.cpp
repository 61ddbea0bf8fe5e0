// Fuzz harness: the tools' image loading path (src/tools/common/image_io.h): a file of any
// bytes -> decodeImage / loadImage (OpenCV's decoders behind one reason string) -> the 8-bit
// conversion, and then what detect and stages do with a loaded image: the Detector on it. A bad file must give
// false and a one-line reason, never an exception, a crash or a decoder's message.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "common/image_io.h"
#include "fuzz_input.h"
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

namespace {

bool sameImage(const tools::InputImage& a, const tools::InputImage& b) {
  if (a.format != b.format || a.pixels.size() != b.pixels.size() || a.pixels.type() != b.pixels.type()) return false;
  for (int y = 0; y < a.pixels.rows; ++y)
    if (std::memcmp(a.pixels.ptr(y), b.pixels.ptr(y), a.pixels.cols * a.pixels.elemSize()) != 0) return false;
  return true;
}

}  // namespace

// The bytes are an image file: decoded in memory (decodeImage); one input in 32 (by its length)
// is also written to a file and read back through loadImage, which must give the same answer.
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  static const std::string path = fuzz::scratchDir() + "/ravven_fuzz_image_" + std::to_string(::getpid());
  static std::unique_ptr<Detector> detector = [] {
    std::unique_ptr<Detector> d;
    Detector::create(DetectorOptions(), &d);
    return d;
  }();
  static const tools::ScopedOpenCvLogLevel quiet(cv::utils::logging::LOG_LEVEL_SILENT);
  const std::vector<uchar> bytes(data, data + size);
  tools::InputImage img;
  std::string reason;
  const bool loaded = tools::decodeImage(bytes, &img, &reason);
  if (size % 32 == 1) {
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (f == nullptr) return 0;
    if (size > 0) std::fwrite(data, 1, size, f);
    std::fclose(f);
    tools::InputImage from_file;
    std::string file_reason;
    const bool file_loaded = tools::loadImage(path, &from_file, &file_reason);
    if (file_loaded != loaded || (loaded && !sameImage(img, from_file))) __builtin_trap();
    if (!file_loaded && (file_reason.empty() || file_reason.find('\n') != std::string::npos)) __builtin_trap();
  }
  if (!loaded) {
    if (reason.empty() || reason.find('\n') != std::string::npos) __builtin_trap();
    return 0;
  }
  const cv::Mat& m = img.pixels;
  if (m.depth() != CV_8U || (m.channels() != 1 && m.channels() != 3)) __builtin_trap();
  if ((m.channels() == 1) != (img.format == PixelFormat::kMono8)) __builtin_trap();
  // The Detector on what was loaded: always on images up to 320x240 pixels, on larger ones (up to
  // 2048x2048) for one input in 8 (by its length): the frames themselves are the detector
  // harness's; here the views of decoded images of every shape, at a cost the decoding sets.
  const long pixels = static_cast<long>(m.cols) * m.rows;
  if (detector && (pixels <= 320L * 240L || (size % 8 == 3 && pixels <= 2048L * 2048L))) {
    DetectionResult r;
    detector->detect(ImageView<const uint8_t>(m.data, m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step)),
                     img.format, nullptr, &r);
  }
  return 0;
}
