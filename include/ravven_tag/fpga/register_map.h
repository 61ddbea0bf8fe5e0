// Register page of the FPGA front end (docs/design.md "FPGA backend"; thesis 4.3, Table 7.1): the
// status the CPU reads after each frame and the control registers that reconfigure stages 1-5 at
// run time. docs/register_map.md has the same map as a table. One map for the Zynq bitstream
// (AXI-Lite slave, UIO map0), its /dev/mem window and the emulated device (the first page of the
// emulator's file), so the FrameSource code that reads it is the same everywhere.
//
// Every register is 32 bits wide, little-endian, at a 4-byte aligned byte offset in a 4 KiB page.
//   0x000 .. 0x07F  status, read-only (written by the device)
//   0x080 .. 0x0FF  control, read/write (written by the CPU; the device latches them, see below)
//   0x100 .. 0x13F  buffer table, read-only: frame counter of the frame in ring buffer i
//   0x140 .. 0x1BF  stamp table, read-only (version 1.1): capture stamp of the frame in buffer i
// Offsets not listed read as 0 and ignore writes.
//
// Publication protocol (how the CPU finds a complete frame without tearing):
//   device, per frame:  BUFFER_FRAME[i] = 0  ->  write buffer i (VDMA), BUFFER_STAMP[i]  ->
//                       status counters  ->  BUFFER_FRAME[i] = n  ->  LAST_INDEX = i  ->
//                       FRAME_COUNTER = n  (-> irq)
//   each store ordered after the previous one (release); n = 1, 2, ... skipping 0 on wrap-around.
//   CPU: FRAME_COUNTER (acquire), LAST_INDEX, FRAME_COUNTER again (retry when it moved), then the
//   buffer; after using the buffer, BUFFER_FRAME[i] == n proves the device did not overwrite it
//   meanwhile (the ring gives the CPU num_buffers - 1 frame times).
//
// Configuration protocol: the device latches the control registers GRAY_MODE .. THRESHOLD_CAP_Q8 at the
// start of a frame only when CONFIG_COMMIT differs from the status register CONFIG_APPLIED; it
// then copies CONFIG_COMMIT into CONFIG_APPLIED. A set of values that does not pass the option
// checks (e.g. k_hi < k_lo) is not latched: the old configuration stays, ERROR_FLAGS gets
// kErrorBadConfig and CONFIG_APPLIED is still updated (so a CPU waiting for it never hangs). The
// CPU writes every field first and CONFIG_COMMIT last, so a frame never sees half a change.
#pragma once

#include <cstddef>
#include <cstdint>

#include "ravven_tag/front_end.h"
#include "ravven_tag/status.h"

