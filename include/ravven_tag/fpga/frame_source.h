// FrameSource: where the FPGA front end's frames come from (docs/design.md "FPGA backend"; thesis 4.3,
// Table 7.1). One interface over the live device and its emulation, as the velodyne driver's
// `Input` over a socket and a pcap file, so CI runs the same decoding path:
//   UioFrameSource     the bitstream through a UIO device (/dev/uioN): map0 = register page,
//                      map1 = frame-buffer ring, sizes from /sys/class/uio/uioN/maps/mapM; waits
//                      on the frame-done interrupt (blocking read() on the device after poll()).
//   DevMemFrameSource  the bitstream through /dev/mem, only inside two physical windows given
//                      explicitly (register page, ring); every access is checked against them.
//   FileFrameSource    the emulated device (emulated_device.h): the same register page and ring
//                      in a memory-mapped file.
// All three poll FRAME_COUNTER as well (every poll_interval), so a lost interrupt costs latency,
// not a frame. The register page layout and the publication protocol are register_map.h.
//
// A FrameRef points into the mapped ring: valid until the device wraps around to that buffer
// again (num_buffers - 1 frame times). isCurrent(ref) tells afterwards whether it did; the decoder
// checks it after decoding, so a frame read while being overwritten is dropped, never used.
//
// Not thread-safe: one thread per FrameSource. No globals, no logging; errors are Status values.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "ravven_tag/fpga/register_map.h"
#include "ravven_tag/front_end.h"
#include "ravven_tag/image.h"
#include "ravven_tag/status.h"

namespace ravven_tag {
namespace fpga {

enum class FrameSourceKind : uint8_t { kUio, kDevMem, kFile };

// A physical address range, for /dev/mem.
struct PhysicalWindow {
  uint64_t base = 0;  // need not be page-aligned
  uint64_t size = 0;  // bytes, > 0
};

struct FrameSourceConfig {
  FrameSourceKind kind = FrameSourceKind::kFile;
  // kUio: the device, e.g. "/dev/uio0" (its file name names the sysfs entry). kDevMem: "/dev/mem"
  // (any file whose offsets are physical addresses, e.g. a test file). kFile: the emulator's file.
  std::string path;

  // ---- kUio ----
  std::string sysfs_root = "/sys/class/uio";  // where uioN/maps/mapM/{addr,size,offset} are
  int register_map = 0;                       // mapM of the register page
  int buffer_map = 1;                         // mapM of the frame-buffer ring
  // Wait on the interrupt (and set CONTROL.irq_enable at open). Off, or when the device is not a
  // character device (a test file), only FRAME_COUNTER is polled.
  bool use_interrupt = true;
  // Write 1 to the event fd after each interrupt (uio_pdrv_genirq masks the line until then).
  bool reenable_interrupt = true;
  // Test hook: an fd that behaves as the UIO device's interrupt side (read() gives a 4-byte
  // count, write() of a 4-byte 1 re-enables), e.g. one end of a socketpair. Not closed. -1: the
  // device's own fd.
  int interrupt_fd = -1;

  // ---- kDevMem ----
  PhysicalWindow registers;  // the register page (>= kRegisterWindowMin bytes)
  PhysicalWindow buffers;    // the frame-buffer ring

  // ---- all ----
  // FRAME_COUNTER polling period (also the fallback period while waiting on the interrupt), ms.
  int poll_interval_ms = 2;
  // Refuse a register page whose ID / major version is not this design's.
  bool check_id = true;
};

// The smallest register window that holds every register this code touches.
constexpr std::size_t kRegisterWindowMin = kRegBufferFrameBase + 4 * kMaxBuffers;

// One complete frame in the ring.
struct FrameRef {
  int index = -1;              // ring buffer
  uint32_t frame_counter = 0;  // FRAME_COUNTER value that published it (1, 2, ...)
  const uint64_t* words = nullptr;  // first pixel word (Table 7.1)
  std::size_t word_count = 0;       // words readable from `words`: stride_words * height
  int width = 0;
  int height = 0;
  std::ptrdiff_t stride_words = 0;  // words between line starts
  // Frames published since the previous waitFrame() that it never returned (0 on the first).
  uint32_t frames_skipped = 0;
  // Where the segment lists are (LIST_LAYOUT): 0 in the segment fields (the previous frame's),
  // 1 after the pixel words (this frame's): four regions of list_region_words 16-bit words from
  // `lists`, each for at most list_capacity records (SEGMENT_CAPACITY).
  int list_layout = 0;
  const uint16_t* lists = nullptr;
  std::size_t list_region_words = 0;
  uint32_t list_capacity = 0;

