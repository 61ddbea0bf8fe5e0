// The emulated FPGA front end (docs/design.md "FPGA backend"; thesis 4.3, Table 7.1): a memory-mapped
// file with the register page of register_map.h and a ring of frame buffers, written frame by
// frame by the bit-exact CPU model of stages 1-5 (FrontEnd) and the Table 7.1 encoder
// (stream_format.h), so that FileFrameSource + FpgaFrameDecoder run, in CI, the same path as on
// the Zynq. It behaves as the bitstream does where the CPU can see it:
//  * the control registers are latched at the start of a frame when CONFIG_COMMIT changed (and
//    refused, kErrorBadConfig, when they do not pass the option checks);
//  * frame N's buffer carries frame N's gray and Kirsch bytes and, in the segment fields, frame
//    N-1's segment list (layout 0, the results BRAM read out during the next frame), or after the
//    pixel words frame N's own lists (layout 1, EmulatedDeviceOptions::list_layout); the statistics
//    mode after reset is the hardware's previous-frame mode;
//  * publication follows register_map.h (BUFFER_FRAME, LAST_INDEX, FRAME_COUNTER, release order);
//  * CONTROL.enable = 0 writes nothing, CONTROL.reset forgets statistics and the pending list.
// Fault injection for tests: stall (frames are swallowed), bit flips in the next list, a truncated
// next list.
//
// Not thread-safe (one writer); a reader in another thread or process goes through a FrameSource.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "ravven_tag/fpga/register_map.h"
#include "ravven_tag/fpga/stream_format.h"
#include "ravven_tag/front_end.h"
#include "ravven_tag/image.h"
#include "ravven_tag/preprocess.h"
#include "ravven_tag/status.h"

namespace ravven_tag {
namespace fpga {

struct EmulatedDeviceOptions {
  // Words between line starts, >= width; 0 = width. A larger stride emulates VDMA line padding.
  int stride_words = 0;
  // CAPABILITIES register. The model can do everything the options can select; clear bits to
  // emulate a leaner bitstream.
  uint32_t capabilities = kCapCurrentFrameStatistics | kCapBt601;
  // CONTROL.enable after create(). (The bitstream resets to 0; the emulator starts streaming.)
  bool enabled = true;
  // The configuration in the control registers after create(), already latched. Its segment
  // capacity (SEGMENT_CAPACITY; default 4096, kDefaultSegmentCapacity) is what layout 1's regions
  // hold; layout 0 keeps at most kMaxStreamSegmentsPerDirection (2048) of it.
  FrontEndOptions initial = deviceResetOptions();
  // Segment records with the blob features (stream_format.h extended form), so that the back end
  // on decoded lists gives the CPU chain's detections; kBasic emulates a thesis-only bitstream.
  SegmentRecordFormat record_format = SegmentRecordFormat::kWithFeatures;
  // Where the lists go (LIST_LAYOUT, stream_format.h): kInFields, frame N's list in frame N+1's
  // segment fields (record_format as above); kAfterPixels, frame N's list after frame N's pixel
  // words, one extended list per direction in regions sized for initial.segmenter.segment_capacity
  // (1 .. kMaxListCapacity) records; record_format is then not used.
  ListLayout list_layout = ListLayout::kInFields;
};

// Where the bits of a bit-flip fault go.
enum class BitFlipTarget : uint8_t {
  // Payload bits (10..0) of the words the CRC covers (records, end record): the structure stays
  // valid, so the check word is what catches them.
  kListPayload,
  // Any of the 16 bits of any list word (records, end record, check words).
  kListAnyBit,
};

struct EmulatedFrameReport {
  bool written = false;        // false: stalled or disabled
  int index = -1;              // ring buffer written
  uint32_t frame_counter = 0;  // its publication
  bool config_latched = false;   // a new commit was taken at this frame
  bool config_rejected = false;  // ... and refused (old options kept)
  EncodeReport encode;           // the carried list, as encoded (before faults)
  std::vector<std::size_t> flipped_bits;  // faults: bit index 16 * word + bit, in list words
  std::size_t truncated_to = 0;           // faults: list words kept (0 = not truncated)
};

class EmulatedDevice {
 public:
  // Creates (or truncates) `path`, sized for `buffers` (1 .. kMaxBuffers) frames of width x height
  // (checkFrameSize), and writes the register page of a device that has published nothing yet.
  static Status create(const std::string& path, int width, int height, int buffers,
                       std::unique_ptr<EmulatedDevice>* out,
                       const EmulatedDeviceOptions& options = EmulatedDeviceOptions());
  EmulatedDevice(const EmulatedDevice&) = delete;
  EmulatedDevice& operator=(const EmulatedDevice&) = delete;
  ~EmulatedDevice();

