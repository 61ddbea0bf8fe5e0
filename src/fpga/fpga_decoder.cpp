// FpgaFrameDecoder: FrameSource frames -> gray + previous frame's segment lists, with every check
// of the stream (fpga_decoder.h; thesis Table 7.1).
#include "ravven_tag/fpga/fpga_decoder.h"

#include <string>

namespace ravven_tag {
namespace fpga {

Status FpgaFrameDecoder::decodeFrame(const FrameRef& ref, FpgaFrame* out) {
  if (source_ == nullptr || out == nullptr) {
    return Status::Error(StatusCode::kInvalidArgument, "FpgaFrameDecoder: null source or output");
  }
  if (ref.words == nullptr || ref.width < 1 || ref.height < 1 || ref.stride_words < ref.width ||
      static_cast<std::size_t>(ref.height - 1) * static_cast<std::size_t>(ref.stride_words) +
              static_cast<std::size_t>(ref.width) > ref.word_count) {
    return Status::Error(StatusCode::kInvalidArgument, "FpgaFrameDecoder: frame reference does not describe a buffer");
  }
  const std::string which = "frame " + std::to_string(ref.frame_counter) + ": ";
  Status st = ref.list_layout == 1
                  ? fpga::decodeFrameAfterPixels(ref.view(), ref.lists, ref.list_region_words,
                                                 ref.list_capacity, &out->decoded)
                  : fpga::decodeFrame(ref.view(), &out->decoded);
  // The device may have started rewriting the buffer while we read it; then whatever failed or
  // passed is meaningless, so this is checked first and reported as its own cause.
  if (!source_->isCurrent(ref)) {
    ++counters_.overwritten_frames;
    return Status::Error(StatusCode::kCorruptStream, which + "buffer " + std::to_string(ref.index) +
                                                         " overwritten by the device while decoding");
  }
  if (!st.ok()) {
    if (st.code == StatusCode::kCorruptStream) ++counters_.corrupt_frames;
    return Status::Error(st.code, which + st.message);
  }
  out->frame_counter = ref.frame_counter;
  out->buffer_index = ref.index;
  out->frames_skipped = ref.frames_skipped;
  ++counters_.frames_decoded;
  return Status::Ok();
}

Status FpgaFrameDecoder::nextFrame(FpgaFrame* out) {
  if (source_ == nullptr || out == nullptr) {
    return Status::Error(StatusCode::kInvalidArgument, "FpgaFrameDecoder: null source or output");
  }
  const int timeout_ms = options_.stall_timeout_ms < 0 ? 0 : options_.stall_timeout_ms;
  FrameRef ref;
  const Status st = source_->waitFrame(std::chrono::milliseconds(timeout_ms), &ref);
  if (st.code == StatusCode::kTimeout) {
    ++counters_.stalls;
    return Status::Error(StatusCode::kTimeout,
                         "stream stalled: no new frame within " + std::to_string(timeout_ms) + " ms");
  }
  if (!st.ok()) return st;
  counters_.frames_skipped += ref.frames_skipped;
  return decodeFrame(ref, out);
}

}  // namespace fpga
}  // namespace ravven_tag
