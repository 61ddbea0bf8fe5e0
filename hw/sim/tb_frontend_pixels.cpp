// Verilator testbench of stages 1-4 (hw/rtl/frontend_pixels.v) against the C++ golden model
// (ravven_tag::FrontEnd, hardware statistics mode: previous frame).
//
// For every option set and every frame sequence: the DUT is reset, the frames go through the
// AXI4-Stream input with random tvalid gaps while the output sees random tready back-pressure, and
// every output word (gray and the four Kirsch bytes of the Table 7.1 word), the four binary plane
// codes, theta and the gradient magnitude are compared with the model's planes, pixel by pixel.
//
// Usage: tb_frontend_pixels [--full] [--seed N] [--junit FILE] [--images FILES...]
//                           [--sequence DIR]... [--sequence-sets 0,7]
//   default: the CI slice (small and medium frames); --full adds the largest sizes. --images: each
//   image twice (a sequence of two) under option sets 0, 1 and 8 (the threshold cap); --sequence: the PGM frames of DIR in
//   name order as one sequence (the flight bag's slice) under the listed option sets. --only-set N:
//   that option set alone.
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "Vfrontend_pixels.h"
#include "verilated.h"

#include "ravven_tag/front_end.h"
#include "ravven_tag/preprocess.h"

#ifdef RVT_WITH_OPENCV
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#endif

using namespace ravven_tag;

namespace {

struct Frame {
  std::string name;
  int w = 0, h = 0;
  bool rgb = false;
  std::vector<uint8_t> data;  // w * h (mono) or 3 * w * h (rgb8: R, G, B)
};

struct OptionSet {
  std::string name;
  bool rgb;
  FrontEndOptions o;
};

// ---------------------------------------------------------------- frames
uint8_t clamp8(int v) { return static_cast<uint8_t>(v < 0 ? 0 : (v > 255 ? 255 : v)); }

// A tag-like scene: a background gradient, dark squares with a white margin and a random
// bit pattern inside, a soft shadow band, blur by a 3-tap box and sensor noise.
std::vector<uint8_t> sceneGray(int w, int h, std::mt19937& rng) {
  std::vector<int> img(static_cast<std::size_t>(w) * h);
  std::uniform_int_distribution<int> bg(60, 200);
  const int b0 = bg(rng), b1 = bg(rng);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) img[y * w + x] = b0 + (b1 - b0) * (x + y) / (w + h);
  const int tags = 1 + static_cast<int>(rng() % 12);
  for (int t = 0; t < tags; ++t) {
    const int side = 8 + static_cast<int>(rng() % std::max(8, std::min(w, h) / 3));
    const int cell = std::max(1, side / 8);
    const int x0 = static_cast<int>(rng() % std::max(1, w)) - side / 4;
    const int y0 = static_cast<int>(rng() % std::max(1, h)) - side / 4;
    const int white = 180 + static_cast<int>(rng() % 70), black = 10 + static_cast<int>(rng() % 50);
    const uint64_t bits = (static_cast<uint64_t>(rng()) << 32) | rng();
    for (int y = y0 - cell; y < y0 + side + cell; ++y)
      for (int x = x0 - cell; x < x0 + side + cell; ++x) {
        if (x < 0 || y < 0 || x >= w || y >= h) continue;
        int v = white;
        if (x >= x0 && y >= y0 && x < x0 + side && y < y0 + side) {
          const int cx = (x - x0) / cell, cy = (y - y0) / cell;
          v = black;
          if (cx >= 2 && cy >= 2 && cx < 6 && cy < 6 && ((bits >> ((cy - 2) * 4 + (cx - 2))) & 1)) v = white;
        }
        img[y * w + x] = v;
      }
  }
  // shadow band
  if (rng() % 2) {
    const int sx = static_cast<int>(rng() % w), sw = w / 3 + 1;
    for (int y = 0; y < h; ++y)
      for (int x = sx; x < std::min(w, sx + sw); ++x) img[y * w + x] = img[y * w + x] * 45 / 100;
  }
  std::vector<int> tmp(img.size());
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int l = img[y * w + std::max(0, x - 1)], r = img[y * w + std::min(w - 1, x + 1)];
      tmp[y * w + x] = (l + 2 * img[y * w + x] + r) / 4;
    }
  std::normal_distribution<double> noise(0.0, 2.5);
  std::vector<uint8_t> out(img.size());
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int u = tmp[std::max(0, y - 1) * w + x], d = tmp[std::min(h - 1, y + 1) * w + x];
      out[y * w + x] = clamp8((u + 2 * tmp[y * w + x] + d) / 4 + static_cast<int>(noise(rng)));
    }
  return out;
}

