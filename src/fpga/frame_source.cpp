// FrameSource and its three sources (frame_source.h; docs/design.md "FPGA backend"). POSIX only:
// open / mmap / poll / read; no ROS, no OpenCV, no logging.
#include "ravven_tag/fpga/frame_source.h"
#include "ravven_tag/fpga/stream_format.h"

#include <fcntl.h>
#include <poll.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <thread>

namespace ravven_tag {
namespace fpga {

namespace {

Status ioError(const std::string& what) {
  return Status::Error(StatusCode::kIoError, what + ": " + std::strerror(errno));
}

std::size_t pageSize() {
  const long p = sysconf(_SC_PAGESIZE);
  return p > 0 ? static_cast<std::size_t>(p) : 4096u;
}

std::string hex(uint64_t v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "0x%llx", static_cast<unsigned long long>(v));
  return buf;
}

// Reads one sysfs attribute: a single unsigned number, "0x..." or decimal.
Status readSysfsNumber(const std::string& path, uint64_t* out) {
  std::ifstream in(path);
  if (!in) {
    errno = ENOENT;
    return ioError("cannot read " + path);
  }
  std::string text;
  std::getline(in, text);
  while (!text.empty() && (text.back() == '\n' || text.back() == ' ' || text.back() == '\r')) {
    text.pop_back();
  }
  if (text.empty() || text[0] == '-') {
    return Status::Error(StatusCode::kInvalidArgument, path + ": not a number: '" + text + "'");
  }
  char* end = nullptr;
  errno = 0;
  const unsigned long long v = std::strtoull(text.c_str(), &end, 0);
  if (errno != 0 || end == text.c_str() || *end != '\0') {
    return Status::Error(StatusCode::kInvalidArgument, path + ": not a number: '" + text + "'");
  }
  *out = v;
  return Status::Ok();
}

std::string baseName(const std::string& path) {
  const std::size_t slash = path.find_last_of('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

// write() of one 4-byte word that cannot raise SIGPIPE when the fd is a socket whose peer is gone
// (the test hook); a UIO device is no socket and gets a plain write().
bool writeWord(int fd, int32_t value) {
  ssize_t n = ::send(fd, &value, sizeof(value), MSG_NOSIGNAL | MSG_DONTWAIT);
  if (n < 0 && errno == ENOTSOCK) n = ::write(fd, &value, sizeof(value));
  return n == static_cast<ssize_t>(sizeof(value));
}

Status openDevice(const std::string& path, int flags, int* fd) {
  if (path.empty()) return Status::Error(StatusCode::kInvalidArgument, "frame source: empty path");
  *fd = ::open(path.c_str(), flags | O_CLOEXEC);
  if (*fd < 0) return ioError("cannot open " + path);
  return Status::Ok();
}

}  // namespace

Status checkWindowAccess(uint64_t window_size, uint64_t offset, uint64_t length) {
  if (offset > window_size || length > window_size - offset) {
    return Status::Error(StatusCode::kOutOfRange,
                         "access [" + hex(offset) + ", +" + hex(length) +
                             ") outside the window of " + hex(window_size) + " bytes");
  }
  return Status::Ok();
}

std::size_t emulatedRingOffset() {
  const std::size_t p = pageSize();
  return (kRegisterPageBytes + p - 1) / p * p;
}

Status readUioMap(const std::string& sysfs_root, const std::string& uio_name, int map,
                  UioMap* out) {
  if (out == nullptr || map < 0) {
    return Status::Error(StatusCode::kInvalidArgument, "readUioMap: bad argument");
  }
  const std::string dir = sysfs_root + "/" + uio_name + "/maps/map" + std::to_string(map) + "/";
  UioMap m;
  Status st = readSysfsNumber(dir + "addr", &m.addr);
  if (st.ok()) st = readSysfsNumber(dir + "size", &m.size);
  if (!st.ok()) return st;
  // Older kernels have no "offset" attribute: the region then starts at the page.
  std::ifstream probe(dir + "offset");
  if (probe) {
    st = readSysfsNumber(dir + "offset", &m.offset);
    if (!st.ok()) return st;
  }
  if (m.size == 0) return Status::Error(StatusCode::kInvalidArgument, dir + "size: 0");
  *out = m;
  return Status::Ok();
}

// ---- FrameSource -------------------------------------------------------------------------------

FrameSource::~FrameSource() { close(); }

void FrameSource::close() {
  for (const Mapping& m : mappings_) ::munmap(m.addr, m.length);
  mappings_.clear();
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  regs_ = nullptr;
  regs_size_ = 0;
  ring_ = nullptr;
  ring_size_ = 0;
  last_counter_ = 0;
}

Status FrameSource::mapRegion(uint64_t file_offset, uint64_t length, uint8_t** region) {
  if (length == 0) return Status::Error(StatusCode::kInvalidArgument, "mapRegion: empty region");
  const uint64_t page = pageSize();
  const uint64_t aligned = file_offset / page * page;
  const uint64_t delta = file_offset - aligned;
  if (length > UINT64_MAX - delta || length + delta > SIZE_MAX ||
      aligned > static_cast<uint64_t>(INT64_MAX)) {
    return Status::Error(StatusCode::kOutOfRange, "mapRegion: region too large");
  }
  const std::size_t map_len = static_cast<std::size_t>(length + delta);
  void* p = ::mmap(nullptr, map_len, PROT_READ | PROT_WRITE, MAP_SHARED, fd_,
                   static_cast<off_t>(aligned));
  if (p == MAP_FAILED) return ioError("mmap of " + hex(length) + " bytes at " + hex(file_offset));
  mappings_.push_back(Mapping{p, map_len});
  *region = static_cast<uint8_t*>(p) + delta;
  return Status::Ok();
}

Status FrameSource::attach(uint8_t* regs, std::size_t regs_size, uint8_t* ring,
                           std::size_t ring_size, const FrameSourceConfig& config) {
  if (regs_size < kRegisterWindowMin) {
    return Status::Error(StatusCode::kOutOfRange,
                         "register window of " + hex(regs_size) + " bytes, below the " +
                             hex(kRegisterWindowMin) + " the register map needs");
  }
  if ((reinterpret_cast<uintptr_t>(regs) & 3u) != 0 ||
      (reinterpret_cast<uintptr_t>(ring) & 7u) != 0) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "register page not 4-byte or ring not 8-byte aligned");
  }
  if (config.poll_interval_ms < 1) {
    return Status::Error(StatusCode::kInvalidArgument, "poll_interval_ms must be >= 1");
  }
  if (config.check_id) {
    const uint32_t id = loadRegister(regs, kRegId);
    const uint32_t version = loadRegister(regs, kRegVersion);
    if (id != kDeviceId || versionMajor(version) != kVersionMajor) {
      return Status::Error(StatusCode::kInvalidArgument,
                           "no ravven_tag front end here: ID " + hex(id) + ", version " +
                               hex(version) + " (want " + hex(kDeviceId) + ", major " +
                               std::to_string(kVersionMajor) + ")");
    }
  }
  regs_ = regs;
  regs_size_ = regs_size;
  ring_ = ring;
  ring_size_ = ring_size;
  poll_interval_ = std::chrono::milliseconds(config.poll_interval_ms);
  last_counter_ = 0;
  return Status::Ok();
}

Status FrameSource::readRegister(uint32_t offset, uint32_t* value) const {
  if (value == nullptr) return Status::Error(StatusCode::kInvalidArgument, "readRegister: null");
  if (!isOpen()) return Status::Error(StatusCode::kInvalidArgument, "frame source not open");
  if ((offset & 3u) != 0) {
    return Status::Error(StatusCode::kOutOfRange, "register offset " + hex(offset) + " not aligned");
  }
  const Status st = checkWindowAccess(regs_size_, offset, 4);
  if (!st.ok()) return st;
  *value = loadRegister(regs_, offset);
  return Status::Ok();
}

Status FrameSource::writeRegister(uint32_t offset, uint32_t value) {
  if (!isOpen()) return Status::Error(StatusCode::kInvalidArgument, "frame source not open");
  if ((offset & 3u) != 0) {
    return Status::Error(StatusCode::kOutOfRange, "register offset " + hex(offset) + " not aligned");
  }
  if (offset < kControlBlockBegin || offset >= kControlBlockEnd) {
    return Status::Error(StatusCode::kOutOfRange,
                         "register " + hex(offset) + " is not a control register (0x80 .. 0xFC)");
  }
  const Status st = checkWindowAccess(regs_size_, offset, 4);
  if (!st.ok()) return st;
  storeRegister(regs_, offset, value);
  return Status::Ok();
}

bool FrameSource::readPublished(uint32_t* counter, uint32_t* index) const {
  // FRAME_COUNTER is written last by the device; reading it before and after LAST_INDEX and
  // retrying when it moved gives a pair from one publication.
  for (int attempt = 0; attempt < 8; ++attempt) {
    const uint32_t c1 = loadRegister(regs_, kRegFrameCounter);
    const uint32_t i = loadRegister(regs_, kRegLastIndex);
    const uint32_t c2 = loadRegister(regs_, kRegFrameCounter);
    if (c1 == c2) {
      *counter = c1;
      *index = i;
      return true;
    }
  }
  return false;
}

Status FrameSource::describe(uint32_t counter, uint32_t index, FrameRef* out) const {
  const uint32_t width = loadRegister(regs_, kRegWidth);
  const uint32_t height = loadRegister(regs_, kRegHeight);
  const uint32_t stride = loadRegister(regs_, kRegStrideBytes);
  const uint32_t nbuf = loadRegister(regs_, kRegNumBuffers);
  const uint32_t buffer_bytes = loadRegister(regs_, kRegBufferBytes);
  const auto bad = [](const std::string& what) {
    return Status::Error(StatusCode::kCorruptStream, "register page: " + what);
  };
  if (width < 1 || width > static_cast<uint32_t>(kMaxImageWidth) || height < 1 ||
      height > static_cast<uint32_t>(kMaxImageHeight)) {
    return bad("frame size " + std::to_string(width) + "x" + std::to_string(height));
  }
  if (stride % 8 != 0 || stride < 8u * width) {
    return bad("stride " + std::to_string(stride) + " bytes for width " + std::to_string(width));
  }
  if (nbuf < 1 || nbuf > static_cast<uint32_t>(kMaxBuffers) || index >= nbuf) {
    return bad("buffer " + std::to_string(index) + " of " + std::to_string(nbuf));
  }
  const uint64_t frame_bytes = static_cast<uint64_t>(stride) * height;
  if (buffer_bytes % 8 != 0 || buffer_bytes < frame_bytes) {
    return bad("buffer size " + std::to_string(buffer_bytes) + " below a frame");
  }
  // The whole ring the device claims must lie in the mapped window, not only this buffer: a
  // layout that points anywhere else is refused before any pixel is read.
  Status st = checkWindowAccess(ring_size_, 0, static_cast<uint64_t>(buffer_bytes) * nbuf);
  if (st.ok()) st = checkWindowAccess(ring_size_, static_cast<uint64_t>(buffer_bytes) * index, frame_bytes);
  if (!st.ok()) return Status::Error(st.code, "frame-buffer ring: " + st.message);
  FrameRef r;
  const uint32_t layout = loadRegister(regs_, kRegListLayout);
  if (layout > 1) return bad("LIST_LAYOUT " + std::to_string(layout));
  if (layout == 1) {
    // The four list regions after the pixel words, inside this buffer.
    const uint32_t list_offset = loadRegister(regs_, kRegListOffsetBytes);
    const uint32_t region_bytes = loadRegister(regs_, kRegListDirectionBytes);
    const uint32_t capacity = loadRegister(regs_, kRegSegmentCapacity);
    if (capacity < 1 || capacity > kMaxListCapacity) {
      return bad("SEGMENT_CAPACITY " + std::to_string(capacity) + " for lists after the pixel words");
    }
    if (list_offset % 8 != 0 || list_offset < frame_bytes || region_bytes % 8 != 0 ||
        region_bytes < directionRegionBytes(capacity) ||
        static_cast<uint64_t>(list_offset) + 4ull * region_bytes > buffer_bytes) {
      return bad("list regions at " + std::to_string(list_offset) + ", " + std::to_string(region_bytes) +
                 " bytes each (capacity " + std::to_string(capacity) + "), in a buffer of " +
                 std::to_string(buffer_bytes) + " bytes after " + std::to_string(frame_bytes) +
                 " bytes of pixel words");
    }
    st = checkWindowAccess(ring_size_, static_cast<uint64_t>(buffer_bytes) * index + list_offset,
                           4ull * region_bytes);
    if (!st.ok()) return Status::Error(st.code, "frame-buffer ring: " + st.message);
    r.list_layout = 1;
    r.lists = reinterpret_cast<const uint16_t*>(ring_ + static_cast<std::size_t>(buffer_bytes) * index + list_offset);
    r.list_region_words = region_bytes / 2;
    r.list_capacity = capacity;
  }
  r.index = static_cast<int>(index);
  r.frame_counter = counter;
  r.words = reinterpret_cast<const uint64_t*>(ring_ + static_cast<std::size_t>(buffer_bytes) * index);
  r.word_count = static_cast<std::size_t>(frame_bytes / 8);
  r.width = static_cast<int>(width);
  r.height = static_cast<int>(height);
  r.stride_words = static_cast<std::ptrdiff_t>(stride / 8);
  *out = r;
  return Status::Ok();
}

Status FrameSource::waitFrame(std::chrono::milliseconds timeout, FrameRef* out) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "waitFrame: null output");
  if (!isOpen()) return Status::Error(StatusCode::kInvalidArgument, "frame source not open");
  using Clock = std::chrono::steady_clock;
  if (timeout.count() < 0) timeout = std::chrono::milliseconds(0);
  const Clock::time_point deadline = Clock::now() + timeout;
  for (;;) {
    uint32_t counter = 0, index = 0;
    if (readPublished(&counter, &index) && counter != 0 && counter != last_counter_) {
      // A buffer whose table entry does not name this frame is being rewritten (the device went
      // around the ring since it published): not complete, wait for the next publication.
      const bool in_table = index < static_cast<uint32_t>(kMaxBuffers);
      if (in_table && loadRegister(regs_, regBufferFrame(static_cast<int>(index))) == counter) {
        const uint32_t previous = last_counter_;
        last_counter_ = counter;
        const Status st = describe(counter, index, out);
        if (!st.ok()) return st;
        out->frames_skipped = previous == 0 ? 0u : counter - previous - 1u - (counter < previous ? 1u : 0u);
        return Status::Ok();
      }
      if (!in_table) {
        last_counter_ = counter;
        return Status::Error(StatusCode::kCorruptStream,
                             "register page: LAST_INDEX " + std::to_string(index));
      }
    }
    const Clock::time_point now = Clock::now();
    if (now >= deadline) {
      return Status::Error(StatusCode::kTimeout,
                           "no new frame within " + std::to_string(timeout.count()) + " ms");
    }
    const auto remaining = std::chrono::duration_cast<std::chrono::nanoseconds>(deadline - now);
    const Status st = waitEvent(std::min<std::chrono::nanoseconds>(remaining, poll_interval_));
    if (!st.ok()) return st;
  }
}

