// Fuzz harness: the segment sub-stream and the Table 7.1 pixel words (stream_format.h), as the
// FPGA front end delivers them, and the back end on whatever lists they decode to.
//
// Input: a mode byte, the frame size (width, height 1 .. 2048 and beyond), then 16-bit words.
//   mode & 3 == 0  the words as they are (flipped bits, truncated lists, lying counts, records
//                  past the end, a wrong check word, garbage after the list);
//   mode & 3 == 1  the words are a list body (records + end record): the harness appends its
//                  correct check words and idle words, so that the count, coordinate and order
//                  checks behind the CRC are reached;
//   mode & 3 == 2  as 1, then the body is packed into the segment fields of a frame of pixel
//                  words (gray / Kirsch bytes from the input, a VDMA stride, an optional nonzero
//                  reserved byte) and decoded with decodeFrame;
//   mode & 3 == 3  decodeSegmentStreamFromPixels over the words as pixel words.
// Properties: a failed decode leaves every list empty; a successful one re-encodes to the same
// list words (the grammar is canonical), and its lists go through the back end (stages 6-8 on
// the decoded gray, or a flat one) without a crash.
#include <array>
#include <cstdint>
#include <cstring>
#include <memory>
#include <vector>

#include "fuzz_input.h"
#include "ravven_tag/detector.h"
#include "ravven_tag/fpga/stream_format.h"

using namespace ravven_tag;
using namespace ravven_tag::fpga;
using ravven_tag::fuzz::FuzzInput;

namespace {

Detector* backEnd() {
  static std::unique_ptr<Detector> d = [] {
    std::unique_ptr<Detector> p;
    DetectorOptions o;
    o.default_tag_size_m = 0.16;
    Detector::create(o, &p);
    return p;
  }();
  return d.get();
}

bool allEmpty(const std::array<SegmentList, kNumDirections>& lists) {
  for (const SegmentList& l : lists)
    if (!l.segments.empty() || !l.features.empty() || l.segment_overflow != 0 || l.dropped_pixels != 0) return false;
  return true;
}

// Decoded lists -> the same list words again (no idle words).
void checkRoundTrip(const std::array<SegmentList, kNumDirections>& lists, const DecodeReport& report,
                    const uint16_t* first_word) {
  std::vector<uint16_t> again;
  const Status st = encodeSegmentStream(lists, report.list_words, &again, nullptr, report.format);
  if (!st.ok()) __builtin_trap();
  if (again.size() != report.list_words) __builtin_trap();
  if (std::memcmp(again.data(), first_word, again.size() * sizeof(uint16_t)) != 0) __builtin_trap();
}

void runBackEnd(const std::array<SegmentList, kNumDirections>& lists, ImageView<const uint8_t> gray) {
  Detector* det = backEnd();
  if (det == nullptr) return;
  static const CameraIntrinsics camera = [] {
    CameraIntrinsics c;
    c.fx = c.fy = 500;
    c.cx = 320;
    c.cy = 240;
    return c;
  }();
  DetectionResult r;
  det->detectFromSegments(lists, gray, &camera, &r);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  FuzzInput in(data, size);
  const uint8_t mode = in.u8();
  int width = in.u16() & 0x0FFF;  // 0 .. 4095: past the 2048 limit too
  int height = in.u16() & 0x0FFF;
  std::vector<uint16_t> words(in.remaining() / 2);
  for (uint16_t& w : words) w = in.u16();
  std::array<SegmentList, kNumDirections> lists;
  DecodeReport report;

  switch (mode & 3) {
    case 0: {
      const Status st = decodeSegmentStream(words.empty() ? nullptr : words.data(), words.size(), width, height,
                                            &lists, &report);
      if (!st.ok()) {
        if (!allEmpty(lists)) __builtin_trap();
        return 0;
      }
      if (report.list_words + report.idle_words != words.size()) __builtin_trap();
      checkRoundTrip(lists, report, words.data());
      if (width >= kMinImageSide && height >= kMinImageSide && width <= 1024 && height <= 1024) {
        std::vector<uint8_t> flat(static_cast<std::size_t>(width) * height, static_cast<uint8_t>(mode));
        runBackEnd(lists, ImageView<const uint8_t>(flat.data(), width, height, width));
      }
      return 0;
    }
    case 1:
    case 2: {
      // The body, then its check words and a few idle words.
      const std::size_t body = words.size();
      const uint16_t crc = crc16CcittFalse(words.data(), body);
      words.push_back(makeStreamWord(StreamField::kControl, kCheckSubLo, crc & kStreamPayloadMask));
      words.push_back(makeStreamWord(StreamField::kControl, kCheckSubHi, crc >> kStreamPayloadBits));
      const int idle = (mode >> 2) & 7;
      words.insert(words.end(), idle, kIdleWord);
      if ((mode & 3) == 1) {
        const Status st = decodeSegmentStream(words.data(), words.size(), width, height, &lists, &report);
        if (!st.ok()) {
          if (!allEmpty(lists)) __builtin_trap();
          return 0;
        }
        checkRoundTrip(lists, report, words.data());
        if (width >= kMinImageSide && height >= kMinImageSide && width <= 1024 && height <= 1024) {
          std::vector<uint8_t> flat(static_cast<std::size_t>(width) * height, static_cast<uint8_t>(mode));
          runBackEnd(lists, ImageView<const uint8_t>(flat.data(), width, height, width));
        }
        return 0;
      }
      // A frame of pixel words carrying the stream (when it fits; the rest idle).
      if (width < 1 || height < 1 || static_cast<long>(width) * height > 128L * 1024L) return 0;
      const int pad = (mode >> 5) & 3;
      const std::ptrdiff_t stride = width + pad;
      static std::vector<uint64_t> frame;  // reused (no page faults per input), zeroed each time
      frame.assign(static_cast<std::size_t>(stride) * height, 0);
      std::size_t i = 0;
      for (int y = 0; y < height; ++y) {
        for (int x = 0; x < width; ++x, ++i) {
          const uint16_t seg = i < words.size() ? words[i] : kIdleWord;
          const uint8_t g = static_cast<uint8_t>((x * 7 + y * 13) ^ (i < body ? words[i] : 0));
          frame[static_cast<std::size_t>(y) * stride + x] = packPixelWord(g, g, g ^ 0x55, g ^ 0xAA, g ^ 0xFF, seg);
        }
      }
      if ((mode & 0x80) && !frame.empty()) frame[frame.size() / 2] |= 1;  // a shifted bus
      DecodedFrame decoded;
      const Status st = decodeFrame(ImageView<const uint64_t>(frame.data(), width, height, stride), &decoded);
      if (!st.ok()) return 0;
      if (width >= kMinImageSide && height >= kMinImageSide)
        runBackEnd(decoded.segments, decoded.gray.cview());
      return 0;
    }
    default: {
      std::vector<uint64_t> pixels(words.size() / 4);
      for (std::size_t i = 0; i < pixels.size(); ++i) {
        pixels[i] = static_cast<uint64_t>(words[4 * i]) | static_cast<uint64_t>(words[4 * i + 1]) << 16 |
                    static_cast<uint64_t>(words[4 * i + 2]) << 32 | static_cast<uint64_t>(words[4 * i + 3]) << 48;
      }
      const Status st = decodeSegmentStreamFromPixels(pixels.empty() ? nullptr : pixels.data(), pixels.size(),
                                                      width, height, &lists, &report);
      if (!st.ok() && !allEmpty(lists)) __builtin_trap();
      return 0;
    }
  }
}