Frame makeFrame(const std::string& kind, int w, int h, bool rgb, std::mt19937& rng) {
  Frame f;
  f.name = kind + " " + std::to_string(w) + "x" + std::to_string(h) + (rgb ? " rgb" : "");
  f.w = w;
  f.h = h;
  f.rgb = rgb;
  const std::size_t n = static_cast<std::size_t>(w) * h;
  std::vector<uint8_t> g(n);
  if (kind == "black") std::fill(g.begin(), g.end(), 0);
  else if (kind == "white") std::fill(g.begin(), g.end(), 255);
  else if (kind == "noise") for (auto& v : g) v = static_cast<uint8_t>(rng());
  else if (kind == "checker1") for (std::size_t i = 0; i < n; ++i) g[i] = (((i % w) + (i / w)) & 1) ? 255 : 0;
  else if (kind == "checker2") for (std::size_t i = 0; i < n; ++i) g[i] = ((((i % w) >> 1) + ((i / w) >> 1)) & 1) ? 230 : 20;
  else g = sceneGray(w, h, rng);
  if (!rgb) {
    f.data = g;
  } else {
    f.data.resize(3 * n);
    std::uniform_int_distribution<int> tint(-40, 40);
    const int tr = tint(rng), tg = tint(rng), tb = tint(rng);
    for (std::size_t i = 0; i < n; ++i) {
      const int jitter = kind == "noise" ? static_cast<int>(rng() % 64) - 32 : 0;
      f.data[3 * i] = clamp8(g[i] + tr + jitter);
      f.data[3 * i + 1] = clamp8(g[i] + tg);
      f.data[3 * i + 2] = clamp8(g[i] + tb - jitter);
    }
  }
  return f;
}

// ---------------------------------------------------------------- DUT driver
struct Dut {
  std::unique_ptr<VerilatedContext> ctx;
  std::unique_ptr<Vfrontend_pixels> top;
  uint64_t cycles = 0;
  Dut() : ctx(new VerilatedContext), top(new Vfrontend_pixels(ctx.get())) {}
  void tick() {
    top->clk = 1;
    top->eval();
    top->clk = 0;
    top->eval();
    ++cycles;
  }
  void reset() {
    top->rst = 1;
    top->s_axis_tvalid = 0;
    top->m_axis_tready = 0;
    for (int i = 0; i < 4; ++i) tick();
    top->rst = 0;
    tick();
  }
  void configure(const OptionSet& s, int w, int h, bool rgb) {
    top->cfg_width_m1 = w - 1;
    top->cfg_height_m1 = h - 1;
    top->cfg_rgb = rgb;  // the frame's own format (a mono sequence under an RGB option set stays mono)
    top->cfg_bt601 = s.o.preprocess.gray_mode == GrayMode::kBt601;
    top->cfg_k_lo = s.o.binarize.k_lo_q8;
    top->cfg_k_hi = s.o.binarize.k_hi_q8;
    top->cfg_t_mag = static_cast<uint32_t>(s.o.binarize.t_mag_q13);
    top->cfg_split = s.o.binarize.split_polarity;
    top->cfg_gate = static_cast<uint32_t>(s.o.binarize.orientation_gate_q13);
    top->cfg_shadow_floor = s.o.binarize.shadow_floor_q8;
    top->cfg_contrast_floor = s.o.binarize.contrast_floor_q8;
    top->cfg_symmetric = s.o.kirsch.symmetric;
    top->cfg_cap = s.o.binarize.threshold_cap_q8;
    top->seg_field = 0xFFFF;
    top->enable = 1;
    top->stats_reset = 0;
  }
};