bool FrameSource::isCurrent(const FrameRef& ref) const {
  if (!isOpen() || ref.index < 0 || ref.index >= kMaxBuffers || ref.frame_counter == 0) return false;
  return loadRegister(regs_, regBufferFrame(ref.index)) == ref.frame_counter;
}

Status FrameSource::waitEvent(std::chrono::nanoseconds max_wait) {
  std::this_thread::sleep_for(max_wait);
  return Status::Ok();
}

// ---- UioFrameSource ----------------------------------------------------------------------------

Status UioFrameSource::open(const FrameSourceConfig& config) {
  close();
  irq_fd_ = -1;
  interrupts_ = false;
  interrupt_count_ = 0;
  reenable_ = config.reenable_interrupt;
  if (config.register_map < 0 || config.buffer_map < 0 || config.register_map == config.buffer_map) {
    return Status::Error(StatusCode::kInvalidArgument, "uio: register_map and buffer_map must differ");
  }
  const std::string name = baseName(config.path);
  UioMap regs_map, ring_map;
  Status st = readUioMap(config.sysfs_root, name, config.register_map, &regs_map);
  if (st.ok()) st = readUioMap(config.sysfs_root, name, config.buffer_map, &ring_map);
  if (!st.ok()) return st;
  st = openDevice(config.path, O_RDWR, &fd_);
  if (!st.ok()) return st;
  // UIO selects map M by the mmap offset M * page size; the region starts `offset` bytes into
  // that page (a physical address that is not page-aligned).
  const uint64_t page = pageSize();
  uint8_t* regs = nullptr;
  uint8_t* ring = nullptr;
  st = mapRegion(page * static_cast<uint64_t>(config.register_map), regs_map.offset + regs_map.size, &regs);
  if (st.ok()) st = mapRegion(page * static_cast<uint64_t>(config.buffer_map), ring_map.offset + ring_map.size, &ring);
  if (st.ok()) {
    st = attach(regs + regs_map.offset, static_cast<std::size_t>(regs_map.size),
                ring + ring_map.offset, static_cast<std::size_t>(ring_map.size), config);
  }
  if (!st.ok()) {
    close();
    return st;
  }
  if (config.use_interrupt) {
    if (config.interrupt_fd >= 0) {
      irq_fd_ = config.interrupt_fd;
      interrupts_ = true;
    } else {
      // A regular file (a test, the emulator's file) always polls readable and reads register
      // bytes: there is no interrupt to wait on, so poll the counter only.
      struct stat sb;
      if (::fstat(fd_, &sb) == 0 && S_ISCHR(sb.st_mode)) {
        irq_fd_ = fd_;
        interrupts_ = true;
      }
    }
  }
  if (interrupts_) {
    uint32_t control = 0;
    if (readRegister(kRegControl, &control).ok()) writeRegister(kRegControl, control | kControlIrqEnable);
    if (reenable_ && !writeWord(irq_fd_, 1)) interrupts_ = false;
  }
  return Status::Ok();
}

