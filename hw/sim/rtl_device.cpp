// The Verilated top (hw/rtl/ravven_frontend.v) behind the emulated device file (rtl_device.h).
#include "rtl_device.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <vector>

#include "Vravven_frontend.h"
#include "verilated.h"

#include "ravven_tag/fpga/frame_source.h"
#include "ravven_tag/fpga/register_map.h"

#ifndef RAVVEN_RTL_WIDTH
#error "RAVVEN_RTL_WIDTH, RAVVEN_RTL_HEIGHT and RAVVEN_RTL_BUFFERS: the layout the model was Verilated for"
#endif

namespace ravven_tag {
namespace rtl {

namespace {

using namespace ravven_tag::fpga;

// Clocks a register access may take before the core counts as hung.
constexpr int kAxiLiteClocks = 100;
// Clocks without a word or a list beat, after the last pixel went in, before a frame counts as
// not written (a disabled core takes the pixels and writes nothing; an enabled one writes its
// first word a few lines after the first pixel).
constexpr int kIdleClocks = 50000;

}  // namespace

struct RtlDevice::Impl {
  std::unique_ptr<VerilatedContext> ctx{new VerilatedContext};
  std::unique_ptr<Vravven_frontend> top;
  std::string path;
  int fd = -1;
  uint8_t* base = nullptr;
  std::size_t file_bytes = 0;
  volatile uint8_t* regs = nullptr;
  uint8_t* ring = nullptr;
  int width = 0, height = 0, buffers = 0;
  std::size_t stride_bytes = 0, buffer_bytes = 0;
  // the host's control block as last written to the core (offset -> value)
  std::vector<uint32_t> forwarded = std::vector<uint32_t>(kRegisterPageBytes / 4, 0);
  int next_buffer = 0;  // the VDMA's next ring buffer

  ~Impl() {
    if (top) top->final();
    if (base != nullptr) ::munmap(base, file_bytes);
    if (fd >= 0) ::close(fd);
  }

  // One clock: the inputs set by the caller are seen at this rising edge.
  void clock() {
    top->aclk = 1;
    top->eval();
    top->aclk = 0;
    top->eval();
  }

  Status axiWrite(uint32_t addr, uint32_t value) {
    top->s_axil_awaddr = addr;
    top->s_axil_wdata = value;
    top->s_axil_wstrb = 0xF;
    top->s_axil_awvalid = 1;
    top->s_axil_wvalid = 1;
    top->s_axil_bready = 1;
    bool b = false;
    for (int i = 0; i < kAxiLiteClocks && !b; ++i) {
      top->eval();
      const bool a_hs = top->s_axil_awvalid && top->s_axil_awready;
      const bool w_hs = top->s_axil_wvalid && top->s_axil_wready;
      const bool b_hs = top->s_axil_bvalid;
      clock();
      if (a_hs) top->s_axil_awvalid = 0;
      if (w_hs) top->s_axil_wvalid = 0;
      b = b_hs;
    }
    top->s_axil_awvalid = 0;
    top->s_axil_wvalid = 0;
    return b ? Status::Ok()
             : Status::Error(StatusCode::kTimeout, "RTL: AXI4-Lite write of 0x" + hex(addr) + " not answered");
  }

  Status axiRead(uint32_t addr, uint32_t* value) {
    top->s_axil_araddr = addr;
    top->s_axil_arvalid = 1;
    top->s_axil_rready = 1;
    for (int i = 0; i < kAxiLiteClocks; ++i) {
      top->eval();
      const bool a_hs = top->s_axil_arvalid && top->s_axil_arready;
      // the data may come in the clock of the address handshake (rready is held high)
      const bool r_hs = top->s_axil_rvalid;
      if (r_hs) *value = top->s_axil_rdata;
      clock();
      if (a_hs) top->s_axil_arvalid = 0;
      if (r_hs) return Status::Ok();
    }
    top->s_axil_arvalid = 0;
    return Status::Error(StatusCode::kTimeout, "RTL: AXI4-Lite read of 0x" + hex(addr) + " not answered");
  }

  static std::string hex(uint32_t v) {
    char b[16];
    std::snprintf(b, sizeof b, "%03X", v);
    return b;
  }

