// Writes the seed corpora of test/fuzz/corpus/ (run once; the files are checked in):
//   make_seeds OUT_DIR   -> OUT_DIR/<harness>/<name>
// Frames are rendered synthetic scenes (sim/scene.h), streams and device files come from the
// CPU model's encoder and the emulated device, so every seed is an input the project itself
// produces; the fuzzer mutates from there. tag_map and image_load seeds are written here too
// (the YAML examples of docs/tag_map.md and small images in each format OpenCV reads).
#include <sys/stat.h>

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "ravven_tag/fpga/emulated_device.h"
#include "ravven_tag/fpga/frame_source.h"
#include "ravven_tag/fpga/stream_format.h"
#include "ravven_tag/front_end.h"
#include "ravven_tag/sim/scene.h"

using namespace ravven_tag;
using namespace ravven_tag::fpga;

namespace {

std::string g_out;

void put(std::vector<uint8_t>* b, uint64_t v, int bytes) {
  for (int i = 0; i < bytes; ++i) b->push_back(static_cast<uint8_t>(v >> (8 * i)));
}

void write(const std::string& harness, const std::string& name, const std::vector<uint8_t>& bytes) {
  const std::string dir = g_out + "/" + harness;
  ::mkdir(g_out.c_str(), 0755);
  ::mkdir(dir.c_str(), 0755);
  std::ofstream(dir + "/" + name, std::ios::binary).write(reinterpret_cast<const char*>(bytes.data()),
                                                          static_cast<std::streamsize>(bytes.size()));
}

cv::Mat scene(int width, int height, int tags, uint64_t seed) {
  sim::SceneSpec spec;
  spec.camera.width = width;
  spec.camera.height = height;
  spec.camera.fx = spec.camera.fy = width * 0.9;
  spec.camera.cx = width / 2.0;
  spec.camera.cy = height / 2.0;
  spec.seed = seed;
  spec.noise_sigma = 2.0;
  for (int i = 0; i < tags; ++i) {
    sim::TagPlacement t;
    t.id = i * 7 + 3;
    t.size_m = 0.16;
    t.rvec = sim::rvecFromRollPitchYaw(0.2 * i, 0.3, 0.1 * i);
    t.tvec = cv::Vec3d((i - (tags - 1) / 2.0) * 0.25, 0.02 * i, 0.55 + 0.1 * tags);
    spec.tags.push_back(t);
  }
  sim::RenderedScene r;
  if (!sim::renderScene(spec, &r).ok()) return cv::Mat();
  return r.image;
}

// ---- detector: configuration bytes (defaults), then the frame ----
void detectorSeed(const std::string& name, const cv::Mat& gray, bool rgb, bool camera) {
  std::vector<uint8_t> b;
  b.push_back(0);     // tag36h11, decimate auto, no growth
  b.push_back(2);     // max_hamming 2
  b.push_back(0);     // front-end options: defaults
  b.push_back(0);     // quad options: defaults
  b.push_back(camera ? 1 : 0);
  if (camera) {
    for (double v : {0.9 * gray.cols, 0.9 * gray.cols, gray.cols / 2.0, gray.rows / 2.0}) {
      // FuzzInput::real: kind >= 7, then a 16-bit fraction of the range.
      (void)v;
      b.push_back(7);
      put(&b, 20000, 2);
    }
    b.push_back(0);  // no distortion
  }
  b.push_back(rgb ? 1 : 0);  // format
  put(&b, static_cast<uint64_t>(gray.cols), 2);
  put(&b, static_cast<uint64_t>(gray.rows), 2);
  b.push_back(0);  // stride delta
  put(&b, 0, 2);   // second size (unused)
  put(&b, 0, 2);
  for (int y = 0; y < gray.rows; ++y) {
    for (int x = 0; x < gray.cols; ++x) {
      const uint8_t g = gray.at<uint8_t>(y, x);
      b.push_back(g);
      if (rgb) {
        b.push_back(static_cast<uint8_t>(g * 3 / 4));
        b.push_back(static_cast<uint8_t>(255 - (255 - g) / 2));
      }
    }
  }
  write("detector", name, b);
}

std::array<SegmentList, kNumDirections> segmentsOf(const cv::Mat& gray) {
  FrontEndOptions o;
  o.binarize.statistics_mode = StatisticsMode::kCurrentFrame;
  FrontEnd fe(o);
  FrontEndFrame frame;
  fe.process(ImageView<const uint8_t>(gray.data, gray.cols, gray.rows, static_cast<std::ptrdiff_t>(gray.step)),
             PixelFormat::kMono8, &frame);
  return frame.segments;
}

// ---- stream: mode, width, height, words ----
void streamSeed(const std::string& name, uint8_t mode, int w, int h, const std::vector<uint16_t>& words) {
  std::vector<uint8_t> b;
  b.push_back(mode);
  put(&b, static_cast<uint64_t>(w), 2);
  put(&b, static_cast<uint64_t>(h), 2);
  for (uint16_t x : words) put(&b, x, 2);
  write("stream", name, b);
}

void streamSeeds() {
  const cv::Mat g = scene(96, 72, 1, 3);
  auto lists = segmentsOf(g);
  for (int f = 0; f < 2; ++f) {
    const SegmentRecordFormat format = f ? SegmentRecordFormat::kWithFeatures : SegmentRecordFormat::kBasic;
    const std::string tag = f ? "extended" : "basic";
    if (f) {
      // Extended records need one BlobFeatures per segment: the front end keeps them.
      for (SegmentList& l : lists)
        if (l.features.size() != l.segments.size()) l.features.assign(l.segments.size(), BlobFeatures());
    }
    std::vector<uint16_t> words;
    if (!encodeSegmentStream(lists, 1 << 20, &words, nullptr, format).ok()) continue;
    std::vector<uint16_t> with_idle = words;
    with_idle.insert(with_idle.end(), 5, kIdleWord);
    streamSeed("list_" + tag, 0, g.cols, g.rows, with_idle);
    std::vector<uint16_t> body(words.begin(), words.end() - kCheckWords);
    streamSeed("body_" + tag, 1 | (2 << 2), g.cols, g.rows, body);
    streamSeed("frame_" + tag, 2 | (1 << 5), g.cols, g.rows, body);
    std::array<SegmentList, kNumDirections> empty;
    if (encodeSegmentStream(empty, 1 << 20, &words, nullptr, format).ok())
      streamSeed("empty_" + tag, 0, 16, 16, words);
  }
  // Pixel words of a real frame (mode 3): the encoder's frame N with frame N-1's list.
  FrontEndOptions o;
  o.binarize.statistics_mode = StatisticsMode::kCurrentFrame;
  FrontEnd fe(o);
  FrontEndFrame frame;
  const cv::Mat small = scene(40, 30, 1, 5);
  fe.process(ImageView<const uint8_t>(small.data, small.cols, small.rows, static_cast<std::ptrdiff_t>(small.step)),
             PixelFormat::kMono8, &frame);
  std::vector<uint64_t> pixels;
  if (encodeFrame(frame, frame.segments, &pixels).ok()) {
    std::vector<uint16_t> words;
    for (uint64_t p : pixels)
      for (int i = 0; i < 4; ++i) words.push_back(static_cast<uint16_t>(p >> (16 * i)));
    streamSeed("pixels_basic", 3, small.cols, small.rows, words);
  }
}

// ---- frame_source: an emulated device's file as patches of the template page + the ring ----
void frameSourceSeed(const std::string& name, int w, int h, int buffers, int frames, bool features, int stride_pad,
                     uint8_t mode) {
  const std::string path = g_out + "/.device";
  EmulatedDeviceOptions opt;
  opt.stride_words = stride_pad ? w + stride_pad : 0;
  opt.record_format = features ? SegmentRecordFormat::kWithFeatures : SegmentRecordFormat::kBasic;
  std::unique_ptr<EmulatedDevice> dev;
  if (!EmulatedDevice::create(path, w, h, buffers, &dev, opt).ok()) return;
  for (int i = 0; i < frames; ++i) {
    const cv::Mat g = scene(w, h, 1, 10 + i);
    dev->writeFrame(ImageView<const uint8_t>(g.data, g.cols, g.rows, static_cast<std::ptrdiff_t>(g.step)));
  }
  std::ifstream in(path, std::ios::binary);
  std::vector<uint8_t> file((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  dev.reset();
  std::remove(path.c_str());
  const std::size_t ring_offset = emulatedRingOffset();
  if (file.size() <= ring_offset) return;
  const std::size_t ring_bytes = file.size() - ring_offset;
  // The registers the template page does not already hold.
  std::vector<std::pair<uint32_t, uint32_t>> patches;
  for (uint32_t off :
       {kRegWidth, kRegHeight, kRegStrideBytes, kRegNumBuffers, kRegBufferBytes, kRegFrameCounter, kRegLastIndex,
        kRegConfigApplied, regSegmentCount(0), regSegmentCount(1), regSegmentCount(2), regSegmentCount(3)}) {
    uint32_t v = 0;
    std::memcpy(&v, file.data() + off, 4);
    patches.emplace_back(off, v);
  }
  for (int i = 0; i < buffers && patches.size() < 31; ++i) {
    uint32_t v = 0;
    std::memcpy(&v, file.data() + regBufferFrame(i), 4);
    patches.emplace_back(regBufferFrame(i), v);
  }
  std::vector<uint8_t> b;
  b.push_back(mode);
  put(&b, ring_bytes, 4);
  b.push_back(static_cast<uint8_t>(patches.size()));
  for (const auto& p : patches) {
    put(&b, p.first, 2);
    put(&b, p.second, 4);
  }
  b.push_back(0);  // no later patches
  b.insert(b.end(), file.begin() + static_cast<std::ptrdiff_t>(ring_offset), file.end());
  write("frame_source", name, b);
}

void frameSourceSeeds() {
  frameSourceSeed("emulated_48x32_features", 48, 32, 2, 3, true, 0, 0);
  frameSourceSeed("emulated_48x32_basic_padded", 48, 32, 3, 2, false, 4, 0);
  frameSourceSeed("emulated_64x48_devmem", 64, 48, 2, 2, true, 0, 8);
  // The template page alone, a torn frame: the later patch clears BUFFER_FRAME[0].
  std::vector<uint8_t> b;
  b.push_back(0);
  put(&b, 2048, 4);
  b.push_back(0);
  b.push_back(1);
  put(&b, regBufferFrame(0), 2);
  put(&b, 0, 4);
  write("frame_source", "template_overwritten", b);
  // The UIO sysfs attributes.
  std::vector<uint8_t> u;
  u.push_back(16);
  put(&u, 0, 4);
  u.push_back(0);
  u.push_back(0);
  const std::string text = "0x43c00000\n0x00010000\n0x0\n";
  u.insert(u.end(), text.begin(), text.end());
  write("frame_source", "uio_sysfs", u);
}

void tagMapSeeds() {
  const std::vector<std::pair<std::string, std::string>> maps = {
      {"apriltag_ros",
       "standalone_tags:\n  [\n    {id: 3, size: 0.16, name: 'tag_3'},\n    {id: 4, size: 0.16}\n  ]\n"
       "tag_bundles:\n  [\n    {\n      name: 'board',\n      layout:\n        [\n"
       "          {id: 0, size: 0.1, x: 0.0, y: 0.0, z: 0.0, qw: 1.0, qx: 0.0, qy: 0.0, qz: 0.0},\n"
       "          {id: 1, size: 0.1, x: 0.2, y: 0.0, z: 0.0, qw: 0.7071, qx: 0.0, qy: 0.0, qz: 0.7071}\n"
       "        ]\n    }\n  ]\n"},
      {"native",
       "frame_id: map\n"
       "tags:\n  - {id: 3, size: 0.16, name: 'door', pose: {x: 1, y: 2, z: 0.5, qw: 1, qx: 0, qy: 0, qz: 0}}\n"
       "bundles:\n  - name: board\n    pose: {x: 0, y: 0, z: 1, qw: 0.7071068, qx: 0.7071068, qy: 0, qz: 0}\n"
       "    layout:\n      - {id: 10, size: 0.08, pose: {x: 0, y: 0, z: 0, qw: 1, qx: 0, qy: 0, qz: 0}}\n"
       "      - {id: 11, size: 0.08, pose: {x: 0.1, y: 0, z: 0, qw: 1, qx: 0, qy: 0, qz: 0}}\n"},
      {"mixed",
       "standalone_tags: [{id: 10, size: 0.08}]\n"
       "tags: [{id: 20, size: 0.2, pose: {x: 0, y: 0, z: 0, qw: 0, qx: 0, qy: 0, qz: 1}}]\n"},
      {"broken_size", "standalone_tags: [{id: 1, sise: 0.1}]\n"},
  };
  for (const auto& m : maps) {
    std::vector<uint8_t> b(1, 1);  // also through a file
    b.insert(b.end(), m.second.begin(), m.second.end());
    write("tag_map", m.first, b);
  }
}

void imageSeeds() {
  const cv::Mat g = scene(64, 48, 1, 21);
  cv::Mat bgr, bgra, g16;
  cv::cvtColor(g, bgr, cv::COLOR_GRAY2BGR);
  cv::cvtColor(g, bgra, cv::COLOR_GRAY2BGRA);
  g.convertTo(g16, CV_16U, 257.0);
  const std::vector<std::pair<std::string, std::pair<std::string, cv::Mat>>> images = {
      {"gray.png", {".png", g}},   {"bgr.png", {".png", bgr}},  {"bgra.png", {".png", bgra}},
      {"gray16.png", {".png", g16}}, {"gray.pgm", {".pgm", g}},   {"bgr.jpg", {".jpg", bgr}},
      {"gray.bmp", {".bmp", g}},   {"gray.tif", {".tiff", g}},  {"bgr.ppm", {".ppm", bgr}},
  };
  for (const auto& im : images) {
    std::vector<uint8_t> b;
    if (cv::imencode(im.second.first, im.second.second, b)) write("image_load", im.first, b);
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: make_seeds OUT_DIR\n");
    return 2;
  }
  g_out = argv[1];
  // Frames: a tiny one, mono and RGB, one with a camera (pose), one busier.
  detectorSeed("tiny_12x10", scene(12, 10, 0, 1), false, false);
  detectorSeed("tag_64x48", scene(64, 48, 1, 2), false, false);
  detectorSeed("tag_64x48_rgb", scene(64, 48, 1, 3), true, false);
  detectorSeed("tag_96x72_camera", scene(96, 72, 1, 4), false, true);
  detectorSeed("tags_160x120", scene(160, 120, 3, 5), false, false);
  detectorSeed("tags_320x240", scene(320, 240, 4, 6), false, true);
  streamSeeds();
  frameSourceSeeds();
  tagMapSeeds();
  imageSeeds();
  return 0;
}