Status UioFrameSource::waitEvent(std::chrono::nanoseconds max_wait) {
  if (!interrupts_) return FrameSource::waitEvent(max_wait);
  // poll() takes milliseconds: round up so a short remainder does not spin.
  const int ms = static_cast<int>((max_wait.count() + 999999) / 1000000);
  struct pollfd pfd;
  pfd.fd = irq_fd_;
  pfd.events = POLLIN;
  pfd.revents = 0;
  const int n = ::poll(&pfd, 1, ms);
  if (n < 0) {
    if (errno == EINTR) return Status::Ok();
    return ioError("poll on the uio interrupt");
  }
  if (n == 0) return Status::Ok();
  if ((pfd.revents & (POLLERR | POLLHUP | POLLNVAL)) != 0 && (pfd.revents & POLLIN) == 0) {
    // The interrupt side went away: keep running on counter polling.
    interrupts_ = false;
    return Status::Ok();
  }
  uint32_t count = 0;
  const ssize_t got = ::read(irq_fd_, &count, sizeof(count));
  if (got != static_cast<ssize_t>(sizeof(count))) {
    interrupts_ = false;
    return Status::Ok();
  }
  ++interrupt_count_;
  if (reenable_ && !writeWord(irq_fd_, 1)) interrupts_ = false;
  return Status::Ok();
}