  uint32_t fileRegister(uint32_t offset) const { return loadRegister(regs, offset); }
  void setFileRegister(uint32_t offset, uint32_t value) { storeRegister(regs, offset, value); }

  // Reads the core's register `offset` into the file's page.
  Status mirror(uint32_t offset) {
    uint32_t v = 0;
    Status st = axiRead(offset, &v);
    if (st.ok()) setFileRegister(offset, v);
    return st;
  }

  // The host's control block into the core: fields, ERROR_CLEAR, CONTROL, then CONFIG_COMMIT.
  Status forwardControl() {
    for (const FrontEndRegisterField& f : kFrontEndRegisterFields) {
      const uint32_t v = fileRegister(f.offset);
      if (v == forwarded[f.offset / 4]) continue;
      Status st = axiWrite(f.offset, v);
      if (!st.ok()) return st;
      forwarded[f.offset / 4] = v;
    }
    const uint32_t clear = fileRegister(kRegErrorClear);
    if (clear != 0) {
      Status st = axiWrite(kRegErrorClear, clear);
      if (!st.ok()) return st;
      setFileRegister(kRegErrorClear, 0);
    }
    const uint32_t control = fileRegister(kRegControl);
    if (control != forwarded[kRegControl / 4] || (control & kControlReset) != 0) {
      Status st = axiWrite(kRegControl, control);
      if (!st.ok()) return st;
      // the core clears the reset bit at the frame start; so does the file
      forwarded[kRegControl / 4] = control & ~kControlReset;
      if ((control & kControlReset) != 0) setFileRegister(kRegControl, control & ~kControlReset);
    }
    const uint32_t commit = fileRegister(kRegConfigCommit);
    if (commit != forwarded[kRegConfigCommit / 4]) {
      Status st = axiWrite(kRegConfigCommit, commit);
      if (!st.ok()) return st;
      forwarded[kRegConfigCommit / 4] = commit;
    }
    return Status::Ok();
  }