  ImageView<const uint64_t> view() const {
    return ImageView<const uint64_t>(words, width, height, stride_words);
  }
};

// Ok when [offset, offset + length) lies inside a window of window_size bytes (no overflow);
// kOutOfRange otherwise. Every register and buffer access of a FrameSource goes through it.
Status checkWindowAccess(uint64_t window_size, uint64_t offset, uint64_t length);

// The emulated device's file: the register page at offset 0, the ring at emulatedRingOffset()
// (kRegisterPageBytes rounded up to the page size, so that the file is also laid out as a UIO
// device with map0 and map1: mmap offset M * page size selects mapM).
std::size_t emulatedRingOffset();

// One sysfs map entry of a UIO device.
struct UioMap {
  uint64_t addr = 0;    // physical address
  uint64_t size = 0;    // bytes
  uint64_t offset = 0;  // start of the region within the first mapped page
};
// Reads <sysfs_root>/<uio_name>/maps/map<map>/{addr,size,offset} (hex or decimal, as the kernel
// writes them). kIoError when a file is missing, kInvalidArgument when it does not parse.
Status readUioMap(const std::string& sysfs_root, const std::string& uio_name, int map,
                  UioMap* out);

class FrameSource {
 public:
  FrameSource() = default;
  FrameSource(const FrameSource&) = delete;
  FrameSource& operator=(const FrameSource&) = delete;
  virtual ~FrameSource();

  // Maps the device. An open source is closed first. On error the source is closed.
  virtual Status open(const FrameSourceConfig& config) = 0;
  // Unmaps and closes; safe to call twice.
  void close();
  bool isOpen() const { return regs_ != nullptr; }

  // Waits up to `timeout` for a frame newer than the last one returned (the newest published one
  // on the first call, even if it was published before open) and describes it. kTimeout when none
  // came; kOutOfRange when the device's layout registers describe a buffer outside the mapped
  // ring (the frame is refused); kCorruptStream when they are not a valid layout.
  Status waitFrame(std::chrono::milliseconds timeout, FrameRef* out);
  // True while the device has not started overwriting ref's buffer.
  bool isCurrent(const FrameRef& ref) const;

  // 32-bit register access at a byte offset of the register page (4-byte aligned, inside the
  // mapped window: kOutOfRange otherwise). Writes only to the control block (0x080 .. 0x0FF).
  Status readRegister(uint32_t offset, uint32_t* value) const;
  Status writeRegister(uint32_t offset, uint32_t value);

  std::size_t registerWindowBytes() const { return regs_size_; }
  std::size_t ringWindowBytes() const { return ring_size_; }

 protected:
  // Maps [file_offset, file_offset + length) of fd_ (file_offset need not be page-aligned) and
  // records the mapping for close(); *region points at file_offset.
  Status mapRegion(uint64_t file_offset, uint64_t length, uint8_t** region);
  // Checks the register page (size, ID) and starts using the two regions.
  Status attach(uint8_t* regs, std::size_t regs_size, uint8_t* ring, std::size_t ring_size,
                const FrameSourceConfig& config);
  // Blocks up to max_wait (or returns early on a device event). Default: sleeps.
  virtual Status waitEvent(std::chrono::nanoseconds max_wait);

  int fd_ = -1;  // owned, closed by close()
  std::chrono::milliseconds poll_interval_{2};

 private:
  struct Mapping {
    void* addr = nullptr;
    std::size_t length = 0;
  };
  // (FRAME_COUNTER, LAST_INDEX) read consistently; false when the device kept moving.
  bool readPublished(uint32_t* counter, uint32_t* index) const;
  Status describe(uint32_t counter, uint32_t index, FrameRef* out) const;

  std::vector<Mapping> mappings_;
  volatile uint8_t* regs_ = nullptr;
  std::size_t regs_size_ = 0;
  const uint8_t* ring_ = nullptr;
  std::size_t ring_size_ = 0;
  uint32_t last_counter_ = 0;  // 0: nothing returned yet
};

class UioFrameSource : public FrameSource {
 public:
  ~UioFrameSource() override = default;
  Status open(const FrameSourceConfig& config) override;
  // Whether waitFrame waits on the interrupt (false: polling only).
  bool interruptsActive() const { return interrupts_; }
  // Interrupts counted since open.
  uint64_t interruptCount() const { return interrupt_count_; }

 protected:
  Status waitEvent(std::chrono::nanoseconds max_wait) override;

 private:
  int irq_fd_ = -1;  // fd_ or the config's interrupt_fd (not owned then)
  bool interrupts_ = false;
  bool reenable_ = true;
  uint64_t interrupt_count_ = 0;
};

class DevMemFrameSource : public FrameSource {
 public:
  ~DevMemFrameSource() override = default;
  Status open(const FrameSourceConfig& config) override;
};

class FileFrameSource : public FrameSource {
 public:
  ~FileFrameSource() override = default;
  Status open(const FrameSourceConfig& config) override;
};

// Makes and opens the source that config.kind names.
Status openFrameSource(const FrameSourceConfig& config, std::unique_ptr<FrameSource>* out);

// ---- Reconfiguration through the control registers ---------------------------------------------
// Writes every field of `options` and then a new CONFIG_COMMIT (register_map.h: the device latches
// them together at the start of its next frame). kInvalidArgument for options the registers cannot
// hold or the device's CAPABILITIES lack, or capacities other than the device's. *commit (may be
// null) gets the value to wait for in CONFIG_APPLIED.
Status writeFrontEndOptions(FrameSource* source, const FrontEndOptions& options,
                            uint32_t* commit = nullptr);
// The options in the control registers (as written, latched or not) with the device's capacities.
Status readFrontEndOptions(const FrameSource& source, FrontEndOptions* out);

}  // namespace fpga
}  // namespace ravven_tag