// ---- DevMemFrameSource -------------------------------------------------------------------------

Status DevMemFrameSource::open(const FrameSourceConfig& config) {
  close();
  const auto checkWindow = [](const PhysicalWindow& w, const char* name) {
    if (w.size == 0) {
      return Status::Error(StatusCode::kInvalidArgument,
                           std::string("devmem: the ") + name + " window is not configured");
    }
    if (w.base > UINT64_MAX - w.size) {
      return Status::Error(StatusCode::kOutOfRange, std::string("devmem: ") + name + " window wraps");
    }
    return Status::Ok();
  };
  Status st = checkWindow(config.registers, "register");
  if (st.ok()) st = checkWindow(config.buffers, "frame-buffer");
  if (!st.ok()) return st;
  const uint64_t r0 = config.registers.base, r1 = r0 + config.registers.size;
  const uint64_t b0 = config.buffers.base, b1 = b0 + config.buffers.size;
  if (r0 < b1 && b0 < r1) {
    return Status::Error(StatusCode::kInvalidArgument, "devmem: register and ring windows overlap");
  }
  st = openDevice(config.path.empty() ? std::string("/dev/mem") : config.path, O_RDWR | O_SYNC, &fd_);
  if (!st.ok()) return st;
  uint8_t* regs = nullptr;
  uint8_t* ring = nullptr;
  st = mapRegion(config.registers.base, config.registers.size, &regs);
  if (st.ok()) st = mapRegion(config.buffers.base, config.buffers.size, &ring);
  if (st.ok()) {
    st = attach(regs, static_cast<std::size_t>(config.registers.size), ring,
                static_cast<std::size_t>(config.buffers.size), config);
  }
  if (!st.ok()) close();
  return st;
}