  // One frame through the device: latch a committed configuration, run the front end on `in`
  // (width x height as created; formats as toGray()), encode with the previous frame's list, write
  // the next ring buffer, publish. Stalled or disabled: Ok, nothing written (report->written).
  // An input of the wrong size is kInvalidArgument and changes nothing. `capture_stamp_ns` goes
  // into the buffer's BUFFER_STAMP registers (register_map.h; the camera's stamp, 0 = unknown).
  Status writeFrame(ImageView<const uint8_t> in, PixelFormat format = PixelFormat::kMono8,
                    EmulatedFrameReport* report = nullptr, uint64_t capture_stamp_ns = 0);

  // The device's own view of its registers (any offset of the page; outside it reads 0 and
  // writes are ignored). The CPU side uses a FrameSource instead.
  uint32_t readRegister(uint32_t offset) const;
  void writeRegister(uint32_t offset, uint32_t value);

  // The front end's output for the last frame written (its `segments` ride in the next frame).
  const FrontEndFrame& lastFrame() const { return frame_; }
  // The options the front end runs with (the last latched configuration).
  const FrontEndOptions& activeOptions() const { return front_end_.options(); }
  const std::string& path() const { return path_; }
  int width() const { return width_; }
  int height() const { return height_; }

  // ---- Fault injection ----
  // While stalled, writeFrame swallows frames: nothing is written or published.
  void setStalled(bool stalled) { stalled_ = stalled; }
  // The next written frame gets `count` distinct bits of its segment list flipped (after the CRC
  // was computed), chosen by `seed`. count is clipped to the bits available. Layout 1: over the
  // four direction lists back to back (bit 16 w + b of their concatenation).
  void flipBitsInNextList(int count, uint64_t seed, BitFlipTarget target = BitFlipTarget::kListPayload);
  // The next written frame's list is cut after `keep_words` words (the rest idle), as a readout
  // that stopped early. keep_words >= the list's length leaves it whole.
  void truncateNextList(std::size_t keep_words);
  // After each publication with CONTROL.irq_enable set, write the interrupt count as 4 bytes to
  // `fd` (the UIO read() protocol), e.g. one end of a socketpair; -1 = none. Not owned; make it
  // non-blocking (a reader that stops reading must not stall the device).
  void setInterruptFd(int fd) { interrupt_fd_ = fd; }

 private:
  EmulatedDevice() = default;
  void latchConfiguration(EmulatedFrameReport* report);
  void applyFaults(std::size_t list_words, EmulatedFrameReport* report);
  void applyListFaults(EmulatedFrameReport* report);  // layout 1: on lists_

  std::string path_;
  int fd_ = -1;
  uint8_t* base_ = nullptr;  // the whole file, mapped
  std::size_t file_bytes_ = 0;
  volatile uint8_t* regs_ = nullptr;
  uint8_t* ring_ = nullptr;
  int width_ = 0;
  int height_ = 0;
  int stride_words_ = 0;
  int buffers_ = 0;
  std::size_t buffer_bytes_ = 0;
  uint32_t capabilities_ = 0;
  SegmentRecordFormat record_format_ = SegmentRecordFormat::kWithFeatures;
  ListLayout list_layout_ = ListLayout::kInFields;
  uint32_t list_capacity_ = 0;        // layout 1: records a direction region holds
  std::size_t list_offset_bytes_ = 0;  // layout 1: region 0 from the buffer start
  std::size_t region_bytes_ = 0;       // layout 1: bytes between regions
  std::vector<uint16_t> lists_;        // layout 1 scratch: the four lists back to back
  std::array<std::size_t, kNumDirections + 1> list_starts_{};  // where list d starts in lists_

  FrontEnd front_end_;
  FrontEndFrame frame_;
  std::array<SegmentList, kNumDirections> pending_;  // the list the next frame carries
  std::vector<uint64_t> words_;                      // scratch: one dense frame of pixel words

  bool stalled_ = false;
  int flip_count_ = 0;
  uint64_t flip_seed_ = 0;
  BitFlipTarget flip_target_ = BitFlipTarget::kListPayload;
  bool truncate_ = false;
  std::size_t truncate_keep_ = 0;
  int interrupt_fd_ = -1;
  uint32_t interrupt_count_ = 0;
};

}  // namespace fpga
}  // namespace ravven_tag
