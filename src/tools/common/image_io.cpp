// Image files for the tools (see image_io.h).
#include "common/image_io.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace ravven_tag {
namespace tools {

namespace fs = std::filesystem;

namespace {

// Decoders (libpng, libjpeg) print their own complaints straight to file descriptor 2; the tool
// promises exactly one line per bad file, so they are kept off stderr while a file is decoded, in
// an in-memory file (/dev/null where there is none), and the first line is kept for the reason.
class ScopedStderrCapture {
 public:
  ScopedStderrCapture() {
    std::fflush(stderr);
    saved_ = ::dup(STDERR_FILENO);
    capture_ = ::memfd_create("ravven_decoder_messages", 0);
    const int target = capture_ >= 0 ? capture_ : ::open("/dev/null", O_WRONLY);
    if (saved_ >= 0 && target >= 0) ::dup2(target, STDERR_FILENO);
    if (target >= 0 && target != capture_) ::close(target);
  }
  ~ScopedStderrCapture() { restore(); }
  // Restores stderr; the decoder's first line (empty when it said nothing).
  std::string restore() {
    std::fflush(stderr);
    if (saved_ >= 0) {
      ::dup2(saved_, STDERR_FILENO);
      ::close(saved_);
      saved_ = -1;
    }
    std::string first;
    if (capture_ >= 0) {
      char buf[256];
      const ssize_t n = ::pread(capture_, buf, sizeof(buf), 0);
      if (n > 0) first.assign(buf, static_cast<std::size_t>(n));
      first = first.substr(0, first.find('\n'));
      ::close(capture_);
      capture_ = -1;
    }
    return first;
  }
  ScopedStderrCapture(const ScopedStderrCapture&) = delete;
  ScopedStderrCapture& operator=(const ScopedStderrCapture&) = delete;

 private:
  int saved_ = -1;
  int capture_ = -1;
};

bool readFileBytes(const std::string& path, std::vector<uchar>* bytes, std::string* reason) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) {
    *reason = "is a directory, not an image";
    return false;
  }
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) {
    *reason = std::string("cannot open: ") + std::strerror(errno);
    return false;
  }
  bytes->clear();
  uchar buf[1 << 16];
  size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof(buf), f)) > 0) bytes->insert(bytes->end(), buf, buf + n);
  const bool failed = std::ferror(f) != 0;
  std::fclose(f);
  if (failed) {
    *reason = "read error";
    return false;
  }
  if (bytes->empty()) {
    *reason = "empty file (0 bytes), not an image";
    return false;
  }
  return true;
}

uint32_t be16(const uchar* p) { return (uint32_t(p[0]) << 8) | p[1]; }
uint32_t be32(const uchar* p) { return (be16(p) << 16) | be16(p + 2); }
uint32_t le32(const uchar* p) { return uint32_t(p[0]) | (uint32_t(p[1]) << 8) | (uint32_t(p[2]) << 16) | (uint32_t(p[3]) << 24); }

// The size a PNG, JPEG, BMP or PNM file declares in its header (false: another format, or no
// size found). OpenCV allocates the declared size before it decodes (up to 2^30 pixels), so a
// file of a few bytes that declares 44352x8192 would cost a gigabyte.
bool declaredSize(const std::vector<uchar>& b, uint64_t* w, uint64_t* h) {
  const std::size_t n = b.size();
  if (n >= 24 && std::memcmp(b.data(), "\x89PNG\r\n\x1a\n", 8) == 0 && std::memcmp(&b[12], "IHDR", 4) == 0) {
    *w = be32(&b[16]);
    *h = be32(&b[20]);
    return true;
  }
  if (n >= 4 && b[0] == 0xFF && b[1] == 0xD8) {  // JPEG: the first SOFn marker segment
    std::size_t i = 2;
    while (i + 4 <= n) {
      if (b[i] != 0xFF) {  // garbage between segments: libjpeg skips to the next marker too
        ++i;
        continue;
      }
      const uchar m = b[i + 1];
      if (m == 0xFF) { ++i; continue; }
      // FF 00 is a stuffed zero, not a marker: libjpeg skips it as garbage and looks further.
      if (m == 0x00 || m == 0xD8 || m == 0x01 || (m >= 0xD0 && m <= 0xD7)) { i += 2; continue; }
      if (m == 0xD9 || m == 0xDA) return false;  // end, or the scan before any frame header
      const std::size_t len = be16(&b[i + 2]);
      if (m >= 0xC0 && m <= 0xCF && m != 0xC4 && m != 0xC8 && m != 0xCC) {
        if (i + 9 > n) return false;
        *h = be16(&b[i + 5]);
        *w = be16(&b[i + 7]);
        return true;
      }
      i += 2 + len;
    }
    return false;
  }
  if (n >= 26 && b[0] == 'B' && b[1] == 'M') {
    const int32_t bw = static_cast<int32_t>(le32(&b[18])), bh = static_cast<int32_t>(le32(&b[22]));
    *w = static_cast<uint64_t>(bw < 0 ? -static_cast<int64_t>(bw) : bw);
    *h = static_cast<uint64_t>(bh < 0 ? -static_cast<int64_t>(bh) : bh);
    return true;
  }
  if (n >= 3 && b[0] == 'P' && b[1] >= '1' && b[1] <= '6') {  // PNM: "P5 <w> <h> ..." with comments
    std::size_t i = 2;
    uint64_t v[2] = {0, 0};
    for (int k = 0; k < 2; ++k) {
      for (;;) {
        while (i < n && std::isspace(b[i])) ++i;
        if (i < n && b[i] == '#') {
          while (i < n && b[i] != '\n') ++i;
          continue;
        }
        break;
      }
      if (i >= n || !std::isdigit(b[i])) return false;
      while (i < n && std::isdigit(b[i]) && v[k] < (1ull << 40)) v[k] = v[k] * 10 + (b[i++] - '0');
    }
    *w = v[0];
    *h = v[1];
    return true;
  }
  return false;
}

}  // namespace

