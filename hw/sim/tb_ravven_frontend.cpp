// Verilator testbench of the top (hw/rtl/ravven_frontend.v): the register page through AXI4-Lite
// as FpgaFrontend drives it (configure, CONFIG_COMMIT, enable, the publication protocol), with the
// frames' words compared with the golden model (FrontEnd, previous-frame statistics) under random
// input gaps and output back-pressure. Checks: ID / VERSION / CAPABILITIES / layout; options
// latched at the frame start only when CONFIG_COMMIT changed; a refused set (k_hi < k_lo, a gate
// above pi/2, current-frame statistics without the capability, a floor of 0) sets ERROR_FLAGS bit
// 2 and keeps the old options; ERROR_CLEAR; CONTROL reset (statistics forgotten); a disabled
// device publishes nothing; FRAME_COUNTER, LAST_INDEX, BUFFER_FRAME[i], the interrupt; the list
// layout registers. Stage 5 and the list writers: every frame's list of each direction, as the
// beats of m_axis_list (under random back-pressure) write it into its region of the frame's buffer,
// equals word for word encodeDirectionList of the model's FrontEndFrame::segments (MIN_PIXELS 5, 1
// and 40 among the sets) and decodes; each frame's lists are complete before the next frame's first
// word leaves, and the frame is published only after them.
// Built with -GWIDTH=... -GHEIGHT=... (hw/sim/Makefile).
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "Vravven_frontend.h"
#include "verilated.h"

#include "ravven_tag/fpga/register_map.h"
#include "ravven_tag/fpga/stream_format.h"
#include "ravven_tag/front_end.h"
#include "ravven_tag/segmenter.h"
#include "tb_blob.h"

using namespace ravven_tag;
using namespace ravven_tag::fpga;

#ifndef TB_WIDTH
#define TB_WIDTH 64
#endif
#ifndef TB_HEIGHT
#define TB_HEIGHT 48
#endif
#ifndef TB_BUFFERS
#define TB_BUFFERS 3
#endif
#ifndef TB_CAPACITY
#define TB_CAPACITY 4096  // SEGMENT_CAPACITY the top is built with (the C++ default)
#endif