struct Out {
  uint64_t word;
  uint8_t codes;
  int16_t theta;
  int16_t mag;
  bool user, last;
};

// Feeds one frame, collects its W x H output words. p_in / p_out: probability per clock that
// the source offers a pixel / the sink is ready (1.0: no gaps).
bool runFrame(Dut& dut, const Frame& f, double p_in, double p_out, std::mt19937& rng, std::vector<Out>* out) {
  const std::size_t n = static_cast<std::size_t>(f.w) * f.h;
  out->clear();
  out->reserve(n);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::size_t next = 0;
  bool offering = false;
  uint64_t idle = 0;
  while (out->size() < n) {
    Vfrontend_pixels* t = dut.top.get();
    if (!offering && next < n && u(rng) < p_in) offering = true;
    t->s_axis_tvalid = offering;
    if (offering) {
      uint32_t v = 0;
      if (f.rgb) v = f.data[3 * next] | (f.data[3 * next + 1] << 8) | (f.data[3 * next + 2] << 16);
      else v = f.data[next];
      t->s_axis_tdata = v;
      t->s_axis_tuser = next == 0;
      t->s_axis_tlast = (next % f.w) == static_cast<std::size_t>(f.w - 1);
    }
    t->m_axis_tready = u(rng) < p_out;
    t->eval();
    const bool in_xfer = offering && t->s_axis_tready;
    if (t->m_axis_tvalid && t->m_axis_tready) {
      Out o;
      o.word = t->m_axis_tdata;
      o.codes = t->m_axis_codes;
      o.theta = static_cast<int16_t>(t->m_axis_theta);
      o.mag = static_cast<int16_t>(t->m_axis_mag);
      o.user = t->m_axis_tuser;
      o.last = t->m_axis_tlast;
      out->push_back(o);
      idle = 0;
    } else if (++idle > 200000) {
      std::printf("  TIMEOUT on %s after %zu of %zu words\n", f.name.c_str(), out->size(), n);
      return false;
    }
    dut.tick();
    if (in_xfer) {
      ++next;
      offering = false;
    }
  }

  return true;
}

long long g_set_pixels = 0;  // set plane pixels seen (all planes), to show the codes are exercised

int compareFrame(const Frame& f, const FrontEndFrame& m, const std::vector<Out>& out) {
  for (const Out& o : out)
    for (int d = 0; d < 4; ++d) g_set_pixels += ((o.codes >> (2 * d)) & 3) != 0;
  int bad = 0;
  if (std::getenv("RVT_DUMP")) {
    for (int y = 0; y < f.h; ++y) {
      for (int x = 0; x < std::min(f.w, 12); ++x) std::printf(" %02x/%02x", static_cast<unsigned>(out[y * f.w + x].word >> 56), m.gray.at(x, y));
      std::printf("   ");
      for (int x = 0; x < std::min(f.w, 10); ++x) std::printf(" %d/%d", out[y * f.w + x].mag, m.magnitude_q13.at(x, y));
      std::printf("\n");
    }
    std::exit(0);
  }
  for (int y = 0; y < f.h; ++y)
    for (int x = 0; x < f.w; ++x) {
      const Out& o = out[static_cast<std::size_t>(y) * f.w + x];
      uint64_t word = uint64_t{m.gray.at(x, y)} << 56;
      for (int d = 0; d < 4; ++d) word |= uint64_t{static_cast<uint8_t>(std::min(255, m.kirsch[d].at(x, y) >> 4))} << (48 - 8 * d);
      word |= uint64_t{0xFFFF} << 8;
      uint8_t codes = 0;
      for (int d = 0; d < 4; ++d) codes |= static_cast<uint8_t>(m.binary[d].at(x, y) << (2 * d));
      const bool ok = o.word == word && o.codes == codes && o.theta == m.theta_q13.at(x, y) &&
                      o.mag == m.magnitude_q13.at(x, y) && o.user == (x == 0 && y == 0) && o.last == (x == f.w - 1);
      if (!ok) {
        if (bad < 8)
          std::printf("  MISMATCH %s (%d,%d): word %016llx/%016llx codes %02x/%02x theta %d/%d mag %d/%d user %d last %d\n",
                      f.name.c_str(), x, y, static_cast<unsigned long long>(o.word), static_cast<unsigned long long>(word),
                      o.codes, codes, o.theta, m.theta_q13.at(x, y), o.mag, m.magnitude_q13.at(x, y), o.user, o.last);
        ++bad;
      }
    }
  return bad;
}