// Any decoded image -> 8-bit mono or BGR: 16-bit scaled by 1/257, signed types offset to the
// middle, floats in [0, 1] scaled by 255 (others saturated), 32-bit integers min-max stretched;
// alpha dropped; gray + alpha keeps the gray.
bool toEightBit(const cv::Mat& in, InputImage* out, std::string* reason) {
  cv::Mat m;
  switch (in.depth()) {
    case CV_8U:
      m = in;
      break;
    case CV_16U:
      in.convertTo(m, CV_8U, 1.0 / 257.0);
      out->note = "16-bit scaled to 8-bit";
      break;
    case CV_8S:
      in.convertTo(m, CV_8U, 1.0, 128.0);
      out->note = "signed 8-bit offset by 128";
      break;
    case CV_16S:
      in.convertTo(m, CV_8U, 1.0 / 257.0, 128.0);
      out->note = "signed 16-bit scaled to 8-bit";
      break;
    case CV_32F:
    case CV_64F: {
      double lo = 0.0, hi = 0.0;
      cv::minMaxLoc(in.reshape(1), &lo, &hi);
      const bool unit = lo >= 0.0 && hi <= 1.0;
      in.convertTo(m, CV_8U, unit ? 255.0 : 1.0);
      out->note = unit ? "float [0, 1] scaled to 8-bit" : "float saturated to 8-bit";
      break;
    }
    default: {
      double lo = 0.0, hi = 0.0;
      cv::minMaxLoc(in.reshape(1), &lo, &hi);
      const double scale = hi > lo ? 255.0 / (hi - lo) : 1.0;
      in.convertTo(m, CV_8U, scale, -lo * scale);
      out->note = "32-bit stretched to 8-bit";
      break;
    }
  }
  switch (m.channels()) {
    case 1:
      out->pixels = m;
      out->format = PixelFormat::kMono8;
      break;
    case 2:
      cv::extractChannel(m, out->pixels, 0);
      out->format = PixelFormat::kMono8;
      out->note += std::string(out->note.empty() ? "" : ", ") + "alpha dropped";
      break;
    case 3:
      out->pixels = m;
      out->format = PixelFormat::kBgr8;
      break;
    case 4:
      cv::cvtColor(m, out->pixels, cv::COLOR_BGRA2BGR);
      out->format = PixelFormat::kBgr8;
      out->note += std::string(out->note.empty() ? "" : ", ") + "alpha dropped";
      break;
    default:
      *reason = "unsupported image with " + std::to_string(m.channels()) + " channels";
      return false;
  }
  return true;
}

bool loadImage(const std::string& path, InputImage* img, std::string* reason) {
  std::vector<uchar> bytes;
  if (!readFileBytes(path, &bytes, reason)) return false;
  return decodeImage(bytes, img, reason);
}

bool decodeImage(const std::vector<uchar>& bytes, InputImage* img, std::string* reason) {
  if (bytes.empty()) {
    *reason = "empty (0 bytes), not an image";
    return false;
  }
  uint64_t w = 0, h = 0;
  if (declaredSize(bytes, &w, &h) && w * h > kMaxImagePixels) {
    *reason = "declares " + std::to_string(w) + "x" + std::to_string(h) + " pixels, above the " +
              std::to_string(kMaxImagePixels) + " the tools take";
    return false;
  }
  cv::Mat decoded;
  std::string said;
  {
    ScopedStderrCapture capture;
    decoded = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
    said = capture.restore();
  }
  // libjpeg decodes a JPEG with corrupt or missing data anyway, and such an image may hold
  // uninitialised memory (a component whose scan was garbled: other pixels at every decode).
  if (!decoded.empty() && bytes.size() >= 2 && bytes[0] == 0xFF && bytes[1] == 0xD8 &&
      (said.rfind("Corrupt JPEG data", 0) == 0 || said.rfind("Premature end of JPEG file", 0) == 0)) {
    *reason = "corrupt JPEG (" + said + ")";
    return false;
  }
  if (decoded.empty()) {
    *reason = "cannot decode: not an image, or a truncated or corrupt file";
    return false;
  }
  return toEightBit(decoded, img, reason);
}


}  // namespace tools
}  // namespace ravven_tag
