// Fuzz harness: the fused Detector (stages 1-8) on an arbitrary frame.
//
// Input: a configuration (tag families, decimation, capacity growth, decoder options), the front
// end's and the quad stage's in-flight options, an optional camera, the frame's declared width,
// height, stride and pixel format, then pixel bytes (repeated to fill the declared size).
// Every value the public API accepts may come out, and many it refuses: the Detector must refuse
// those with a Status, never crash, read outside the frame or loop.
//   * Sizes 0 .. 65535 (and negative ones); frames up to 1.2 MB are real buffers, larger ones
//     that no decimation fits (a side above 8 x 2048) are a view over a few bytes: the Detector
//     must say no before it reads.
//   * A stride shorter than a row must be refused.
//   * Each input runs a fixed 16x16 frame first (the previous-frame statistics start the same
//     for every input), then the frame, then optionally the frame again at another size (the
//     statistics of one size used for the next; that size biased small).
#include <cstdint>
#include <cstring>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "fuzz_input.h"
#include "ravven_tag/detector.h"

using namespace ravven_tag;
using ravven_tag::fuzz::FuzzInput;

namespace {

constexpr std::size_t kMaxFrameBytes = 1200 * 1024;

const std::vector<std::vector<std::string>>& familySets() {
  static const std::vector<std::vector<std::string>> sets = {
      {"tag36h11"},         {"tag36h11"},      {"tag25h9"},          {"tag16h5"},
      {"tagStandard41h12"}, {"tagCircle21h7"}, {"tag36h11", "tag25h9"}, {"tagCustom48h12"},
  };
  return sets;
}

// Detectors by configuration: creating one builds the code-book tables (milliseconds).
Detector* detectorFor(uint32_t key, const DetectorOptions& options) {
  static std::map<uint32_t, std::unique_ptr<Detector>> cache;
  auto it = cache.find(key);
  if (it != cache.end()) return it->second.get();
  if (cache.size() >= 24) cache.clear();
  std::unique_ptr<Detector> d;
  if (!Detector::create(options, &d).ok()) d.reset();
  Detector* p = d.get();
  cache[key] = std::move(d);
  return p;
}

FrontEndOptions frontEndOptions(FuzzInput* in) {
  FrontEndOptions o;
  const uint8_t which = in->u8();  // which fields to take from the input (else defaults)
  if (which & 1) {
    o.binarize.k_lo_q8 = in->u16();
    o.binarize.k_hi_q8 = in->u16();
    o.binarize.t_mag_q13 = static_cast<int16_t>(in->u16());
  }
  if (which & 2) {
    o.binarize.split_polarity = in->flag();
    o.binarize.orientation_gate_q13 = static_cast<int16_t>(in->u16());
    o.binarize.shadow_floor_q8 = in->u16();
    o.binarize.contrast_floor_q8 = in->u16();
  }
  if (which & 4) {
    o.binarize.statistics_mode = static_cast<StatisticsMode>(in->range(0, 1));
    o.preprocess.gray_mode = static_cast<GrayMode>(in->range(0, 1));
    o.kirsch.symmetric = in->flag();
    o.keep_kirsch = in->flag();
  }
  if (which & 8) {
    o.segmenter.min_pixels = static_cast<int>(in->u16()) - 16;
    o.segmenter.label_capacity = static_cast<int>(in->u16()) - 16;
    o.segmenter.segment_capacity = static_cast<int>(in->u16()) - 16;
  }
  if (which & 16) o.threads = in->range(0, 3);
  return o;
}

QuadOptions quadOptions(FuzzInput* in) {
  QuadOptions o;
  const uint8_t which = in->u8();
  if (which & 1) {
    o.min_segment_length = in->range(-2, 64);
    o.max_theta_misalignment_deg = in->real(0, 90);
    o.min_contrast = in->real(0, 64);
  }
  if (which & 2) {
    o.max_gap_fraction = in->real(0, 2);
    o.min_gap_px = in->real(0, 32);
    o.max_overshoot_fraction = in->real(0, 2);
    o.min_turn_deg = in->real(0, 90);
  }
  if (which & 4) {
    o.merge_angle_deg = in->real(0, 45);
    o.merge_gap_px = in->real(0, 32);
    o.min_area_px2 = in->real(0, 1000);
  }
  if (which & 8) {
    o.refine_edges = in->flag();
    o.refine_search_px = in->real(0, 10);
    o.complete_three_sides = in->flag();
    o.min_interior_range_fraction = in->real(0, 1);
  }
  if (which & 16) o.max_quads = in->range(-1, 2048);
  if (which & 32) o.threads = in->range(0, 3);
  return o;
}

// A side of the second frame, 0 .. 1023, biased small: bits 12-14 of the word say how many of its
// ten low bits count (3 .. 10), so that the second frame costs little on average.
int smallSide(FuzzInput* in) {
  const uint16_t v = in->u16();
  return (v & 1023) >> (7 - ((v >> 12) & 7));
}

void runFrame(Detector* det, const uint8_t* pixels, int width, int height, std::ptrdiff_t stride,
              int bpp, PixelFormat format, const CameraIntrinsics* camera) {
  DetectionResult result;
  const Status st = det->detect(ImageView<const uint8_t>(pixels, width, height, stride), format, camera, &result);
  // A row shorter than its pixels is not a frame.
  if (st.ok() && stride < static_cast<std::ptrdiff_t>(width) * bpp) __builtin_trap();
  if (!st.ok()) return;
  // Poses, when there are any, are one per detection.
  if (!result.poses.empty() && result.poses.size() != result.detections.size()) __builtin_trap();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  FuzzInput in(data, size);
  // ---- configuration: one Detector per key ----
  const uint8_t c0 = in.u8();
  const uint8_t c1 = in.u8();
  DetectorOptions options;
  options.families = familySets()[c0 & 7];
  options.decimate = ((c0 >> 3) & 15) % 10 - (((c0 >> 3) & 15) == 15 ? 10 : 0);  // -1 .. 9
  options.grow_capacity = (c0 & 0x80) != 0;
  options.decode.max_hamming = (c1 & 3) + ((c1 & 0x80) ? 2 : 0);                  // 0 .. 5
  options.decode.decode_sharpening = ((c1 >> 2) & 3) * 0.25;
  options.decode.min_decision_margin = ((c1 >> 4) & 1) ? 30.0 : 0.0;
  options.decode.max_border_error_fraction = ((c1 >> 5) & 1) ? 1.0 : 0.25;
  options.decode.min_white_black_diff = ((c1 >> 6) & 1) ? 0.0 : 5.0;
  options.default_tag_size_m = 0.16;
  Detector* det = detectorFor(static_cast<uint32_t>(c0) | (static_cast<uint32_t>(c1) << 8), options);
  if (det == nullptr) return 0;

  // ---- in-flight options (refused ones leave the defaults in place) ----
  if (!det->setFrontEndOptions(frontEndOptions(&in)).ok()) det->setFrontEndOptions(FrontEndOptions());
  if (!det->setQuadOptions(quadOptions(&in)).ok()) det->setQuadOptions(QuadOptions());

  CameraIntrinsics camera;
  const bool with_camera = in.flag();
  if (with_camera) {
    camera.fx = in.real(1, 2000);
    camera.fy = in.real(1, 2000);
    camera.cx = in.real(-100, 1000);
    camera.cy = in.real(-100, 1000);
    if (in.flag()) {
      for (double& k : camera.dist) k = in.real(-1, 1);
    }
  }

  // ---- the frame ----
  const uint8_t fmt = in.u8();
  const PixelFormat format = static_cast<PixelFormat>(fmt % 3);
  const int bpp = format == PixelFormat::kMono8 ? 1 : 3;
  int width = in.u16();
  int height = in.u16();
  if (fmt & 0x40) width = -width;
  if (fmt & 0x80) height = -height;
  const int stride_delta = static_cast<int8_t>(in.u8());
  const bool second_size = (fmt & 0x20) != 0;
  const int width2 = smallSide(&in), height2 = smallSide(&in);

  // First a fixed frame, so that every input starts from the same previous-frame statistics.
  {
    static const std::vector<uint8_t> fixed(16 * 16 * 3, 128);
    DetectionResult r;
    det->detect(ImageView<const uint8_t>(fixed.data(), 16, 16, 48), format, nullptr, &r);
  }

  const std::ptrdiff_t row = static_cast<std::ptrdiff_t>(width) * bpp;
  std::ptrdiff_t stride = row + stride_delta;
  if (stride < 0) stride = 0;
  const uint8_t* pixels = in.rest();
  const std::size_t npix = in.remaining();
  if (width > 0 && height > 0) {
    const std::size_t need = static_cast<std::size_t>(height - 1) * static_cast<std::size_t>(stride) +
                             static_cast<std::size_t>(row);
    if (need <= kMaxFrameBytes) {
      static std::vector<uint8_t> frame;  // reused; tile() fills it whole
      frame.resize(need);
      fuzz::tile(pixels, npix, frame.data(), frame.size());
      runFrame(det, frame.data(), width, height, stride, bpp, format, with_camera ? &camera : nullptr);
    } else if (width > 8 * kMaxImageWidth || height > 8 * kMaxImageHeight) {
      // A declared size no decimation fits, over the few bytes there are: refused unread.
      DetectionResult r;
      std::vector<uint8_t> little(pixels, pixels + npix);
      if (det->detect(ImageView<const uint8_t>(little.data(), width, height, stride), format, nullptr, &r).ok())
        __builtin_trap();
    }
  } else {
    // Empty or negative sizes, with or without data: refused.
    DetectionResult r;
    std::vector<uint8_t> little(pixels, pixels + npix);
    if (det->detect(ImageView<const uint8_t>(little.empty() ? nullptr : little.data(), width, height, stride),
                    format, nullptr, &r).ok())
      __builtin_trap();
  }
  if (second_size && width2 > 0 && height2 > 0) {
    static std::vector<uint8_t> frame;
    frame.resize(static_cast<std::size_t>(width2) * height2 * bpp);
    fuzz::tile(pixels, npix, frame.data(), frame.size());
    runFrame(det, frame.data(), width2, height2, static_cast<std::ptrdiff_t>(width2) * bpp, bpp, format,
             with_camera ? &camera : nullptr);
  }
  return 0;
}