  // The core's status after a publication, into the file's page in register_map.h's order.
  Status publishStatus(int index, uint64_t capture_stamp_ns) {
    std::vector<uint32_t> offsets = {kRegErrorFlags, kRegConfigApplied, kRegTimestampLo, kRegTimestampHi};
    for (int d = 0; d < kNumDirections; ++d) {
      offsets.push_back(regSegmentOverflow(d));
      offsets.push_back(regDroppedPixels(d));
      offsets.push_back(regSegmentCount(d));
    }
    for (uint32_t o : offsets) {
      Status st = mirror(o);
      if (!st.ok()) return st;
    }
    setFileRegister(regBufferStampLo(index), static_cast<uint32_t>(capture_stamp_ns));
    setFileRegister(regBufferStampHi(index), static_cast<uint32_t>(capture_stamp_ns >> 32));
    for (int i = 0; i < buffers; ++i) {
      Status st = mirror(regBufferFrame(i));
      if (!st.ok()) return st;
    }
    Status st = mirror(kRegLastIndex);
    if (st.ok()) st = mirror(kRegFrameCounter);
    return st;
  }
};

int RtlDevice::modelWidth() { return RAVVEN_RTL_WIDTH; }
int RtlDevice::modelHeight() { return RAVVEN_RTL_HEIGHT; }
int RtlDevice::modelBuffers() { return RAVVEN_RTL_BUFFERS; }

RtlDevice::RtlDevice() : impl_(new Impl) {}
RtlDevice::~RtlDevice() = default;

Status RtlDevice::create(const std::string& path, int width, int height, int buffers, std::unique_ptr<RtlDevice>* out) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "RtlDevice: null output");
  if (width != RAVVEN_RTL_WIDTH || height != RAVVEN_RTL_HEIGHT || buffers != RAVVEN_RTL_BUFFERS) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "RtlDevice: the RTL model is built for " + std::to_string(RAVVEN_RTL_WIDTH) + "x" +
                             std::to_string(RAVVEN_RTL_HEIGHT) + " and " + std::to_string(RAVVEN_RTL_BUFFERS) +
                             " buffers, not " + std::to_string(width) + "x" + std::to_string(height) + " and " +
                             std::to_string(buffers));
  }
  std::unique_ptr<RtlDevice> dev(new RtlDevice());
  Impl& m = *dev->impl_;
  m.top.reset(new Vravven_frontend(m.ctx.get()));
  m.path = path;
  m.width = width;
  m.height = height;
  m.buffers = buffers;
  // reset: five clocks with aresetn low, every input idle
  Vravven_frontend& t = *m.top;
  t.aresetn = 0;
  t.s_axis_video_tvalid = 0;
  t.m_axis_tready = 1;
  t.m_axis_list_tready = 1;
  t.s_axil_awvalid = t.s_axil_wvalid = t.s_axil_arvalid = 0;
  t.s_axil_bready = t.s_axil_rready = 1;
  t.aclk = 0;
  t.eval();
  for (int i = 0; i < 5; ++i) m.clock();
  t.aresetn = 1;
  m.clock();

  // the layout as the core reports it
  uint32_t id = 0, stride = 0, buffer_bytes = 0, nbuf = 0, w = 0, h = 0;
  Status st = m.axiRead(kRegId, &id);
  if (st.ok()) st = m.axiRead(kRegStrideBytes, &stride);
  if (st.ok()) st = m.axiRead(kRegBufferBytes, &buffer_bytes);
  if (st.ok()) st = m.axiRead(kRegNumBuffers, &nbuf);
  if (st.ok()) st = m.axiRead(kRegWidth, &w);
  if (st.ok()) st = m.axiRead(kRegHeight, &h);
  if (!st.ok()) return st;
  if (id != kDeviceId || w != static_cast<uint32_t>(width) || h != static_cast<uint32_t>(height) ||
      nbuf != static_cast<uint32_t>(buffers) || stride < 8u * static_cast<uint32_t>(width) ||
      buffer_bytes < stride * h) {
    return Status::Error(StatusCode::kCorruptStream, "RtlDevice: the core's register page does not describe its layout");
  }
  m.stride_bytes = stride;
  m.buffer_bytes = buffer_bytes;
  const std::size_t ring_offset = emulatedRingOffset();
  m.file_bytes = ring_offset + m.buffer_bytes * static_cast<std::size_t>(buffers);
  m.fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (m.fd < 0) return Status::Error(StatusCode::kIoError, "RtlDevice: cannot create " + path + ": " + std::strerror(errno));
  if (::ftruncate(m.fd, static_cast<off_t>(m.file_bytes)) != 0) {
    return Status::Error(StatusCode::kIoError, "RtlDevice: cannot size " + path + ": " + std::strerror(errno));
  }
  void* p = ::mmap(nullptr, m.file_bytes, PROT_READ | PROT_WRITE, MAP_SHARED, m.fd, 0);
  if (p == MAP_FAILED) return Status::Error(StatusCode::kIoError, "RtlDevice: cannot map " + path + ": " + std::strerror(errno));
  m.base = static_cast<uint8_t*>(p);
  m.regs = m.base;
  m.ring = m.base + ring_offset;

  // The core's page into the file (the status block, the control block as reset, the tables),
  // the ID last; then CONTROL.enable, as the emulator starts.
  for (uint32_t o = kRegVersion; o < kStampTableEnd; o += 4) {
    st = m.mirror(o);
    if (!st.ok()) return st;
    if (o >= kControlBlockBegin && o < kControlBlockEnd) m.forwarded[o / 4] = m.fileRegister(o);
  }
  m.setFileRegister(kRegControl, kControlEnable);
  st = m.forwardControl();
  if (!st.ok()) return st;
  m.setFileRegister(kRegId, id);
  *out = std::move(dev);
  return Status::Ok();
}

