// FpgaFrameDecoder: the CPU side of the FPGA front end (docs/design.md "FPGA backend"; thesis
// Table 7.1): takes the frames of a FrameSource, unpacks the Table 7.1 words (stream_format.h
// decodeFrame) into the gray image and the segment lists of the previous frame, and turns every
// way a stream can go wrong into a status value and a counter, never into a wrong frame:
//   kCorruptStream  the frame failed a check (reserved byte, segment-list structure, check word,
//                   counts, coordinates) or was overwritten by the device while it was being
//                   decoded: the frame is dropped and counted;
//   kTimeout        no new frame within stall_timeout (a stalled device or a dead VDMA);
//   other codes     as the FrameSource reports them (a layout outside the mapped ring, ...).
// The caller (the FpgaFrontend nodelet) reports these in diagnostics and may fail over to the CPU
// chain. ROS-free; one decoder per thread; its buffers are reused frame to frame.
#pragma once

#include <chrono>
#include <cstdint>

#include "ravven_tag/fpga/frame_source.h"
#include "ravven_tag/fpga/stream_format.h"
#include "ravven_tag/status.h"

namespace ravven_tag {
namespace fpga {

struct FpgaDecoderOptions {
  // nextFrame() reports a stall (kTimeout) when no new frame arrives within this time, ms (>= 0).
  // At 60 FPS a frame takes 17 ms; the default allows a few lost frames first.
  int stall_timeout_ms = 200;
};

struct FpgaDecoderCounters {
  uint64_t frames_decoded = 0;      // returned Ok
  uint64_t corrupt_frames = 0;      // dropped: a failed check
  uint64_t overwritten_frames = 0;  // dropped: the device reused the buffer while decoding
  uint64_t stalls = 0;              // nextFrame() timeouts
  uint64_t frames_skipped = 0;      // published but never seen (the reader was too slow)
};

struct FpgaFrame {
  DecodedFrame decoded;        // gray, Kirsch bytes, and `segments`: the PREVIOUS frame's lists
  uint32_t frame_counter = 0;  // FRAME_COUNTER of this frame (its lists: frame_counter - 1)
  int buffer_index = -1;
  uint32_t frames_skipped = 0;  // before this one
};

class FpgaFrameDecoder {
 public:
  // `source` must outlive the decoder (not owned); null gives kInvalidArgument from every call.
  explicit FpgaFrameDecoder(FrameSource* source, const FpgaDecoderOptions& options = FpgaDecoderOptions())
      : source_(source), options_(options) {}

  // Decodes the frame `ref` (from source->waitFrame) into *out, then checks that the device did
  // not overwrite the buffer meanwhile. On error *out is unspecified but valid.
  Status decodeFrame(const FrameRef& ref, FpgaFrame* out);
  // Waits (stall_timeout_ms) for the next frame and decodes it.
  Status nextFrame(FpgaFrame* out);

  const FpgaDecoderCounters& counters() const { return counters_; }
  const FpgaDecoderOptions& options() const { return options_; }

 private:
  FrameSource* source_;
  FpgaDecoderOptions options_;
  FpgaDecoderCounters counters_;
};

}  // namespace fpga
}  // namespace ravven_tag
