// Verilator testbench of stage 5 (hw/rtl/segmenter.v) against the C++ golden model
// (ravven_tag::Segmenter, src/segmenter.cpp).
//
// Planes: the four binary planes and theta of real frames through the C++ front end (the PGM
// frames of --sequence directories and --images photos, default options), and adversarial planes
// written directly (empty, full, one-pixel and two-pixel checkerboards, noise of the values 0..2,
// combs and nested U shapes whose merges make long chains, stripes, a spiral, the smallest and
// largest sizes). Each plane goes in with random px_valid gaps while the blob output sees random
// back-pressure, under several segmenter option sets (min_pixels 0, 1, 2, 5, 40, 70000, 2^31 - 1;
// segment capacity 4096 (the default), 2048, 65535, 100, 7, 0); every blob's eight feature points, thetas and pixel count, their order, the
// segment count and the overflow count must equal the model's.
//
// Usage: tb_segmenter [--full] [--seed N] [--junit FILE] [--sequence DIR]... [--images FILES...]
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "Vsegmenter.h"
#include "verilated.h"

#include "ravven_tag/front_end.h"
#include "ravven_tag/segmenter.h"
#include "tb_blob.h"

#ifdef RVT_WITH_OPENCV
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#endif

using namespace ravven_tag;

namespace {

struct Plane {
  std::string name;
  int w = 0, h = 0;
  std::vector<uint8_t> bw;
  std::vector<int16_t> theta;
};

struct Dut {
  std::unique_ptr<VerilatedContext> ctx;
  std::unique_ptr<Vsegmenter> top;
  uint64_t cycles = 0;
  Dut() : ctx(new VerilatedContext), top(new Vsegmenter(ctx.get())) {}
  void tick() {
    top->clk = 0;
    top->eval();
    top->clk = 1;
    top->eval();
    ++cycles;
  }
  void reset() {
    top->rst = 1;
    top->frame_start = 0;
    top->px_valid = 0;
    top->blob_ready = 0;
    for (int i = 0; i < 4; ++i) tick();
    top->rst = 0;
    tick();
  }
};

std::string str(const BlobFeatures& f) {
  char b[512];
  std::snprintf(b, sizeof b, "n %u minx (%d,%d,%d) maxx (%d,%d,%d) miny (%d,%d) maxy (%d,%d) sum (%d,%d)/(%d,%d) diff (%d,%d)/(%d,%d)",
                f.pixel_count, f.min_x.x, f.min_x.y, f.min_x.theta_q13, f.max_x.x, f.max_x.y, f.max_x.theta_q13,
                f.min_y.x, f.min_y.y, f.max_y.x, f.max_y.y, f.min_sum.x, f.min_sum.y, f.max_sum.x, f.max_sum.y,
                f.min_diff.x, f.min_diff.y, f.max_diff.x, f.max_diff.y);
  return b;
}

struct Result {
  std::vector<BlobFeatures> blobs;
  unsigned count = 0, overflow = 0;
  bool done = false;
  uint64_t clocks = 0;
  uint64_t stalls = 0;  // clocks a pixel was offered and not taken
  uint64_t tail = 0;    // clocks from the last pixel taken to the end of the list
  unsigned peak_open = 0, peak_fifo = 0;
};

Result runPlane(Dut& d, const Plane& p, const SegmenterOptions& o, double p_in, double p_out, std::mt19937& rng) {
  Result r;
  std::uniform_real_distribution<double> u(0.0, 1.0);
  auto* t = d.top.get();
  t->cfg_width_m1 = p.w - 1;
  t->cfg_height_m1 = p.h - 1;
  t->cfg_min_pixels = o.min_pixels;
  t->cfg_segment_capacity = o.segment_capacity;
  t->frame_start = 1;
  d.tick();
  t->frame_start = 0;
  const uint64_t start = d.cycles;
  const std::size_t n = static_cast<std::size_t>(p.w) * p.h;
  std::size_t i = 0;
  const uint64_t limit = 400 * n + 100000;
  while (d.cycles - start < limit) {
    t->px_valid = i < n && u(rng) < p_in;
    if (t->px_valid) {
      t->px_value = p.bw[i];
      t->px_theta = static_cast<uint16_t>(p.theta[i]);
    }
    t->blob_ready = u(rng) < p_out;
    t->eval();
    const bool took = t->px_valid && t->px_ready;
    if (t->px_valid && !t->px_ready && i > 0) ++r.stalls;
    if (took && i + 1 == n) r.tail = d.cycles;
    if (t->blob_valid && t->blob_ready) r.blobs.push_back(tbDecodeBlob(t->blob_features));
    const bool done = t->frame_done;
    if (done) {
      r.count = t->segment_count;
      r.overflow = t->segment_overflow;
      r.peak_open = t->peak_open;
      r.peak_fifo = t->peak_fifo;
    }
    d.tick();
    if (took) ++i;
    if (done) {
      r.done = i == n;
      break;
    }
  }
  t->px_valid = 0;
  r.clocks = d.cycles - start;
  r.tail = d.cycles - r.tail;
  return r;
}

// ---------------------------------------------------------------- adversarial planes
Plane make(const std::string& kind, int w, int h, std::mt19937& rng) {
  Plane p;
  p.name = kind + " " + std::to_string(w) + "x" + std::to_string(h);
  p.w = w;
  p.h = h;
  p.bw.assign(static_cast<std::size_t>(w) * h, 0);
  p.theta.resize(p.bw.size());
  for (auto& v : p.theta) v = static_cast<int16_t>(static_cast<int>(rng() % 51473) - 25736);
  auto at = [&](int x, int y) -> uint8_t& { return p.bw[static_cast<std::size_t>(y) * w + x]; };
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      uint8_t v = 0;
      if (kind == "full") v = 1;
      else if (kind == "full2") v = 2;
      else if (kind == "checker1") v = ((x + y) & 1) ? 1 : 0;
      else if (kind == "checker12") v = ((x + y) & 1) ? 1 : 2;
      else if (kind == "checker2") v = (((x >> 1) + (y >> 1)) & 1) ? 1 : 0;
      else if (kind == "noise") v = static_cast<uint8_t>(rng() % 3);
      else if (kind == "sparse") v = (rng() % 4) == 0 ? static_cast<uint8_t>(1 + rng() % 2) : 0;
      else if (kind == "vstripes") v = (x % 2 == 0) ? 1 : 0;
      else if (kind == "hstripes") v = (y % 3 == 0) ? 1 : 0;
      // comb: teeth going down, joined by a bar at the bottom: one merge per tooth in one row
      else if (kind == "comb") v = (x % 2 == 0 || y % 16 == 15) ? 1 : 0;
      // inverted comb: teeth joined at the top, separate below
      else if (kind == "comb_up") v = (x % 2 == 0 || y % 16 == 0) ? 1 : 0;
      // nested U shapes: merges that chain (each U joins the one outside it late)
      else if (kind == "nested_u") {
        const int c = w / 2, dx = std::abs(x - c), r = dx / 2;
        v = (dx % 2 == 0 && y >= r) || (y % 24 == 23 - std::min(23, r)) ? 1 : 0;
      } else if (kind == "staircase") v = ((x / 3 + y) % 5 < 2) ? 1 : 0;
      else if (kind == "spiral") {
        const int cx = w / 2, cy = h / 2;
        const int m = std::max(std::abs(x - cx), std::abs(y - cy));
        v = (m % 2 == 0) && !(y == cy + m && x > cx) ? 1 : 0;
      }
      at(x, y) = v;
    }
  // random blocks over noise: runs of many lengths
  if (kind == "blocks") {
    for (int b = 0; b < 40; ++b) {
      const int x0 = rng() % w, y0 = rng() % h, bw_ = 1 + rng() % std::max(1, w / 4), bh = 1 + rng() % std::max(1, h / 4);
      const uint8_t v = static_cast<uint8_t>(rng() % 3);
      for (int y = y0; y < std::min(h, y0 + bh); ++y)
        for (int x = x0; x < std::min(w, x0 + bw_); ++x) at(x, y) = v;
    }
  }
  return p;
}

