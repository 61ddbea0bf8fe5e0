// Fuzz harness: the FPGA front end's device file as FrameSource and FpgaFrameDecoder see it (a
// register page someone else writes, a frame-buffer ring a glitching bitstream or a torn DMA
// fills), the control registers read back as options, and the UIO sysfs map attributes.
//
// Input: a mode byte; the ring's size; register patches (offset, value) applied to a valid
// register page (ID, version, a 16x8 frame in buffer 0 of 2, published as frame 1); more
// patches applied after waitFrame() has described the frame and before it is decoded (the device
// moving on meanwhile); then the ring's bytes, repeated to fill it. The file is an in-memory
// file (memfd) opened by path, as the emulator's. With mode & 8 the same bytes are read through
// DevMemFrameSource (windows inside the file). With mode & 16 the rest of the input is also the
// text of the three sysfs attributes (addr, size, offset) of a UIO map, split at '\n'.
// Every error must be a Status: no crash, no read outside the mapping, no wait past the timeout.
#include <fcntl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "fuzz_input.h"
#include "ravven_tag/fpga/fpga_decoder.h"
#include "ravven_tag/fpga/frame_source.h"
#include "ravven_tag/fpga/register_map.h"

using namespace ravven_tag;
using namespace ravven_tag::fpga;
using ravven_tag::fuzz::FuzzInput;