namespace {

int g_fail = 0;
#define CHECK(cond, ...)                    \
  do {                                      \
    if (!(cond)) {                          \
      std::printf("  FAIL %s: ", #cond);    \
      std::printf(__VA_ARGS__);             \
      std::printf("\n");                    \
      ++g_fail;                             \
    }                                       \
  } while (0)

struct Tb {
  std::unique_ptr<VerilatedContext> ctx{new VerilatedContext};
  std::unique_ptr<Vravven_frontend> t{new Vravven_frontend(ctx.get())};
  std::mt19937 rng{7};
  int irqs = 0;
  uint64_t clocks = 0;
  // stage 5: the list words of each direction (layout 1) as m_axis_list writes them into the
  // region, one list per frame once its last beat (tlast) came, with the buffer (tid) and the
  // clock of that beat; the clock of each frame's first word. beat_errors: a beat outside its
  // region or with byte enables that are not the low 2, 4, 6 or 8 bytes.
  std::vector<uint16_t> seg_open[4];
  std::vector<std::vector<uint16_t>> seg_lists[4];
  std::vector<int> seg_buffer[4];
  std::vector<uint64_t> seg_done_clock[4];
  std::vector<uint64_t> first_word_clock;
  int beat_errors = 0;
  uint64_t last_frame_clocks = 0;  // frame(): from its first pixel offered to its last word taken
  double p_seg = 0.7;  // m_axis_list_tready
  std::uniform_real_distribution<double> useg{0, 1};
  void tick() {
    ++clocks;
    t->m_axis_list_tready = useg(rng) < p_seg;
    t->eval();
    if (t->m_axis_list_tvalid && t->m_axis_list_tready) {
      const int d = t->m_axis_list_tdest;
      const uint64_t base = uint64_t{TB_WIDTH} * 8 * TB_HEIGHT + uint64_t(d) * directionRegionBytes(TB_CAPACITY);
      const uint64_t off = t->m_axis_list_tuser;
      const unsigned keep = t->m_axis_list_tkeep;
      if (off < base || off + 8 > base + directionRegionBytes(TB_CAPACITY) || off % 8 != 0 ||
          !(keep == 0x03 || keep == 0x0F || keep == 0x3F || keep == 0xFF)) {
        ++beat_errors;
      } else {
        const std::size_t w0 = static_cast<std::size_t>((off - base) / 2);
        for (int q = 0; q < 4; ++q) {
          if (!((keep >> (2 * q)) & 1)) continue;
          if (seg_open[d].size() < w0 + q + 1) seg_open[d].resize(w0 + q + 1, 0xDEAD);
          seg_open[d][w0 + q] = static_cast<uint16_t>(t->m_axis_list_tdata >> (16 * q));
        }
      }
      if (t->m_axis_list_tlast) {
        seg_lists[d].push_back(std::move(seg_open[d]));
        seg_open[d].clear();
        seg_buffer[d].push_back(t->m_axis_list_tid);
        seg_done_clock[d].push_back(clocks);
      }
    }
    if (t->m_axis_tvalid && t->m_axis_tready && t->m_axis_tuser) first_word_clock.push_back(clocks);
    t->aclk = 1;
    t->eval();
    if (t->irq) ++irqs;
    t->aclk = 0;
    t->eval();
  }
  void reset() {
    t->aresetn = 0;
    t->s_axis_video_tvalid = 0;
    t->m_axis_tready = 1;
    t->s_axil_awvalid = t->s_axil_wvalid = t->s_axil_arvalid = 0;
    t->s_axil_bready = t->s_axil_rready = 1;
    for (int i = 0; i < 5; ++i) tick();
    t->aresetn = 1;
    tick();
  }
  void write(uint32_t addr, uint32_t value) {
    t->s_axil_awaddr = addr;
    t->s_axil_wdata = value;
    t->s_axil_wstrb = 0xF;
    t->s_axil_awvalid = 1;
    t->s_axil_wvalid = 1;
    bool aw = false, w = false;
    for (int i = 0; i < 100 && !(aw && w); ++i) {
      t->eval();
      const bool a = t->s_axil_awready, b = t->s_axil_wready;
      tick();
      if (a) { aw = true; t->s_axil_awvalid = 0; }
      if (b) { w = true; t->s_axil_wvalid = 0; }
    }
    for (int i = 0; i < 100; ++i) {
      t->eval();
      const bool done = t->s_axil_bvalid;
      tick();
      if (done) break;
    }
  }
  uint32_t read(uint32_t addr) {
    t->s_axil_araddr = addr;
    t->s_axil_arvalid = 1;
    uint32_t v = 0xDEADBEEF;
    for (int i = 0; i < 100; ++i) {
      t->eval();
      const bool a = t->s_axil_arready, r = t->s_axil_rvalid;
      if (r) v = t->s_axil_rdata;
      tick();
      if (a) t->s_axil_arvalid = 0;
      if (r) break;
    }
    return v;
  }
  // Frames back to back: the next frame's pixels are offered as soon as the last one's are
  // taken, while the output is back-pressured, so a frame starts while the words of the one
  // before are still in the core. Returns the words of all frames.
  bool frames(const std::vector<std::vector<uint8_t>>& imgs, double p_out, std::vector<uint64_t>* words,
              std::vector<uint8_t>* codes) {
    std::vector<uint8_t> all;
    for (const auto& im : imgs) all.insert(all.end(), im.begin(), im.end());
    const std::size_t n = all.size(), per = imgs.empty() ? 1 : imgs[0].size();
    words->clear();
    codes->clear();
    std::uniform_real_distribution<double> u(0, 1);
    std::size_t next = 0;
    int idle = 0;
    while (words->size() < n) {
      const bool offering = next < n;
      t->s_axis_video_tvalid = offering;
      t->s_axis_video_tdata = offering ? all[next] : 0;
      t->s_axis_video_tuser = offering && next % per == 0;
      t->s_axis_video_tlast = offering && next % TB_WIDTH == TB_WIDTH - 1;
      t->m_axis_tready = u(rng) < p_out;
      t->eval();
      const bool in = offering && t->s_axis_video_tready;
      if (t->m_axis_tvalid && t->m_axis_tready) {
        words->push_back(t->m_axis_tdata);
        codes->push_back(t->dbg_codes);
        idle = 0;
      } else if (++idle > 20000) {
        break;
      }
      tick();
      if (in) ++next;
    }
    t->s_axis_video_tvalid = 0;
    for (int i = 0; i < 50; ++i) tick();
    return words->size() == n;
  }

  // One frame through the video stream; returns the words.
  bool frame(const std::vector<uint8_t>& img, double p_in, double p_out, std::vector<uint64_t>* words,
             std::vector<uint8_t>* codes) {
    const std::size_t n = img.size();
    words->clear();
    codes->clear();
    std::uniform_real_distribution<double> u(0, 1);
    std::size_t next = 0;
    bool offering = false;
    int idle = 0;
    // a disabled device takes the pixels and writes nothing: stop when all were taken
    const uint64_t c_first = clocks;
    uint64_t c_last = clocks;
    while (words->size() < n) {
      if (!offering && next < n && u(rng) < p_in) offering = true;
      t->s_axis_video_tvalid = offering;
      t->s_axis_video_tdata = offering ? img[next] : 0;
      t->s_axis_video_tuser = next == 0;
      t->s_axis_video_tlast = next % TB_WIDTH == TB_WIDTH - 1;
      t->m_axis_tready = u(rng) < p_out;
      t->eval();
      const bool in = offering && t->s_axis_video_tready;
      if (t->m_axis_tvalid && t->m_axis_tready) {
        words->push_back(t->m_axis_tdata);
        codes->push_back(t->dbg_codes);
        idle = 0;
        c_last = clocks;
      } else if (++idle > 20000) {
        break;
      }
      tick();
      if (in) { ++next; offering = false; }
    }
    t->s_axis_video_tvalid = 0;
    last_frame_clocks = c_last - c_first;
    // let the publication happen
    for (int i = 0; i < 50; ++i) tick();
    return words->size() == n;
  }
};

std::vector<uint8_t> scene(std::mt19937& rng) {
  std::vector<uint8_t> g(TB_WIDTH * TB_HEIGHT);
  const int bx = static_cast<int>(rng() % (TB_WIDTH / 2)), by = static_cast<int>(rng() % (TB_HEIGHT / 2));
  for (int y = 0; y < TB_HEIGHT; ++y)
    for (int x = 0; x < TB_WIDTH; ++x) {
      int v = 150 + static_cast<int>(rng() % 9);
      if (x >= bx && x < bx + 20 && y >= by && y < by + 16) v = 30 + static_cast<int>(rng() % 9);
      if (x >= bx + 6 && x < bx + 12 && y >= by + 5 && y < by + 10) v = 200;
      g[y * TB_WIDTH + x] = static_cast<uint8_t>(v);
    }
  return g;
}

void writeOptions(Tb& tb, const FrontEndOptions& o) {
  FrontEndRegisters r;
  const Status st = frontEndRegistersFromOptions(o, &r);
  if (!st.ok()) { std::printf("bad options: %s\n", st.toString().c_str()); std::exit(2); }
  for (const FrontEndRegisterField& f : kFrontEndRegisterFields) tb.write(f.offset, r.*(f.field));
}

Tb* g_tb = nullptr;
std::size_t g_lists_compared = 0;
std::size_t g_blobs = 0;
uint64_t g_overflow = 0;  // the model's blobs past SEGMENT_CAPACITY, all frames compared
int g_overflow_frames = 0;
bool g_check_counters = true;  // false while frames run back to back

// A binary PGM (P5, 8 bit) of TB_WIDTH x TB_HEIGHT.
bool readPgm(const std::string& path, std::vector<uint8_t>* g) {
  FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return false;
  int w = 0, h = 0, maxv = 0;
  const bool ok = std::fscanf(f, "P5 %d %d %d", &w, &h, &maxv) == 3 && w == TB_WIDTH && h == TB_HEIGHT && maxv == 255 &&
                  std::fgetc(f) != EOF;
  g->assign(static_cast<std::size_t>(TB_WIDTH) * TB_HEIGHT, 0);
  const bool read = ok && std::fread(g->data(), 1, g->size(), f) == g->size();
  std::fclose(f);
  return read;
}

int compare(const std::vector<uint8_t>& img, FrontEnd& model, const std::vector<uint64_t>& words,
            const std::vector<uint8_t>& codes) {
  FrontEndFrame f;
  const Status pst = model.process(ImageView<const uint8_t>(img.data(), TB_WIDTH, TB_HEIGHT, TB_WIDTH), PixelFormat::kMono8, &f);
  if (!pst.ok()) {
    std::printf("  FAIL the model: %s\n", pst.toString().c_str());
    return 1;
  }
  int bad = 0;
  for (int y = 0; y < TB_HEIGHT; ++y)
    for (int x = 0; x < TB_WIDTH; ++x) {
      uint64_t w = uint64_t{f.gray.at(x, y)} << 56 | uint64_t{0xFFFF} << 8;
      for (int d = 0; d < 4; ++d) w |= uint64_t{static_cast<uint8_t>(std::min(255, f.kirsch[d].at(x, y) >> 4))} << (48 - 8 * d);
      uint8_t c = 0;
      for (int d = 0; d < 4; ++d) c |= static_cast<uint8_t>(f.binary[d].at(x, y) << (2 * d));
      const std::size_t i = static_cast<std::size_t>(y) * TB_WIDTH + x;
      if (i >= words.size() || words[i] != w || codes[i] != c) { if (bad < 3 && i < words.size()) std::printf("    pixel (%d, %d): word %016llx want %016llx, codes %02x want %02x\n", x, y, (unsigned long long)words[i], (unsigned long long)w, codes[i], c); ++bad; }
    }
  // stage 5: this frame's list of each direction (the next one not yet compared), word for word
  // the encoder's (encodeDirectionList) of the model's list, in the frame's buffer
  auto lists_in = [&] {
    for (int d = 0; d < 4; ++d)
      if (g_tb->seg_lists[d].size() <= g_lists_compared) return false;
    return true;
  };
  for (int i = 0; i < 20000 && !lists_in(); ++i) g_tb->tick();
  for (int d = 0; d < 4; ++d) {
    if (g_tb->seg_lists[d].size() <= g_lists_compared) { ++bad; std::printf("  FAIL no segment list, direction %d\n", d); continue; }
    const std::vector<uint16_t>& got = g_tb->seg_lists[d][g_lists_compared];
    std::vector<uint16_t> want;
    const Status st = encodeDirectionList(f.segments[d], d, TB_CAPACITY, &want);
    std::size_t first_diff = 0;
    while (first_diff < got.size() && first_diff < want.size() && got[first_diff] == want[first_diff]) ++first_diff;
    g_blobs += f.segments[d].segments.size();
    g_overflow += f.segments[d].segment_overflow;
    if (d == 0) {
      uint64_t o = 0;
      for (int e = 0; e < 4; ++e) o += f.segments[e].segment_overflow;
      if (o != 0) ++g_overflow_frames;
    }
    if (!st.ok() || got != want) {
      ++bad;
      std::printf("  FAIL list of direction %d: %zu words, the model %zu, first difference at word %zu\n", d,
                  got.size(), want.size(), first_diff);
      for (std::size_t k = first_diff >= 3 ? first_diff - 3 : 0; k < first_diff + 6 && k < got.size() && k < want.size(); ++k)
        std::printf("    word %zu: got %04X want %04X\n", k, got[k], want[k]);
    }
    SegmentList back;
    if (got == want && !decodeDirectionList(got.data(), got.size(), d, TB_CAPACITY, TB_WIDTH, TB_HEIGHT, &back).ok()) ++bad;
    const int buffer = g_tb->seg_buffer[d][g_lists_compared];
    if (buffer != static_cast<int>(g_lists_compared % TB_BUFFERS)) {
      ++bad;
      std::printf("  FAIL list of direction %d in buffer %d, want %zu\n", d, buffer, g_lists_compared % TB_BUFFERS);
    }
  }
  // The status registers count the lists of the last published buffer (frames one at a time).
  if (g_check_counters) {
    for (int d = 0; d < 4; ++d) {
      if (g_tb->read(regSegmentCount(d)) != f.segments[d].segments.size() ||
          g_tb->read(regSegmentOverflow(d)) != f.segments[d].segment_overflow || g_tb->read(regDroppedPixels(d)) != 0) {
        ++bad;
        std::printf("  FAIL status counters of direction %d: count %u overflow %u, the model %zu %u\n", d,
                    g_tb->read(regSegmentCount(d)), g_tb->read(regSegmentOverflow(d)), f.segments[d].segments.size(),
                    f.segments[d].segment_overflow);
      }
    }
  }
  ++g_lists_compared;
  return bad;
}

}  // namespace

int main(int argc, char** argv) {
  std::string junit;
  std::vector<std::string> sequence;  // --frames FILES...: PGM frames of TB_WIDTH x TB_HEIGHT, in order
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--junit" && i + 1 < argc) junit = argv[++i];
    else if (std::string(argv[i]) == "--frames") { while (i + 1 < argc && argv[i + 1][0] != '-') sequence.push_back(argv[++i]); }
  }
  Tb tb;
  g_tb = &tb;
  tb.reset();
  std::mt19937 rng(3);
  CHECK(tb.read(kRegId) == kDeviceId, "ID %08x", tb.read(kRegId));
  CHECK(versionMajor(tb.read(kRegVersion)) == kVersionMajor, "VERSION %08x", tb.read(kRegVersion));
  CHECK(tb.read(kRegVersion) == kVersionWord, "VERSION minor");
  CHECK(tb.read(kRegCapabilities) == (kCapBt601 | kCapInterrupt), "CAPABILITIES %08x", tb.read(kRegCapabilities));
  CHECK(tb.read(kRegWidth) == TB_WIDTH && tb.read(kRegHeight) == TB_HEIGHT, "layout");
  CHECK(tb.read(kRegNumBuffers) == TB_BUFFERS, "NUM_BUFFERS");
  CHECK(tb.read(kRegFrameCounter) == 0 && tb.read(kRegLastIndex) == kNoBuffer, "before the first frame");
  CHECK(tb.read(kRegLabelCapacity) == 2048 && tb.read(kRegSegmentCapacity) == TB_CAPACITY, "capacities");
  CHECK(tb.read(kRegListLayout) == 1 && tb.read(kRegListOffsetBytes) == TB_WIDTH * 8 * TB_HEIGHT &&
            tb.read(kRegListDirectionBytes) == directionRegionBytes(TB_CAPACITY) &&
            tb.read(kRegBufferBytes) >= tb.read(kRegListOffsetBytes) + 4 * tb.read(kRegListDirectionBytes),
        "list layout registers");
  CHECK(tb.read(0x0FC) == 0 && tb.read(0x400) == 0, "unlisted offsets read 0");
  {
    // the fields after reset: deviceResetOptions() as the register map writes it
    FrontEndRegisters want;
    if (!frontEndRegistersFromOptions(deviceResetOptions(), &want).ok()) ++g_fail;
    for (const FrontEndRegisterField& f : kFrontEndRegisterFields)
      CHECK(tb.read(f.offset) == want.*(f.field), "reset value of %03x: %u, deviceResetOptions %u", f.offset,
            tb.read(f.offset), want.*(f.field));
  }