void planesOfFrame(const std::string& name, const uint8_t* gray, int w, int h, FrontEnd& fe,
                   std::vector<Plane>* out) {
  FrontEndFrame mf;
  ImageView<const uint8_t> in(gray, w, h, w);
  const Status st = fe.process(in, PixelFormat::kMono8, &mf);
  if (!st.ok()) {
    std::printf("model error on %s: %s\n", name.c_str(), st.toString().c_str());
    std::exit(2);
  }
  for (int d = 0; d < kNumDirections; ++d) {
    Plane p;
    p.name = name + " dir " + std::to_string(d);
    p.w = w;
    p.h = h;
    p.bw.resize(static_cast<std::size_t>(w) * h);
    p.theta.resize(p.bw.size());
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        p.bw[static_cast<std::size_t>(y) * w + x] = mf.binary[d].at(x, y);
        p.theta[static_cast<std::size_t>(y) * w + x] = mf.theta_q13.at(x, y);
      }
    out->push_back(std::move(p));
  }
}

}  // namespace

int main(int argc, char** argv) {
  Verilated::commandArgs(argc, argv);
  bool full = false;
  unsigned seed = 24;
  std::string junit;
  std::vector<std::string> sequences, images;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--full")) full = true;
    else if (!std::strcmp(argv[i], "--seed") && i + 1 < argc) seed = static_cast<unsigned>(std::atoi(argv[++i]));
    else if (!std::strcmp(argv[i], "--junit") && i + 1 < argc) junit = argv[++i];
    else if (!std::strcmp(argv[i], "--sequence") && i + 1 < argc) sequences.push_back(argv[++i]);
    else if (!std::strcmp(argv[i], "--images")) {
      while (i + 1 < argc && argv[i + 1][0] != '-') images.push_back(argv[++i]);
    }
  }
  std::mt19937 rng(seed);

  // the planes: adversarial first, then real frames
  std::vector<Plane> planes;
  const char* kinds[] = {"empty", "full", "full2", "checker1", "checker12", "checker2", "noise", "sparse",
                         "vstripes", "hstripes", "comb", "comb_up", "nested_u", "staircase", "spiral", "blocks"};
  for (const char* k : kinds) {
    planes.push_back(make(k, 8, 8, rng));
    planes.push_back(make(k, 37, 23, rng));
    planes.push_back(make(k, 96, 64, rng));
  }
  planes.push_back(make("noise", 2048, 8, rng));
  planes.push_back(make("checker1", 2048, 8, rng));
  planes.push_back(make("vstripes", 2048, 8, rng));
  planes.push_back(make("noise", 8, 512, rng));
  if (full) {
    planes.push_back(make("noise", 752, 480, rng));
    planes.push_back(make("checker1", 752, 480, rng));
    planes.push_back(make("comb", 2048, 64, rng));
    planes.push_back(make("nested_u", 2048, 128, rng));
    planes.push_back(make("noise", 8, 2048, rng));
  }
  const std::size_t n_adversarial = planes.size();