std::vector<OptionSet> optionSets() {
  std::vector<OptionSet> v;
  auto base = []() {
    FrontEndOptions o;
    o.binarize.statistics_mode = StatisticsMode::kPreviousFrame;
    o.keep_kirsch = true;
    return o;
  };
  { OptionSet s{"defaults", false, base()}; v.push_back(s); }
  { OptionSet s{"rgb bt601 symmetric", true, base()}; s.o.preprocess.gray_mode = GrayMode::kBt601; s.o.kirsch.symmetric = true; v.push_back(s); }
  { OptionSet s{"rgb shift-add, thesis planes (no split, no gate)", true, base()}; s.o.binarize.split_polarity = false; s.o.binarize.orientation_gate_q13 = 0; v.push_back(s); }
  { OptionSet s{"gate pi/2, compensation off", false, base()}; s.o.binarize.orientation_gate_q13 = 12868; s.o.binarize.shadow_floor_q8 = 256; s.o.binarize.contrast_floor_q8 = 256; v.push_back(s); }
  { OptionSet s{"k 0/0, t_mag 0", false, base()}; s.o.binarize.k_lo_q8 = 0; s.o.binarize.k_hi_q8 = 0; s.o.binarize.t_mag_q13 = 0; v.push_back(s); }
  { OptionSet s{"k max, t_mag max", false, base()}; s.o.binarize.k_lo_q8 = 65535; s.o.binarize.k_hi_q8 = 65535; s.o.binarize.t_mag_q13 = 32767; v.push_back(s); }
  { OptionSet s{"floors 1, gate 1000, t_mag 2000, gate-only", false, base()}; s.o.binarize.shadow_floor_q8 = 1; s.o.binarize.contrast_floor_q8 = 1; s.o.binarize.orientation_gate_q13 = 1000; s.o.binarize.t_mag_q13 = 2000; s.o.binarize.split_polarity = false; v.push_back(s); }
  { OptionSet s{"symmetric, k 1.0/2.0, gate 6000, split", false, base()}; s.o.kirsch.symmetric = true; s.o.binarize.k_lo_q8 = 256; s.o.binarize.k_hi_q8 = 512; s.o.binarize.orientation_gate_q13 = 6000; v.push_back(s); }
  { OptionSet s{"threshold cap 0.24 (q8 61)", false, base()}; s.o.binarize.threshold_cap_q8 = 61; v.push_back(s); }
  return v;
}

}  // namespace