// ---- FileFrameSource ---------------------------------------------------------------------------

Status FileFrameSource::open(const FrameSourceConfig& config) {
  close();
  Status st = openDevice(config.path, O_RDWR, &fd_);
  if (!st.ok()) return st;
  struct stat sb;
  if (::fstat(fd_, &sb) != 0) {
    st = ioError("fstat " + config.path);
    close();
    return st;
  }
  const uint64_t file_size = static_cast<uint64_t>(sb.st_size);
  const uint64_t ring_offset = emulatedRingOffset();
  if (file_size <= ring_offset) {
    close();
    return Status::Error(StatusCode::kOutOfRange,
                         config.path + ": " + std::to_string(file_size) +
                             " bytes, too small for a register page and a ring");
  }
  uint8_t* regs = nullptr;
  uint8_t* ring = nullptr;
  st = mapRegion(0, kRegisterPageBytes, &regs);
  if (st.ok()) st = mapRegion(ring_offset, file_size - ring_offset, &ring);
  if (st.ok()) {
    st = attach(regs, kRegisterPageBytes, ring, static_cast<std::size_t>(file_size - ring_offset), config);
  }
  if (!st.ok()) close();
  return st;
}

Status openFrameSource(const FrameSourceConfig& config, std::unique_ptr<FrameSource>* out) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "openFrameSource: null output");
  std::unique_ptr<FrameSource> s;
  switch (config.kind) {
    case FrameSourceKind::kUio: s.reset(new UioFrameSource()); break;
    case FrameSourceKind::kDevMem: s.reset(new DevMemFrameSource()); break;
    case FrameSourceKind::kFile: s.reset(new FileFrameSource()); break;
    default: return Status::Error(StatusCode::kInvalidArgument, "openFrameSource: unknown kind");
  }
  const Status st = s->open(config);
  if (!st.ok()) return st;
  *out = std::move(s);
  return Status::Ok();
}