namespace {

// RAVVEN_FUZZ_VERBOSE=1: each step's status on stderr (to see what a seed reaches).
void say(const char* what, const Status& st) {
  static const bool verbose = std::getenv("RAVVEN_FUZZ_VERBOSE") != nullptr;
  if (verbose) std::fprintf(stderr, "[frame_source] %s: %s\n", what, st.toString().c_str());
}

constexpr std::size_t kMaxRingBytes = 256 << 10;

void put32(std::vector<uint8_t>* page, uint32_t offset, uint32_t value) {
  std::memcpy(page->data() + offset, &value, 4);
}

bool writeAll(int fd, const void* data, std::size_t n, off_t at) {
  const uint8_t* p = static_cast<const uint8_t*>(data);
  while (n > 0) {
    const ssize_t w = ::pwrite(fd, p, n, at);
    if (w <= 0) return false;
    p += w;
    n -= static_cast<std::size_t>(w);
    at += w;
  }
  return true;
}

// A directory of the process's own, made once (in memory where /dev/shm is).
void uioAttributes(const std::string& text) {
  static const std::string root = [] {
    std::string tmpl = std::string(::access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp") + "/ravven_fuzz_uio_XXXXXX";
    const char* d = ::mkdtemp(&tmpl[0]);
    const std::string r = d ? d : "/tmp";
    std::error_code ec;
    std::filesystem::create_directories(r + "/uio0/maps/map1/", ec);
    return r;
  }();
  const std::string dir = root + "/uio0/maps/map1/";
  std::size_t start = 0;
  const char* names[] = {"addr", "size", "offset"};
  for (const char* name : names) {
    std::size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    std::ofstream(dir + name, std::ios::binary) << text.substr(start, end - start);
    start = end < text.size() ? end + 1 : end;
  }
  UioMap map;
  readUioMap(root, "uio0", 1, &map);
  readUioMap(root, "uio0", 0, &map);  // missing: an error
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  FuzzInput in(data, size);
  const uint8_t mode = in.u8();
  const std::size_t ring_bytes = in.u32() % (kMaxRingBytes + 1);

  // A valid page: one 16x8 frame, stride 128 bytes, buffer 0 of 2, published as frame 1.
  std::vector<uint8_t> page(kRegisterPageBytes, 0);
  put32(&page, kRegId, kDeviceId);
  put32(&page, kRegVersion, kVersionWord);
  put32(&page, kRegCapabilities, kCapCurrentFrameStatistics | kCapBt601);
  put32(&page, kRegWidth, 16);
  put32(&page, kRegHeight, 8);
  put32(&page, kRegStrideBytes, 128);
  put32(&page, kRegNumBuffers, 2);
  put32(&page, kRegBufferBytes, 1024);
  put32(&page, kRegLabelCapacity, kLabelCapacity);
  put32(&page, kRegSegmentCapacity, kSegmentCapacity);
  put32(&page, kRegFrameCounter, 1);
  put32(&page, kRegLastIndex, 0);
  put32(&page, regBufferFrame(0), 1);
  FrontEndRegisters regs;
  if (frontEndRegistersFromOptions(deviceResetOptions(), &regs).ok())
    for (const FrontEndRegisterField& f : kFrontEndRegisterFields) put32(&page, f.offset, regs.*f.field);

  const int patches = in.u8() % 32;
  for (int i = 0; i < patches; ++i) {
    const uint32_t off = (in.u16() & 0xFFCu) % kRegisterPageBytes;
    put32(&page, off, in.u32());
  }
  struct Patch {
    uint32_t offset, value;
  };
  std::vector<Patch> later(in.u8() % 8);
  for (Patch& p : later) {
    p.offset = (in.u16() & 0xFFCu) % kRegisterPageBytes;
    p.value = in.u32();
  }
  const std::string rest(reinterpret_cast<const char*>(in.rest()), in.remaining());

  if (mode & 16) uioAttributes(rest);

  const int fd = ::memfd_create("ravven_fuzz_device", 0);
  if (fd < 0) return 0;
  const std::size_t ring_offset = emulatedRingOffset();
  static std::vector<uint8_t> ring;  // reused: filled whole below
  ring.resize(ring_bytes);
  fuzz::tile(reinterpret_cast<const uint8_t*>(rest.data()), rest.size(), ring.data(), ring.size());
  bool ok = writeAll(fd, page.data(), page.size(), 0) && ::ftruncate(fd, static_cast<off_t>(ring_offset + ring_bytes)) == 0 &&
            (ring.empty() || writeAll(fd, ring.data(), ring.size(), static_cast<off_t>(ring_offset)));
  if (ok) {
    FrameSourceConfig config;
    config.path = "/proc/self/fd/" + std::to_string(fd);
    config.check_id = (mode & 1) == 0;
    config.poll_interval_ms = 1;
    std::unique_ptr<FrameSource> source;
    if (mode & 8) {
      config.kind = FrameSourceKind::kDevMem;
      config.registers = {0, kRegisterPageBytes};
      // The ring window inside the file, starting at an offset the input picks (unaligned too).
      const uint64_t skip = (mode >> 5) * 8 + ((mode & 4) ? 3 : 0);
      config.buffers = {ring_offset + skip, ring_bytes > skip ? ring_bytes - skip : 0};
    } else {
      config.kind = FrameSourceKind::kFile;
    }
    const Status opened = openFrameSource(config, &source);
    say("open", opened);
    if (opened.ok()) {
      FrontEndOptions options;
      readFrontEndOptions(*source, &options);
      FrameRef ref;
      const Status st = source->waitFrame(std::chrono::milliseconds(0), &ref);
      say("waitFrame", st);
      if (st.ok()) {
        // A described frame lies inside the ring.
        if (ref.words == nullptr || ref.word_count * 8 > source->ringWindowBytes()) __builtin_trap();
        for (const Patch& p : later) writeAll(fd, &p.value, 4, p.offset);
        FpgaFrameDecoder decoder(source.get());
        FpgaFrame frame;
        say("decodeFrame", decoder.decodeFrame(ref, &frame));
        const FpgaDecoderCounters& c = decoder.counters();
        if (c.frames_decoded + c.corrupt_frames + c.overwritten_frames > 1) __builtin_trap();
      }
      // Register access at any offset: inside the window or refused.
      uint32_t v = 0;
      source->readRegister(static_cast<uint32_t>(ring_bytes), &v);
      source->writeRegister(static_cast<uint32_t>(ring_bytes) & 0xFFCu, v);
      if (mode & 2) writeFrontEndOptions(source.get(), options);
      // No new frame: a timeout, not a wait (0 ms).
      FpgaDecoderOptions dopt;
      dopt.stall_timeout_ms = 0;
      FpgaFrameDecoder next(source.get(), dopt);
      FpgaFrame frame;
      next.nextFrame(&frame);
    }
  }
  ::close(fd);
  return 0;
}