int main(int argc, char** argv) {
  bool full = false;
  uint32_t seed = 1;
  std::string junit;
  int only_set = -1;
  std::vector<std::string> images;
  std::vector<std::string> sequences;  // directories of PGM frames, each one sequence in name order
  std::vector<int> sequence_sets = {0};
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--full")) full = true;
    else if (!std::strcmp(argv[i], "--junit") && i + 1 < argc) junit = argv[++i];
    else if (!std::strcmp(argv[i], "--only-set") && i + 1 < argc) only_set = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--seed") && i + 1 < argc) seed = static_cast<uint32_t>(std::atoi(argv[++i]));
    else if (!std::strcmp(argv[i], "--sequence") && i + 1 < argc) sequences.push_back(argv[++i]);
    else if (!std::strcmp(argv[i], "--sequence-sets") && i + 1 < argc) {
      sequence_sets.clear();
      for (const char* p = argv[++i]; *p;) { sequence_sets.push_back(std::atoi(p)); while (*p && *p != ',') ++p; if (*p) ++p; }
    }
    else if (!std::strcmp(argv[i], "--images")) { while (i + 1 < argc && argv[i + 1][0] != '-') images.push_back(argv[++i]); }
  }
  std::mt19937 rng(seed);
  struct Seq { std::vector<Frame> frames; double p_in, p_out; };
  const std::vector<OptionSet> sets = optionSets();
  int frames_total = 0, frames_bad = 0;
  std::string cases;
  long long words = 0;
  Dut dut;
  for (std::size_t si = 0; si < sets.size(); ++si) {
    if (only_set >= 0 && static_cast<int>(si) != only_set) continue;
    const OptionSet& s = sets[si];
    std::vector<Seq> seqs;
    // sizes: the CI slice, then (full) the extremes
    std::vector<std::pair<int, int>> sizes = {{8, 8}, {37, 23}, {160, 120}};
    if (std::getenv("RVT_W")) sizes = {{std::atoi(std::getenv("RVT_W")), std::atoi(std::getenv("RVT_H"))}};
    if (full) { sizes.push_back({752, 480}); sizes.push_back({2048, 8}); sizes.push_back({8, 2048}); }
    for (std::size_t k = 0; k < sizes.size(); ++k) {
      Seq q;
      const int w = sizes[k].first, h = sizes[k].second;
      q.frames.push_back(makeFrame("scene", w, h, s.rgb, rng));
      q.frames.push_back(makeFrame("scene", w, h, s.rgb, rng));
      const char* adv[] = {"black", "white", "noise", "checker1", "checker2"};
      q.frames.push_back(makeFrame(adv[(si + k) % 5], w, h, s.rgb, rng));
      q.frames.push_back(makeFrame("scene", w, h, s.rgb, rng));
      const double gaps[][2] = {{1.0, 1.0}, {0.6, 0.7}, {0.9, 0.3}, {0.3, 0.95}};
      q.p_in = gaps[(si + k) % 4][0];
      q.p_out = gaps[(si + k) % 4][1];
      seqs.push_back(q);
    }
    if (full && si == 0) {
      Seq q;
      q.frames.push_back(makeFrame("scene", 2048, 2048, false, rng));
      q.frames.push_back(makeFrame("checker1", 2048, 2048, false, rng));
      q.p_in = 0.9; q.p_out = 0.9;
      seqs.push_back(q);
    }
#ifdef RVT_WITH_OPENCV
    if (!images.empty() && (si == 0 || si == 1 || s.o.binarize.threshold_cap_q8 != 0)) {
      for (const std::string& path : images) {
        cv::Mat m = cv::imread(path, cv::IMREAD_COLOR);
        if (m.empty()) continue;
        if (m.cols > 2048 || m.rows > 2048) continue;
        Seq q;
        Frame f;
        f.name = path;
        f.w = m.cols; f.h = m.rows; f.rgb = s.rgb;
        cv::Mat rgbm, g;
        cv::cvtColor(m, rgbm, cv::COLOR_BGR2RGB);
        cv::cvtColor(m, g, cv::COLOR_BGR2GRAY);
        if (s.rgb) f.data.assign(rgbm.data, rgbm.data + 3 * m.total());
        else f.data.assign(g.data, g.data + m.total());
        q.frames.push_back(f);
        q.frames.push_back(f);
        q.p_in = 0.8; q.p_out = 0.8;
        seqs.push_back(q);
      }
    }
    if (std::find(sequence_sets.begin(), sequence_sets.end(), static_cast<int>(si)) != sequence_sets.end()) {
      for (const std::string& dir : sequences) {
        std::vector<cv::String> files;
        cv::glob(dir + "/*.pgm", files, false);
        std::sort(files.begin(), files.end());
        Seq q;
        for (const cv::String& path : files) {
          cv::Mat m = cv::imread(path, cv::IMREAD_GRAYSCALE);
          if (m.empty() || m.cols > 2048 || m.rows > 2048) continue;
          Frame f;
          f.name = path;
          f.w = m.cols; f.h = m.rows; f.rgb = false;
          f.data.assign(m.data, m.data + m.total());
          q.frames.push_back(f);
        }
        q.p_in = 0.85; q.p_out = 0.75;
        if (!q.frames.empty()) seqs.push_back(q);
      }
    }
#endif
    int set_bad = 0, set_frames = 0, cap_bound = 0;
    g_set_pixels = 0;
    // With a threshold cap: the model without it beside, to count the frames the cap changed.
    FrontEndOptions uncapped_o = s.o;
    uncapped_o.binarize.threshold_cap_q8 = 0;
    const bool capped = s.o.binarize.threshold_cap_q8 != 0;
    for (const Seq& q : seqs) {
      dut.reset();
      FrontEnd model(s.o), uncapped(uncapped_o);
      FrontEndFrame mf, uf;
      for (const Frame& f : q.frames) {
        const PixelFormat fmt = f.rgb ? PixelFormat::kRgb8 : PixelFormat::kMono8;
        ImageView<const uint8_t> in(f.data.data(), f.w, f.h, f.rgb ? 3 * f.w : f.w);
        const Status st = model.process(in, fmt, &mf);
        if (!st.ok()) { std::printf("model error %s\n", st.toString().c_str()); return 2; }
        if (capped && uncapped.process(in, fmt, &uf).ok()) {
          bool differs = false;
          for (int d = 0; d < 4 && !differs; ++d) {
            for (int y = 0; y < f.h && !differs; ++y)
              for (int x = 0; x < f.w && !differs; ++x) differs = mf.binary[d].at(x, y) != uf.binary[d].at(x, y);
          }
          if (differs) ++cap_bound;
        }
        dut.configure(s, f.w, f.h, f.rgb);
        std::vector<Out> out;
        const bool done = runFrame(dut, f, q.p_in, q.p_out, rng, &out);
        const int bad = done ? compareFrame(f, mf, out) : -1;
        ++set_frames;
        words += static_cast<long long>(f.w) * f.h;
        if (bad != 0) ++set_bad;
      }
    }
    std::printf("option set %zu (%s): %d frames, %d with differences (%lld set plane pixels)\n", si, s.name.c_str(),
                set_frames, set_bad, g_set_pixels);
    if (capped) std::printf("  the cap changed the model's planes on %d of these frames\n", cap_bound);
    std::fflush(stdout);
    cases += "  <testcase classname=\"rtl.frontend_pixels\" name=\"option_set_" + std::to_string(si) + "\">";
    if (set_bad) cases += "<failure message=\"" + std::to_string(set_bad) + " frames differ\"/>";
    cases += "</testcase>\n";
    frames_total += set_frames;
    frames_bad += set_bad;
  }
  std::printf("tb_frontend_pixels: %d frames x words compared (%lld words, %llu clocks), %d frames differ: %s\n",
              frames_total, words, static_cast<unsigned long long>(dut.cycles), frames_bad, frames_bad ? "FAIL" : "PASS");
  if (!junit.empty()) {
    FILE* j = std::fopen(junit.c_str(), "w");
    if (j) {
      std::fprintf(j, "<?xml version=\"1.0\"?>\n<testsuite name=\"rtl\" tests=\"%zu\">\n%s</testsuite>\n", sets.size(),
                   cases.c_str());
      std::fclose(j);
    }
  }
  return frames_bad ? 1 : 0;
}