  FrontEndOptions opts = deviceResetOptions();
  opts.segmenter.segment_capacity = TB_CAPACITY;  // the core's SEGMENT_CAPACITY (list layout 1)
  opts.keep_kirsch = true;
  FrontEnd model(opts);
  std::vector<uint64_t> words;
  std::vector<uint8_t> codes;
  int frames = 0, frames_bad = 0;
  uint32_t counter = 0, commit = 0;
  const std::vector<uint8_t>* next_image = nullptr;  // the frame run() sends (a scene when null)
  auto run = [&](const char* what, bool expect_written, double p_in, double p_out) {
    const std::vector<uint8_t> img = next_image != nullptr ? *next_image : scene(rng);
    const uint32_t fc0 = tb.read(kRegFrameCounter);
    const int irq0 = tb.irqs;
    const bool got = tb.frame(img, p_in, p_out, &words, &codes);
    if (!expect_written) {
      CHECK(!got && words.empty(), "%s: a disabled device wrote %zu words", what, words.size());
      CHECK(tb.read(kRegFrameCounter) == fc0, "%s: FRAME_COUNTER moved", what);
      return;
    }
    model.setOptions(opts);
    const int bad = got ? compare(img, model, words, codes) : -1;
    ++frames;
    if (bad) { ++frames_bad; std::printf("  FAIL %s: %d pixels differ\n", what, bad); ++g_fail; }
    ++counter;
    const uint32_t idx = tb.read(kRegLastIndex);
    CHECK(tb.read(kRegFrameCounter) == counter, "%s: FRAME_COUNTER %u, want %u", what, tb.read(kRegFrameCounter), counter);
    CHECK(idx == (counter - 1) % TB_BUFFERS, "%s: LAST_INDEX %u", what, idx);
    CHECK(tb.read(regBufferFrame(static_cast<int>(idx))) == counter, "%s: BUFFER_FRAME", what);
    CHECK(tb.read(regBufferStampLo(static_cast<int>(idx))) != 0, "%s: stamp", what);
    CHECK(tb.irqs == irq0 + ((tb.read(kRegControl) & kControlIrqEnable) ? 1 : 0), "%s: interrupts %d", what, tb.irqs - irq0);
  };
  if (!sequence.empty()) {
    // Real frames at this layout (the flight slice) and adversarial ones, one sequence under the
    // device's reset options: words and lists.
    std::vector<std::vector<uint8_t>> imgs;
    for (const std::string& path : sequence) {
      std::vector<uint8_t> g;
      if (readPgm(path, &g)) imgs.push_back(g);
      else std::printf("  skipped %s (not a %dx%d PGM)\n", path.c_str(), TB_WIDTH, TB_HEIGHT);
    }
    for (int a = 0; a < 4; ++a) {
      std::vector<uint8_t> g(TB_WIDTH * TB_HEIGHT);
      for (int y = 0; y < TB_HEIGHT; ++y)
        for (int x = 0; x < TB_WIDTH; ++x)
          g[y * TB_WIDTH + x] = a == 0 ? 0 : a == 1 ? 255 : a == 2 ? static_cast<uint8_t>(rng()) : (((x ^ y) & 1) ? 255 : 0);
      imgs.push_back(g);
      if (a == 3) imgs.push_back(g);  // the checkerboard twice: its statistics, then its overflowing lists
    }
    writeOptions(tb, opts);
    tb.write(kRegConfigCommit, ++commit);
    tb.write(kRegControl, kControlEnable);
    // every other frame at full rate (no input gap, no back-pressure): the clocks it takes beyond
    // one a pixel (setup, drain, and any push-back of the segmenters and list writers)
    uint64_t worst_extra = 0, worst_adversarial = 0;
    int full_rate = 0;
    const std::size_t real_frames = imgs.size() - 5;  // the files; then black, white, noise, checkerboard x 2
    for (std::size_t k = 0; k < imgs.size(); ++k) {
      next_image = &imgs[k];
      const bool full = k % 2 == 0;
      run("sequence", true, full ? 1.0 : 0.9, full ? 1.0 : 0.8);
      if (full) {
        ++full_rate;
        uint64_t& w = k < real_frames ? worst_extra : worst_adversarial;
        w = std::max<uint64_t>(w, tb.last_frame_clocks - uint64_t{TB_WIDTH} * TB_HEIGHT);
      }
    }
    next_image = nullptr;
    std::printf("  %d frames at full rate: the real ones at most %llu clocks beyond one a pixel (%d x %d = %d pixels; "
                "setup and drain take about 2 W + 2,800), the adversarial ones %llu\n", full_rate,
                static_cast<unsigned long long>(worst_extra), TB_WIDTH, TB_HEIGHT, TB_WIDTH * TB_HEIGHT,
                static_cast<unsigned long long>(worst_adversarial));
  } else {
  // A disabled device (reset state) writes nothing, and still latches a commit.
  writeOptions(tb, opts);
  tb.write(kRegConfigCommit, ++commit);
  run("disabled", false, 1.0, 1.0);
  CHECK(tb.read(kRegConfigApplied) == commit, "commit latched while disabled");
  tb.write(kRegControl, kControlEnable | kControlIrqEnable);
  {
    // no gaps, no back-pressure: clocks from the frame's first pixel offered to its last word
    const uint64_t c0 = tb.clocks;
    run("defaults 1", true, 1.0, 1.0);
    const uint64_t c = tb.clocks - c0 - 50 - 5 * 2;  // less the idle tail and the register reads
    std::printf("  one frame without gaps: %llu clocks for %d pixels (setup, %d pixels at one per clock, drain)\n",
                static_cast<unsigned long long>(c), TB_WIDTH * TB_HEIGHT, TB_WIDTH * TB_HEIGHT);
  }
  run("defaults 2 (gaps)", true, 0.5, 0.6);
  run("defaults 3", true, 0.9, 0.3);
  // A new set: symmetric, BT.601 (mono input passes untouched), gate 6000.
  opts.kirsch.symmetric = true;
  opts.binarize.orientation_gate_q13 = 6000;
  opts.binarize.k_lo_q8 = 512;
  opts.segmenter.min_pixels = 1;  // MIN_PIXELS: the segmenters keep the dots too
  const uint16_t cap_before = opts.binarize.threshold_cap_q8;
  opts.binarize.threshold_cap_q8 = 40;  // THRESHOLD_CAP_Q8 0.16 (neither off nor the 0.24 of clutter)
  writeOptions(tb, opts);
  // not committed yet: the next frame keeps the old options
  {
    FrontEndOptions keep = opts;
    keep.kirsch.symmetric = false;
    keep.binarize.orientation_gate_q13 = 4289;
    keep.binarize.k_lo_q8 = 768;
    keep.segmenter.min_pixels = 5;
    keep.binarize.threshold_cap_q8 = cap_before;
    std::swap(keep, opts);
    run("fields written, no commit", true, 0.8, 0.8);
    std::swap(keep, opts);
  }
  tb.write(kRegConfigCommit, ++commit);
  run("committed", true, 0.7, 0.9);
  CHECK(tb.read(kRegConfigApplied) == commit, "CONFIG_APPLIED");
  CHECK((tb.read(kRegErrorFlags) & kErrorBadConfig) == 0, "no bad config yet");
  // Refused sets: each keeps the old options and sets bit 2.
  const uint32_t refused[][2] = {{kRegKHiQ8, 100}, {kRegOrientationGateQ13, 12869}, {kRegStatisticsMode, 1},
                                 {kRegShadowFloorQ8, 0}, {kRegBinarizeFlags, 2}, {kRegKirschMode, 2},
                                 {kRegThresholdCapQ8, 129}};
  for (const auto& r : refused) {
    const uint32_t old = tb.read(r[0]);
    tb.write(r[0], r[1]);
    tb.write(kRegConfigCommit, ++commit);
    run("refused set", true, 0.9, 0.9);
    CHECK((tb.read(kRegErrorFlags) & kErrorBadConfig) != 0, "bad config flag for %03x = %u", r[0], r[1]);
    CHECK(tb.read(kRegConfigApplied) == commit, "applied after refusal");
    tb.write(r[0], old);
    tb.write(kRegErrorClear, kErrorBadConfig);
    run("after clear", true, 1.0, 1.0);
    CHECK((tb.read(kRegErrorFlags) & kErrorBadConfig) == 0, "ERROR_CLEAR");
  }
  // CONTROL reset: statistics forgotten (the model's reset()).
  tb.write(kRegControl, kControlEnable | kControlReset | kControlIrqEnable);
  model.reset();
  run("after CONTROL reset", true, 0.6, 0.6);
  CHECK((tb.read(kRegControl) & kControlReset) == 0, "reset bit self-clears");
  run("after reset 2", true, 0.6, 0.6);
  // interrupt off
  tb.write(kRegControl, kControlEnable);
  run("no interrupt", true, 1.0, 1.0);
  // MIN_PIXELS 40: only the larger blobs reach the lists
  opts.segmenter.min_pixels = 40;
  writeOptions(tb, opts);
  tb.write(kRegConfigCommit, ++commit);
  run("min_pixels 40", true, 0.8, 0.8);
  opts.segmenter.min_pixels = 5;
  writeOptions(tb, opts);
  tb.write(kRegConfigCommit, ++commit);
  run("min_pixels 5 again", true, 0.8, 0.8);

  // Back to back under back-pressure: the publication queue (a frame starts before the one
  // before is published) keeps buffers, counters and words in order.
  {
    std::vector<std::vector<uint8_t>> imgs;
    for (int k = 0; k < 5; ++k) imgs.push_back(scene(rng));
    const bool got = tb.frames(imgs, 0.5, &words, &codes);
    g_check_counters = false;
    CHECK(got, "back to back: %zu words", words.size());
    model.setOptions(opts);
    for (int k = 0; k < 5 && got; ++k) {
      std::vector<uint64_t> w(words.begin() + k * TB_WIDTH * TB_HEIGHT, words.begin() + (k + 1) * TB_WIDTH * TB_HEIGHT);
      std::vector<uint8_t> c(codes.begin() + k * TB_WIDTH * TB_HEIGHT, codes.begin() + (k + 1) * TB_WIDTH * TB_HEIGHT);
      const int bad = compare(imgs[k], model, w, c);
      ++frames;
      if (bad) { ++frames_bad; ++g_fail; std::printf("  FAIL back to back frame %d: %d pixels differ\n", k, bad); }
    }
    counter += 5;
    g_check_counters = true;
    const uint32_t idx = tb.read(kRegLastIndex);
    CHECK(tb.read(kRegFrameCounter) == counter, "back to back: FRAME_COUNTER %u, want %u", tb.read(kRegFrameCounter), counter);
    CHECK(idx == (counter - 1) % TB_BUFFERS, "back to back: LAST_INDEX %u", idx);
    for (uint32_t b = 0; b < TB_BUFFERS; ++b) {
      // buffer b holds the newest frame n <= counter with (n - 1) % buffers == b
      uint32_t want = counter;
      while ((want - 1) % TB_BUFFERS != b) --want;
      CHECK(tb.read(regBufferFrame(static_cast<int>(b))) == want, "back to back: BUFFER_FRAME[%u] = %u, want %u", b,
            tb.read(regBufferFrame(static_cast<int>(b))), want);
    }
  }

  }  // the register-page checks
  // the segment list of frame N complete before frame N+1's first word leaves
  long long min_margin = -1;
  for (std::size_t k = 1; k < tb.first_word_clock.size(); ++k) {
    uint64_t done = 0;
    bool have = true;
    for (int d = 0; d < 4; ++d) {
      if (tb.seg_done_clock[d].size() < k) { have = false; break; }
      done = std::max(done, tb.seg_done_clock[d][k - 1]);
    }
    CHECK(have && done < tb.first_word_clock[k], "frame %zu's list ends at clock %llu, frame %zu's first word at %llu", k - 1,
          static_cast<unsigned long long>(done), k, static_cast<unsigned long long>(tb.first_word_clock[k]));
    const long long margin = static_cast<long long>(tb.first_word_clock[k]) - static_cast<long long>(done);
    if (have && (min_margin < 0 || margin < min_margin)) min_margin = margin;
  }
  CHECK(tb.beat_errors == 0, "%d list beats outside their region or with other byte enables", tb.beat_errors);
  std::printf("tb_ravven_frontend: stage 5: %zu frames' lists of 4 directions compared word for word with the model's "
              "(encodeDirectionList, %zu segments, capacity %d: %llu past it on %d frames); each list complete before the next "
              "frame's first word (least margin %lld clocks)\n",
              g_lists_compared, g_blobs, TB_CAPACITY, static_cast<unsigned long long>(g_overflow), g_overflow_frames, min_margin);
  std::printf("tb_ravven_frontend (%dx%d): %d frames compared word for word through the register page, %d differ; %d check failures: %s\n",
              TB_WIDTH, TB_HEIGHT, frames, frames_bad, g_fail, g_fail ? "FAIL" : "PASS");
  if (!junit.empty()) {
    FILE* j = std::fopen(junit.c_str(), "w");
    if (j) {
      std::fprintf(j, "<?xml version=\"1.0\"?>\n<testsuite name=\"rtl\" tests=\"1\">\n  <testcase classname=\"rtl.ravven_frontend\" name=\"register_page_and_words\">%s</testcase>\n</testsuite>\n",
                   g_fail ? "<failure message=\"see the log\"/>" : "");
      std::fclose(j);
    }
  }
  return g_fail ? 1 : 0;
}