namespace ravven_tag {
namespace fpga {

constexpr std::size_t kRegisterPageBytes = 4096;

// ---- Identification ----------------------------------------------------------------------------
constexpr uint32_t kDeviceId = 0x52565447;  // "RVTG"
constexpr uint32_t kVersionMajor = 1;       // incompatible layout changes
constexpr uint32_t kVersionMinor = 6;       // compatible additions (1: the stamp table, 2: SHADOW_FLOOR_Q8, 3: CONTRAST_FLOOR_Q8, 4: KIRSCH_MODE, 5: THRESHOLD_CAP_Q8, 6: the list layout registers)
constexpr uint32_t kVersionWord = (kVersionMajor << 16) | kVersionMinor;
constexpr uint32_t versionMajor(uint32_t version_word) { return version_word >> 16; }

// ---- Status registers (read-only) --------------------------------------------------------------
constexpr uint32_t kRegId = 0x000;
constexpr uint32_t kRegVersion = 0x004;
constexpr uint32_t kRegCapabilities = 0x008;   // kCap* bits: what the control registers may select
constexpr uint32_t kRegFrameCounter = 0x00C;   // frames published, 0 = none yet; skips 0 on wrap
constexpr uint32_t kRegLastIndex = 0x010;      // ring index of the last complete buffer
constexpr uint32_t kRegWidth = 0x014;          // pixels, 1 .. 2048
constexpr uint32_t kRegHeight = 0x018;         // lines, 1 .. 2048
constexpr uint32_t kRegStrideBytes = 0x01C;    // bytes between line starts, multiple of 8, >= 8 width
constexpr uint32_t kRegNumBuffers = 0x020;     // ring buffers, 1 .. kMaxBuffers
constexpr uint32_t kRegBufferBytes = 0x024;    // bytes between buffer starts, >= stride * height
constexpr uint32_t kRegErrorFlags = 0x028;     // kError* bits, sticky until ERROR_CLEAR
constexpr uint32_t kRegConfigApplied = 0x02C;  // the CONFIG_COMMIT value last latched
// Counters of the segment list carried in the last complete buffer (the list of the frame before
// it; the same numbers as that list's end record): 0x030 + 4 d, d = Direction.
constexpr uint32_t kRegSegmentOverflowBase = 0x030;
constexpr uint32_t kRegDroppedPixelsBase = 0x040;
constexpr uint32_t kRegSegmentCountBase = 0x050;
constexpr uint32_t kRegLabelCapacity = 0x060;    // SegmenterOptions::label_capacity (fixed)
constexpr uint32_t kRegSegmentCapacity = 0x064;  // SegmenterOptions::segment_capacity (fixed)
constexpr uint32_t kRegTimestampLo = 0x068;      // end of the last frame, device clock, ns
constexpr uint32_t kRegTimestampHi = 0x06C;
// Version 1.6: where the segment lists are (stream_format.h ListLayout). A 1.5 device reads 0
// here: layout 0, the list of frame N in the segment fields of frame N+1.
constexpr uint32_t kRegListLayout = 0x070;         // 0 in the segment fields, 1 after the pixel words
constexpr uint32_t kRegListOffsetBytes = 0x074;    // layout 1: region 0 from the buffer start, >= STRIDE * HEIGHT
constexpr uint32_t kRegListDirectionBytes = 0x078; // layout 1: bytes between the regions of d and d + 1
constexpr uint32_t kStatusBlockEnd = 0x080;

constexpr uint32_t regSegmentOverflow(int d) { return kRegSegmentOverflowBase + 4u * d; }
constexpr uint32_t regDroppedPixels(int d) { return kRegDroppedPixelsBase + 4u * d; }
constexpr uint32_t regSegmentCount(int d) { return kRegSegmentCountBase + 4u * d; }

// ---- Control registers (read/write) ------------------------------------------------------------
constexpr uint32_t kControlBlockBegin = 0x080;
constexpr uint32_t kRegControl = 0x080;        // kControl* bits
constexpr uint32_t kRegConfigCommit = 0x084;   // write a new value to latch the fields below
constexpr uint32_t kRegErrorClear = 0x088;     // write 1s: clears those ERROR_FLAGS bits
constexpr uint32_t kRegGrayMode = 0x090;       // GrayMode: 0 shift-add, 1 BT.601
constexpr uint32_t kRegKLoQ8 = 0x094;          // BinarizeOptions::k_lo_q8, u16 in bits 15..0
constexpr uint32_t kRegKHiQ8 = 0x098;          // BinarizeOptions::k_hi_q8, u16 in bits 15..0
constexpr uint32_t kRegTMagQ13 = 0x09C;        // BinarizeOptions::t_mag_q13, 0 .. 32767
constexpr uint32_t kRegStatisticsMode = 0x0A0; // StatisticsMode: 0 previous frame, 1 current
constexpr uint32_t kRegBinarizeFlags = 0x0A4;  // kBinarizeFlag* bits
constexpr uint32_t kRegOrientationGateQ13 = 0x0A8;  // 0 .. kQ13HalfPi, 0 = off
constexpr uint32_t kRegMinPixels = 0x0AC;      // SegmenterOptions::min_pixels, 0 .. 2^31 - 1
constexpr uint32_t kRegShadowFloorQ8 = 0x0B0;  // BinarizeOptions::shadow_floor_q8, 1 .. 256 (256 = off)
constexpr uint32_t kRegContrastFloorQ8 = 0x0B4;  // BinarizeOptions::contrast_floor_q8, 1 .. 256 (256 = off)
constexpr uint32_t kRegKirschMode = 0x0B8;       // KirschOptions::symmetric: 0 the thesis's |mask|, 1 symmetric
constexpr uint32_t kRegThresholdCapQ8 = 0x0BC;   // BinarizeOptions::threshold_cap_q8, 0 .. 128 (0 = off), version 1.5
constexpr uint32_t kControlBlockEnd = 0x100;

// ---- Buffer table (read-only) ------------------------------------------------------------------
constexpr int kMaxBuffers = 16;
constexpr uint32_t kRegBufferFrameBase = 0x100;
constexpr uint32_t regBufferFrame(int index) { return kRegBufferFrameBase + 4u * index; }

constexpr uint32_t kNoBuffer = 0xFFFFFFFFu;  // LAST_INDEX before the first frame

// ---- Stamp table (read-only, version 1.1) --------------------------------------------------------
// BUFFER_STAMP[i]: when the frame in buffer i was captured, ns, as a 64-bit value in two registers
// (lo at 0x140 + 8 i, hi at 0x144 + 8 i), written with the buffer, before BUFFER_FRAME[i] (so a
// reader that checks BUFFER_FRAME[i] after reading it knows the pair belongs to that frame). The
// emulator writes the camera image's header stamp (ROS time since the epoch); a bitstream writes
// the time its camera interface saw the frame start, in a clock the host can relate to its own.
// 0 = unknown: the host stamps the frame when it sees it. A version 1.0 device reads 0 here
// (unlisted offsets read as 0), so the addition is compatible.
constexpr uint32_t kRegBufferStampBase = 0x140;
constexpr uint32_t regBufferStampLo(int index) { return kRegBufferStampBase + 8u * index; }
constexpr uint32_t regBufferStampHi(int index) { return kRegBufferStampBase + 8u * index + 4u; }
constexpr uint32_t kStampTableEnd = kRegBufferStampBase + 8u * kMaxBuffers;  // 0x1C0

// ---- Bits --------------------------------------------------------------------------------------
constexpr uint32_t kControlEnable = 1u << 0;     // 0: the device writes no frames
constexpr uint32_t kControlReset = 1u << 1;      // self-clearing: forget statistics and the list
constexpr uint32_t kControlIrqEnable = 1u << 2;  // raise the interrupt after each frame

constexpr uint32_t kCapCurrentFrameStatistics = 1u << 0;  // StatisticsMode::kCurrentFrame
constexpr uint32_t kCapBt601 = 1u << 1;                   // GrayMode::kBt601
constexpr uint32_t kCapInterrupt = 1u << 2;               // frame-done interrupt wired

constexpr uint32_t kErrorSegmentOverflow = 1u << 0;  // a direction had segment_overflow > 0
constexpr uint32_t kErrorDroppedPixels = 1u << 1;    // a direction had dropped_pixels > 0
constexpr uint32_t kErrorBadConfig = 1u << 2;        // a commit was refused (old config kept)
constexpr uint32_t kErrorListTruncated = 1u << 3;    // the list did not fit the frame's fields
constexpr uint32_t kErrorWrite = 1u << 4;            // the frame-buffer write failed (VDMA)

constexpr uint32_t kBinarizeFlagSplitPolarity = 1u << 0;

// ---- FrontEndOptions <-> registers ------------------------------------------------------------
// The values of the latched control registers, one field per register.
struct FrontEndRegisters {
  uint32_t gray_mode = 0;
  uint32_t k_lo_q8 = 0;
  uint32_t k_hi_q8 = 0;
  uint32_t t_mag_q13 = 0;
  uint32_t statistics_mode = 0;
  uint32_t binarize_flags = 0;
  uint32_t orientation_gate_q13 = 0;
  uint32_t min_pixels = 0;
  uint32_t shadow_floor_q8 = 0;
  uint32_t contrast_floor_q8 = 0;
  uint32_t kirsch_mode = 0;
  uint32_t threshold_cap_q8 = 0;
  bool operator==(const FrontEndRegisters& o) const {
    return gray_mode == o.gray_mode && k_lo_q8 == o.k_lo_q8 && k_hi_q8 == o.k_hi_q8 &&
           t_mag_q13 == o.t_mag_q13 && statistics_mode == o.statistics_mode &&
           binarize_flags == o.binarize_flags && orientation_gate_q13 == o.orientation_gate_q13 &&
           min_pixels == o.min_pixels && shadow_floor_q8 == o.shadow_floor_q8 &&
           contrast_floor_q8 == o.contrast_floor_q8 && kirsch_mode == o.kirsch_mode &&
           threshold_cap_q8 == o.threshold_cap_q8;
  }
};

// (offset, field) pairs in register order, for code that copies the block.
struct FrontEndRegisterField {
  uint32_t offset;
  uint32_t FrontEndRegisters::*field;
};
constexpr FrontEndRegisterField kFrontEndRegisterFields[] = {
    {kRegGrayMode, &FrontEndRegisters::gray_mode},
    {kRegKLoQ8, &FrontEndRegisters::k_lo_q8},
    {kRegKHiQ8, &FrontEndRegisters::k_hi_q8},
    {kRegTMagQ13, &FrontEndRegisters::t_mag_q13},
    {kRegStatisticsMode, &FrontEndRegisters::statistics_mode},
    {kRegBinarizeFlags, &FrontEndRegisters::binarize_flags},
    {kRegOrientationGateQ13, &FrontEndRegisters::orientation_gate_q13},
    {kRegMinPixels, &FrontEndRegisters::min_pixels},
    {kRegShadowFloorQ8, &FrontEndRegisters::shadow_floor_q8},
    {kRegContrastFloorQ8, &FrontEndRegisters::contrast_floor_q8},
    {kRegKirschMode, &FrontEndRegisters::kirsch_mode},
    {kRegThresholdCapQ8, &FrontEndRegisters::threshold_cap_q8},
};

// Options -> registers. kInvalidArgument when an option fails checkBinarizeOptions /
// checkSegmenterOptions or has no register encoding. label_capacity and segment_capacity are
// properties of the bitstream (status registers), not written: see frontEndOptionsFromRegisters.
Status frontEndRegistersFromOptions(const FrontEndOptions& options, FrontEndRegisters* out);

// Registers -> options, with the device's fixed segmenter capacities. Every register is checked
// (enum range, reserved bits zero, field range) and the result passes the option checks; else
// kInvalidArgument naming the register. frontEndOptionsFromRegisters(frontEndRegistersFromOptions(o))
// == o for every valid o whose capacities equal the ones given.
Status frontEndOptionsFromRegisters(const FrontEndRegisters& registers, uint32_t label_capacity,
                                    uint32_t segment_capacity, FrontEndOptions* out);

// Capability bits an option set needs (kCapCurrentFrameStatistics, kCapBt601).
uint32_t requiredCapabilities(const FrontEndOptions& options);

// The options of a device after reset: the FrontEndOptions defaults, but with the hardware's
// previous-frame statistics (no frame buffer in the FPGA, thesis 4.3.4.2) and the segment
// capacity of list layout 0 (kSegmentCapacity, 2048: the results BRAM; EmulatedDevice's default
// layout). A device of list layout 1 has its own capacity (SEGMENT_CAPACITY; the RTL's and
// fpga_emulator's default kDefaultSegmentCapacity, 4096): the host takes it from the register.
FrontEndOptions deviceResetOptions();

// Frame counter after n (skips 0, which means "no frame").
constexpr uint32_t nextFrameCounter(uint32_t n) { return n == 0xFFFFFFFFu ? 1u : n + 1u; }

// ---- Access --------------------------------------------------------------------------------------
// One 32-bit load / store of a register in a mapped page, as a single access (no tearing, not
// merged or elided by the compiler: volatile) ordered with the accesses around it (acquire /
// release): a status read after FRAME_COUNTER sees what the device wrote before it. `offset` must
// be checked by the caller (FrameSource checks every one).
inline uint32_t loadRegister(const volatile uint8_t* page, uint32_t offset) {
  return __atomic_load_n(reinterpret_cast<const volatile uint32_t*>(page + offset),
                         __ATOMIC_ACQUIRE);
}
inline void storeRegister(volatile uint8_t* page, uint32_t offset, uint32_t value) {
  __atomic_store_n(reinterpret_cast<volatile uint32_t*>(page + offset), value, __ATOMIC_RELEASE);
}

}  // namespace fpga
}  // namespace ravven_tag
