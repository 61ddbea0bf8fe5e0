// dynamic_reconfigure configs (cfg/*.cfg) -> the core's option structs. The generated config
// classes share field names (Detector.cfg is the union of the stage files), so one template per
// stage serves the stage nodelet and the fused Detector.
//
// Real units in the configs, rounded once here to the core's fixed-point fields (binarize.h).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <type_traits>
#include <utility>

#include "ravven_tag/binarize.h"
#include "ravven_tag/decode.h"
#include "ravven_tag/detector.h"
#include "ravven_tag/fixed_point.h"
#include "ravven_tag/kirsch.h"
#include "ravven_tag/pose.h"
#include "ravven_tag/preprocess.h"
#include "ravven_tag/quads.h"
#include "ravven_tag/segmenter.h"

namespace ravven_tag {

inline long roundClamped(double v, long lo, long hi) { return std::clamp(std::lround(v), lo, hi); }

template <typename C>
PreprocessOptions preprocessFromConfig(const C& c) {
  PreprocessOptions o;
  o.gray_mode = c.gray_mode == 1 ? GrayMode::kBt601 : GrayMode::kShiftAdd;
  return o;
}

template <typename C>
KirschOptions kirschFromConfig(const C& c) {
  KirschOptions o;
  o.symmetric = c.symmetric_kirsch;
  return o;
}

// Whether a config has the threshold cap (the FPGA's has none: no register).
template <typename C, typename = void>
struct HasThresholdCap : std::false_type {};
template <typename C>
struct HasThresholdCap<C, std::void_t<decltype(std::declval<C>().threshold_cap)>> : std::true_type {};

template <typename C>
BinarizeOptions binarizeFromConfig(const C& c) {
  constexpr double kPi = 3.14159265358979323846;
  BinarizeOptions o;
  o.k_lo_q8 = static_cast<uint16_t>(roundClamped(c.k_lo * 256.0, 0, 65535));
  o.k_hi_q8 = static_cast<uint16_t>(roundClamped(c.k_hi * 256.0, 0, 65535));
  o.t_mag_q13 = static_cast<int16_t>(roundClamped(c.t_mag * kQ13One, 0, 32767));
  o.statistics_mode =
      c.statistics_mode == 0 ? StatisticsMode::kPreviousFrame : StatisticsMode::kCurrentFrame;
  o.split_polarity = c.split_polarity;
  o.orientation_gate_q13 = static_cast<int16_t>(
      roundClamped(c.orientation_gate_deg * kPi / 180.0 * kQ13One, 0, kQ13HalfPi));
  o.shadow_floor_q8 = static_cast<uint16_t>(roundClamped(c.shadow_floor * 256.0, 1, 256));
  o.contrast_floor_q8 = static_cast<uint16_t>(roundClamped(c.contrast_floor * 256.0, 1, 256));
  if constexpr (HasThresholdCap<C>::value)
    o.threshold_cap_q8 = static_cast<uint16_t>(roundClamped(c.threshold_cap * 256.0, 0, 128));
  return o;
}

template <typename C>
SegmenterOptions segmenterFromConfig(const C& c) {
  SegmenterOptions o;
  o.min_pixels = c.min_pixels;
  o.label_capacity = c.label_capacity;
  o.segment_capacity = c.segment_capacity;
  return o;
}

template <typename C>
QuadOptions quadsFromConfig(const C& c) {
  QuadOptions o;
  o.min_segment_length = c.min_segment_length;
  o.max_theta_misalignment_deg = c.max_theta_misalignment_deg;
  o.min_contrast = c.min_contrast;
  o.max_gap_fraction = c.max_gap_fraction;
  o.max_overshoot_fraction = c.max_overshoot_fraction;
  o.min_gap_px = c.min_gap_px;
  o.min_turn_deg = c.min_turn_deg;
  o.merge_angle_deg = c.merge_angle_deg;
  o.merge_gap_px = c.merge_gap_px;
  o.min_area_px2 = c.min_area_px2;
  o.refine_edges = c.refine_edges;
  o.refine_search_px = c.refine_search_px;
  o.complete_three_sides = c.complete_three_sides;
  o.max_quads = c.max_quads;
  return o;
}

template <typename C>
DecoderOptions decodeFromConfig(const C& c) {
  DecoderOptions o;
  o.max_hamming = c.max_hamming;
  o.decode_sharpening = c.decode_sharpening;
  o.min_decision_margin = c.min_decision_margin;
  o.min_white_black_diff = c.min_white_black_diff;
  o.max_border_error_fraction = c.max_border_error_fraction;
  return o;
}

template <typename C>
PoseOptions poseFromConfig(const C& c) {
  PoseOptions o;
  o.corner_sigma_px = c.corner_sigma_px;
  o.sigma_from_residual = c.sigma_from_residual;
  o.min_sigma_px = c.min_sigma_px;
  o.refine = c.pose_refine;
  o.refine_max_iterations = c.pose_refine_max_iterations;
  return o;
}

// Whether a change needs a new Detector (the decoder's tables and the pose options are fixed at
// Detector::create).
inline bool sameDecodeOptions(const DecoderOptions& a, const DecoderOptions& b) {
  return a.max_hamming == b.max_hamming && a.decode_sharpening == b.decode_sharpening &&
         a.min_decision_margin == b.min_decision_margin &&
         a.min_white_black_diff == b.min_white_black_diff &&
         a.max_border_error_fraction == b.max_border_error_fraction;
}
inline bool samePoseOptions(const PoseOptions& a, const PoseOptions& b) {
  return a.corner_sigma_px == b.corner_sigma_px && a.sigma_from_residual == b.sigma_from_residual &&
         a.min_sigma_px == b.min_sigma_px && a.refine == b.refine &&
         a.refine_max_iterations == b.refine_max_iterations;
}

// Applies `o` to `*detector`: in place (quads, and the front end when `with_front_end`) while the
// decode and pose options are unchanged, else through a new Detector, which replaces the old one
// only when it could be built. The caller reports a failure and keeps the old detector.
inline Status applyDetectorOptions(const DetectorOptions& o, bool with_front_end,
                                   std::unique_ptr<Detector>* detector) {
  if (*detector && sameDecodeOptions(o.decode, (*detector)->options().decode) &&
      samePoseOptions(o.pose, (*detector)->options().pose)) {
    Status st = with_front_end ? (*detector)->setFrontEndOptions(o.front_end) : Status::Ok();
    return st.ok() ? (*detector)->setQuadOptions(o.quads) : st;
  }
  std::unique_ptr<Detector> d;
  Status st = Detector::create(o, &d);
  if (st.ok()) *detector = std::move(d);
  return st;
}

}  // namespace ravven_tag
