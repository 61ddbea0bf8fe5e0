// FrontEndOptions <-> control registers of the FPGA front end (register_map.h; thesis 4.3.1,
// 4.3.4.2: the options the hardware makes reconfigurable).
#include "ravven_tag/fpga/register_map.h"

#include <string>

namespace ravven_tag {
namespace fpga {

namespace {

Status badRegister(const char* name, uint32_t value, const char* why) {
  return Status::Error(StatusCode::kInvalidArgument,
                       std::string("register ") + name + " = " + std::to_string(value) + ": " + why);
}

}  // namespace

Status frontEndRegistersFromOptions(const FrontEndOptions& options, FrontEndRegisters* out) {
  if (out == nullptr) {
    return Status::Error(StatusCode::kInvalidArgument, "frontEndRegistersFromOptions: null output");
  }
  Status st = checkBinarizeOptions(options.binarize);
  if (st.ok()) st = checkSegmenterOptions(options.segmenter);
  if (!st.ok()) return st;
  const auto gray = static_cast<uint32_t>(options.preprocess.gray_mode);
  const auto mode = static_cast<uint32_t>(options.binarize.statistics_mode);
  if (gray > static_cast<uint32_t>(GrayMode::kBt601)) {
    return Status::Error(StatusCode::kInvalidArgument, "gray_mode has no register encoding");
  }
  if (mode > static_cast<uint32_t>(StatisticsMode::kCurrentFrame)) {
    return Status::Error(StatusCode::kInvalidArgument, "statistics_mode has no register encoding");
  }
  FrontEndRegisters r;
  r.gray_mode = gray;
  r.k_lo_q8 = options.binarize.k_lo_q8;
  r.k_hi_q8 = options.binarize.k_hi_q8;
  r.t_mag_q13 = static_cast<uint32_t>(options.binarize.t_mag_q13);  // >= 0: checked above
  r.statistics_mode = mode;
  r.binarize_flags = options.binarize.split_polarity ? kBinarizeFlagSplitPolarity : 0u;
  r.orientation_gate_q13 = static_cast<uint32_t>(options.binarize.orientation_gate_q13);
  r.min_pixels = static_cast<uint32_t>(options.segmenter.min_pixels);
  r.shadow_floor_q8 = options.binarize.shadow_floor_q8;
  r.contrast_floor_q8 = options.binarize.contrast_floor_q8;
  r.kirsch_mode = options.kirsch.symmetric ? 1u : 0u;
  r.threshold_cap_q8 = options.binarize.threshold_cap_q8;  // 0 .. 128: checked above
  *out = r;
  return Status::Ok();
}

Status frontEndOptionsFromRegisters(const FrontEndRegisters& r, uint32_t label_capacity,
                                    uint32_t segment_capacity, FrontEndOptions* out) {
  if (out == nullptr) {
    return Status::Error(StatusCode::kInvalidArgument, "frontEndOptionsFromRegisters: null output");
  }
  if (r.gray_mode > static_cast<uint32_t>(GrayMode::kBt601)) {
    return badRegister("GRAY_MODE", r.gray_mode, "not 0 (shift-add) or 1 (BT.601)");
  }
  if (r.k_lo_q8 > 0xFFFFu) return badRegister("K_LO_Q8", r.k_lo_q8, "above 16 bits");
  if (r.k_hi_q8 > 0xFFFFu) return badRegister("K_HI_Q8", r.k_hi_q8, "above 16 bits");
  if (r.t_mag_q13 > 0x7FFFu) return badRegister("T_MAG_Q13", r.t_mag_q13, "above 32767");
  if (r.statistics_mode > static_cast<uint32_t>(StatisticsMode::kCurrentFrame)) {
    return badRegister("STATISTICS_MODE", r.statistics_mode, "not 0 (previous) or 1 (current)");
  }
  if ((r.binarize_flags & ~kBinarizeFlagSplitPolarity) != 0) {
    return badRegister("BINARIZE_FLAGS", r.binarize_flags, "reserved bits set");
  }
  if (r.orientation_gate_q13 > static_cast<uint32_t>(kQ13HalfPi)) {
    return badRegister("ORIENTATION_GATE_Q13", r.orientation_gate_q13, "above pi/2");
  }
  if (r.min_pixels > 0x7FFFFFFFu) return badRegister("MIN_PIXELS", r.min_pixels, "above 2^31 - 1");
  if (r.shadow_floor_q8 < 1 || r.shadow_floor_q8 > 256) {
    return badRegister("SHADOW_FLOOR_Q8", r.shadow_floor_q8, "not 1 .. 256");
  }
  if (r.contrast_floor_q8 < 1 || r.contrast_floor_q8 > 256) {
    return badRegister("CONTRAST_FLOOR_Q8", r.contrast_floor_q8, "not 1 .. 256");
  }
  if (r.kirsch_mode > 1) return badRegister("KIRSCH_MODE", r.kirsch_mode, "not 0 (thesis) or 1 (symmetric)");
  if (r.threshold_cap_q8 > 128) return badRegister("THRESHOLD_CAP_Q8", r.threshold_cap_q8, "above 128 (0.5)");
  if (label_capacity > 0x7FFFFFFFu || segment_capacity > 0x7FFFFFFFu) {
    return Status::Error(StatusCode::kInvalidArgument, "segmenter capacity above 2^31 - 1");
  }
  FrontEndOptions o;
  o.preprocess.gray_mode = static_cast<GrayMode>(r.gray_mode);
  o.binarize.k_lo_q8 = static_cast<uint16_t>(r.k_lo_q8);
  o.binarize.k_hi_q8 = static_cast<uint16_t>(r.k_hi_q8);
  o.binarize.t_mag_q13 = static_cast<int16_t>(r.t_mag_q13);
  o.binarize.statistics_mode = static_cast<StatisticsMode>(r.statistics_mode);
  o.binarize.split_polarity = (r.binarize_flags & kBinarizeFlagSplitPolarity) != 0;
  o.binarize.orientation_gate_q13 = static_cast<int16_t>(r.orientation_gate_q13);
  o.segmenter.min_pixels = static_cast<int>(r.min_pixels);
  o.binarize.shadow_floor_q8 = static_cast<uint16_t>(r.shadow_floor_q8);
  o.binarize.contrast_floor_q8 = static_cast<uint16_t>(r.contrast_floor_q8);
  o.kirsch.symmetric = r.kirsch_mode == 1;
  o.binarize.threshold_cap_q8 = static_cast<uint16_t>(r.threshold_cap_q8);
  o.segmenter.label_capacity = static_cast<int>(label_capacity);
  o.segmenter.segment_capacity = static_cast<int>(segment_capacity);
  Status st = checkBinarizeOptions(o.binarize);
  if (st.ok()) st = checkSegmenterOptions(o.segmenter);
  if (!st.ok()) return st;
  *out = o;
  return Status::Ok();
}

uint32_t requiredCapabilities(const FrontEndOptions& options) {
  uint32_t caps = 0;
  if (options.binarize.statistics_mode == StatisticsMode::kCurrentFrame) {
    caps |= kCapCurrentFrameStatistics;
  }
  if (options.preprocess.gray_mode == GrayMode::kBt601) caps |= kCapBt601;
  return caps;
}

FrontEndOptions deviceResetOptions() {
  FrontEndOptions o;
  o.binarize.statistics_mode = StatisticsMode::kPreviousFrame;
  o.segmenter.segment_capacity = kSegmentCapacity;
  return o;
}

}  // namespace fpga
}  // namespace ravven_tag