#ifdef RVT_WITH_OPENCV
  {
    FrontEnd fe;  // default options, previous-frame statistics across each sequence
    for (const std::string& dir : sequences) {
      std::vector<cv::String> files;
      cv::glob(dir + "/*.pgm", files, false);
      std::sort(files.begin(), files.end());
      fe.reset();
      for (const auto& f : files) {
        cv::Mat m = cv::imread(f, cv::IMREAD_GRAYSCALE);
        if (m.empty() || !m.isContinuous()) continue;
        planesOfFrame(f.substr(f.find_last_of('/') + 1), m.data, m.cols, m.rows, fe, &planes);
      }
    }
    for (const std::string& f : images) {
      cv::Mat m = cv::imread(f, cv::IMREAD_GRAYSCALE);
      if (m.empty()) continue;
      if (m.cols > 2048 || m.rows > 2048) cv::resize(m, m, cv::Size(std::min(m.cols, 2048), std::min(m.rows, 2048)));
      m = m.clone();
      fe.reset();
      planesOfFrame(f.substr(f.find_last_of('/') + 1), m.data, m.cols, m.rows, fe, &planes);
    }
  }
#endif

  struct Opt { std::string name; SegmenterOptions o; };
  std::vector<Opt> opts;
  { Opt s{"default (min_pixels 5, capacity 4096)", {}}; opts.push_back(s); }
  { Opt s{"capacity 2048 (list layout 0's)", {}}; s.o.segment_capacity = 2048; opts.push_back(s); }
  { Opt s{"thesis (min_pixels 1)", {}}; s.o.min_pixels = 1; opts.push_back(s); }
  { Opt s{"min_pixels 0, capacity 7", {}}; s.o.min_pixels = 0; s.o.segment_capacity = 7; opts.push_back(s); }
  { Opt s{"min_pixels 40, capacity 0", {}}; s.o.min_pixels = 40; s.o.segment_capacity = 0; opts.push_back(s); }
  { Opt s{"min_pixels 2, capacity 100", {}}; s.o.min_pixels = 2; s.o.segment_capacity = 100; opts.push_back(s); }
  { Opt s{"min_pixels 70000, capacity 65535", {}}; s.o.min_pixels = 70000; s.o.segment_capacity = 65535; opts.push_back(s); }
  { Opt s{"min_pixels 2^31 - 1", {}}; s.o.min_pixels = 2147483647; opts.push_back(s); }

  Dut dut;
  dut.reset();
  Segmenter model;
  std::string cases;
  int bad_total = 0, runs = 0;
  uint64_t blobs_total = 0, pixels_total = 0, clocks_total = 0;
  double worst_cpp = 0;  // clocks per pixel, worst plane
  std::string worst_name;
  // real frames' planes at full input rate without back-pressure: clocks per pixel, stalls, and
  // the clocks from the last pixel to the end of the list
  double real_worst_cpp = 0;
  uint64_t real_stalls = 0, real_worst_tail = 0, real_runs = 0;
  unsigned real_peak_open = 0, real_peak_fifo = 0;  // over the real planes, any option set
  std::string real_peak_open_name;
  std::string real_worst_tail_name;
  for (std::size_t oi = 0; oi < opts.size(); ++oi) {
    int bad = 0, count = 0;
    for (std::size_t pi = 0; pi < planes.size(); ++pi) {
      const Plane& p = planes[pi];
      const bool real = pi >= n_adversarial;
      // the real frames' planes under every option set would take minutes: the default set takes
      // them all, the others every fifth (and all the adversarial planes)
      if (real && oi != 0 && (pi - n_adversarial) % 5 != 0) continue;
      // real frames under every option set; the adversarial planes too (they are small)
      SegmentList ref;
      ImageView<const uint8_t> bw(p.bw.data(), p.w, p.h, p.w);
      ImageView<const int16_t> th(p.theta.data(), p.w, p.h, p.w);
      const Status st = model.run(bw, th, Direction::kN, opts[oi].o, &ref);
      if (!st.ok()) {
        std::printf("model error on %s: %s\n", p.name.c_str(), st.toString().c_str());
        return 2;
      }
      // gap patterns: none, light, heavy input gaps, heavy back-pressure
      const double pins[4] = {1.0, 0.9, 0.3, 1.0}, pouts[4] = {1.0, 0.8, 1.0, 0.2};
      const int g = real && oi == 0 ? static_cast<int>(pi % 2 == 0 ? 0 : (pi / 2) % 4) : static_cast<int>((pi + oi) % 4);
      const Result r = runPlane(dut, p, opts[oi].o, pins[g], pouts[g], rng);
      ++count;
      ++runs;
      pixels_total += static_cast<uint64_t>(p.w) * p.h;
      clocks_total += r.clocks;
      blobs_total += r.blobs.size();
      if (real) {
        if (r.peak_open > real_peak_open) { real_peak_open = r.peak_open; real_peak_open_name = p.name; }
        real_peak_fifo = std::max(real_peak_fifo, r.peak_fifo);
      }
      if (g == 0 && real) {
        ++real_runs;
        real_stalls += r.stalls;
        real_worst_cpp = std::max(real_worst_cpp, static_cast<double>(r.clocks) / (static_cast<double>(p.w) * p.h));
        if (r.tail > real_worst_tail) { real_worst_tail = r.tail; real_worst_tail_name = p.name; }
      }
      if (g == 0) {
        const double cpp = static_cast<double>(r.clocks) / (static_cast<double>(p.w) * p.h);
        if (cpp > worst_cpp) { worst_cpp = cpp; worst_name = p.name; }
      }
      bool ok = r.done && r.blobs.size() == ref.features.size() && r.count == ref.features.size() &&
                r.overflow == ref.segment_overflow && ref.dropped_pixels == 0;
      std::size_t first_diff = 0;
      for (; ok && first_diff < r.blobs.size(); ++first_diff)
        if (!(r.blobs[first_diff] == ref.features[first_diff])) ok = false;
      if (!ok) {
        ++bad;
        if (bad <= 5) {
          std::printf("  MISMATCH %s [%s]: done %d, blobs %zu/%zu, count %u, overflow %u/%u, dropped %u\n",
                      p.name.c_str(), opts[oi].name.c_str(), r.done, r.blobs.size(), ref.features.size(), r.count,
                      r.overflow, ref.segment_overflow, ref.dropped_pixels);
          if (first_diff < r.blobs.size() && first_diff < ref.features.size()) {
            std::printf("    blob %zu rtl   %s\n", first_diff, str(r.blobs[first_diff]).c_str());
            std::printf("    blob %zu model %s\n", first_diff, str(ref.features[first_diff]).c_str());
          }
        }
      }
    }
    std::printf("option set %zu (%s): %d planes (%zu adversarial), %d with differences\n", oi, opts[oi].name.c_str(),
                count, std::min<std::size_t>(n_adversarial, count), bad);
    std::fflush(stdout);
    cases += "  <testcase classname=\"rtl.segmenter\" name=\"option_set_" + std::to_string(oi) + "\">";
    if (bad) cases += "<failure message=\"" + std::to_string(bad) + " planes differ\"/>";
    cases += "</testcase>\n";
    bad_total += bad;
  }
  std::printf("tb_segmenter: %d plane runs (%llu pixels, %llu blobs, %llu clocks), %d differ; worst without gaps "
              "%.2f clocks per pixel (%s): %s\n",
              runs, static_cast<unsigned long long>(pixels_total), static_cast<unsigned long long>(blobs_total),
              static_cast<unsigned long long>(clocks_total), bad_total, worst_cpp, worst_name.c_str(),
              bad_total ? "FAIL" : "PASS");
  if (real_runs)
    std::printf("tb_segmenter: real planes without gaps (%llu): worst %.3f clocks per pixel (frame start to list end), "
                "%llu input stalls in all, longest tail after the last pixel %llu clocks (%s)\n",
                static_cast<unsigned long long>(real_runs), real_worst_cpp, static_cast<unsigned long long>(real_stalls),
                static_cast<unsigned long long>(real_worst_tail), real_worst_tail_name.c_str());
  if (real_runs)
    std::printf("tb_segmenter: real planes: at most %u labels open at once (%s), at most %u runs waiting in the FIFO\n",
                real_peak_open, real_peak_open_name.c_str(), real_peak_fifo);
  if (!junit.empty()) {
    FILE* j = std::fopen(junit.c_str(), "w");
    if (j) {
      std::fprintf(j, "<?xml version=\"1.0\"?>\n<testsuite name=\"rtl\" tests=\"%zu\">\n%s</testsuite>\n", opts.size(),
                   cases.c_str());
      std::fclose(j);
    }
  }
  return bad_total ? 1 : 0;
}