// ---- Reconfiguration ---------------------------------------------------------------------------

Status writeFrontEndOptions(FrameSource* source, const FrontEndOptions& options, uint32_t* commit) {
  if (source == nullptr) return Status::Error(StatusCode::kInvalidArgument, "writeFrontEndOptions: null");
  FrontEndRegisters regs;
  Status st = frontEndRegistersFromOptions(options, &regs);
  if (!st.ok()) return st;
  uint32_t caps = 0, label_cap = 0, segment_cap = 0, applied = 0, committed = 0;
  st = source->readRegister(kRegCapabilities, &caps);
  if (st.ok()) st = source->readRegister(kRegLabelCapacity, &label_cap);
  if (st.ok()) st = source->readRegister(kRegSegmentCapacity, &segment_cap);
  if (st.ok()) st = source->readRegister(kRegConfigApplied, &applied);
  if (st.ok()) st = source->readRegister(kRegConfigCommit, &committed);
  if (!st.ok()) return st;
  const uint32_t missing = requiredCapabilities(options) & ~caps;
  if (missing != 0) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "the device lacks capabilities " + hex(missing) + " these options need");
  }
  if (static_cast<uint32_t>(options.segmenter.label_capacity) != label_cap ||
      static_cast<uint32_t>(options.segmenter.segment_capacity) != segment_cap) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "segmenter capacities are fixed by the device: labels " +
                             std::to_string(label_cap) + ", segments " + std::to_string(segment_cap));
  }
  for (const FrontEndRegisterField& f : kFrontEndRegisterFields) {
    st = source->writeRegister(f.offset, regs.*(f.field));
    if (!st.ok()) return st;
  }
  uint32_t next = committed + 1u;
  if (next == applied) ++next;  // must differ from CONFIG_APPLIED to be latched
  st = source->writeRegister(kRegConfigCommit, next);
  if (!st.ok()) return st;
  if (commit != nullptr) *commit = next;
  return Status::Ok();
}

Status readFrontEndOptions(const FrameSource& source, FrontEndOptions* out) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "readFrontEndOptions: null");
  FrontEndRegisters regs;
  Status st;
  for (const FrontEndRegisterField& f : kFrontEndRegisterFields) {
    st = source.readRegister(f.offset, &(regs.*(f.field)));
    if (!st.ok()) return st;
  }
  uint32_t label_cap = 0, segment_cap = 0;
  st = source.readRegister(kRegLabelCapacity, &label_cap);
  if (st.ok()) st = source.readRegister(kRegSegmentCapacity, &segment_cap);
  if (!st.ok()) return st;
  return frontEndOptionsFromRegisters(regs, label_cap, segment_cap, out);
}

}  // namespace fpga
}  // namespace ravven_tag