Status RtlDevice::writeFrame(ImageView<const uint8_t> in, PixelFormat format, RtlFrameReport* report,
                             uint64_t capture_stamp_ns) {
  RtlFrameReport local;
  RtlFrameReport& rep = report != nullptr ? *report : local;
  rep = RtlFrameReport();
  Impl& m = *impl_;
  if (in.data == nullptr || in.width != m.width || in.height != m.height) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "RtlDevice::writeFrame: input is not " + std::to_string(m.width) + "x" + std::to_string(m.height));
  }
  if (format != PixelFormat::kMono8) {
    return Status::Error(StatusCode::kUnsupportedEncoding, "RtlDevice::writeFrame: the core takes 8-bit mono video only");
  }
  if (stalled_) return Status::Ok();
  Status st = m.forwardControl();
  if (!st.ok()) return st;
  uint32_t counter0 = 0;
  st = m.axiRead(kRegFrameCounter, &counter0);
  if (!st.ok()) return st;

  Vravven_frontend& t = *m.top;
  const std::size_t pixels = static_cast<std::size_t>(m.width) * m.height;
  const int index = m.next_buffer;
  uint8_t* buffer = m.ring + m.buffer_bytes * static_cast<std::size_t>(index);
  std::size_t next = 0, words = 0;
  int lists_done = 0, idle = 0;
  bool marked = false;
  uint64_t clocks = 0;
  t.m_axis_tready = 1;
  t.m_axis_list_tready = 1;
  while ((words < pixels || lists_done < kNumDirections) && idle < kIdleClocks) {
    const bool offering = next < pixels;
    const int x = static_cast<int>(next % m.width), y = static_cast<int>(next / m.width);
    t.s_axis_video_tvalid = offering;
    t.s_axis_video_tdata = offering ? in.data[y * in.stride + x] : 0;
    t.s_axis_video_tuser = offering && next == 0;
    t.s_axis_video_tlast = offering && x == m.width - 1;
    t.eval();
    const bool taken = offering && t.s_axis_video_tready;
    bool active = taken;
    if (t.m_axis_tvalid && words < pixels) {
      if (!marked) {
        // the buffer is being written: BUFFER_FRAME 0 before its first word (register_map.h)
        m.setFileRegister(regBufferFrame(index), 0);
        marked = true;
      }
      const uint64_t word = t.m_axis_tdata;
      std::memcpy(buffer + (words / m.width) * m.stride_bytes + (words % m.width) * 8, &word, 8);
      ++words;
      active = true;
    }
    if (t.m_axis_list_tvalid) {
      const uint32_t tid = t.m_axis_list_tid, off = t.m_axis_list_tuser, keep = t.m_axis_list_tkeep;
      if (tid != static_cast<uint32_t>(index) || off % 8 != 0 || off + 8 > m.buffer_bytes) {
        return Status::Error(StatusCode::kOutOfRange, "RtlDevice: a list beat for buffer " + std::to_string(tid) +
                                                          " at byte " + std::to_string(off) + " (frame in buffer " +
                                                          std::to_string(index) + ")");
      }
      const uint64_t data = t.m_axis_list_tdata;
      for (int b = 0; b < 8; ++b) {
        if ((keep >> b) & 1) buffer[off + b] = static_cast<uint8_t>(data >> (8 * b));
      }
      ++rep.list_beats;
      if (t.m_axis_list_tlast) ++lists_done;
      active = true;
    }
    m.clock();
    ++clocks;
    if (taken) ++next;
    idle = (active || next < pixels) ? 0 : idle + 1;
  }
  t.s_axis_video_tvalid = 0;
  if (words == 0 && rep.list_beats == 0 && next == pixels) return Status::Ok();  // disabled: nothing written
  if (words < pixels || lists_done < kNumDirections) {
    return Status::Error(StatusCode::kTimeout, "RtlDevice: the core stopped after " + std::to_string(words) +
                                                   " words and " + std::to_string(lists_done) + " lists");
  }
  // publication: a few clocks after the last word and list
  uint32_t counter = counter0;
  for (int tries = 0; tries < 100 && counter == counter0; ++tries) {
    for (int i = 0; i < 8; ++i) m.clock();
    st = m.axiRead(kRegFrameCounter, &counter);
    if (!st.ok()) return st;
  }
  if (counter == counter0) return Status::Error(StatusCode::kTimeout, "RtlDevice: the core did not publish the frame");
  st = m.publishStatus(index, capture_stamp_ns);
  if (!st.ok()) return st;
  if (m.fileRegister(kRegLastIndex) != static_cast<uint32_t>(index)) {
    return Status::Error(StatusCode::kCorruptStream, "RtlDevice: the core published buffer " +
                                                         std::to_string(m.fileRegister(kRegLastIndex)) +
                                                         ", its words went to " + std::to_string(index));
  }
  m.next_buffer = (index + 1) % m.buffers;
  rep.written = true;
  rep.index = index;
  rep.frame_counter = counter;
  rep.clocks = clocks;
  return Status::Ok();
}

}  // namespace rtl
}  // namespace ravven_tag
