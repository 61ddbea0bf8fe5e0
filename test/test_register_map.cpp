// Tests of the FPGA register map (register_map.h; docs/register_map.md): the layout is consistent
// (aligned, disjoint, in its block, inside the page) and FrontEndOptions <-> control registers
// round-trip for every valid option set, while every invalid register value is refused.
#include "ravven_tag/fpga/register_map.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <set>
#include <vector>

namespace ravven_tag {
namespace fpga {
namespace {

bool sameOptions(const FrontEndOptions& a, const FrontEndOptions& b) {
  return a.preprocess.gray_mode == b.preprocess.gray_mode && a.binarize.k_lo_q8 == b.binarize.k_lo_q8 &&
         a.binarize.k_hi_q8 == b.binarize.k_hi_q8 && a.binarize.t_mag_q13 == b.binarize.t_mag_q13 &&
         a.binarize.statistics_mode == b.binarize.statistics_mode &&
         a.binarize.split_polarity == b.binarize.split_polarity &&
         a.binarize.orientation_gate_q13 == b.binarize.orientation_gate_q13 &&
         a.binarize.shadow_floor_q8 == b.binarize.shadow_floor_q8 &&
         a.binarize.contrast_floor_q8 == b.binarize.contrast_floor_q8 && a.kirsch.symmetric == b.kirsch.symmetric &&
         a.binarize.threshold_cap_q8 == b.binarize.threshold_cap_q8 &&
         a.segmenter.label_capacity == b.segmenter.label_capacity &&
         a.segmenter.segment_capacity == b.segmenter.segment_capacity &&
         a.segmenter.min_pixels == b.segmenter.min_pixels;
}

FrontEndOptions randomValidOptions(std::mt19937_64& rng) {
  FrontEndOptions o;
  o.preprocess.gray_mode = static_cast<GrayMode>(rng() % 2);
  const uint16_t a = static_cast<uint16_t>(rng());
  const uint16_t b = static_cast<uint16_t>(rng());
  o.binarize.k_lo_q8 = std::min(a, b);
  o.binarize.k_hi_q8 = std::max(a, b);
  o.binarize.t_mag_q13 = static_cast<int16_t>(rng() % 32768);
  o.binarize.statistics_mode = static_cast<StatisticsMode>(rng() % 2);
  o.binarize.split_polarity = (rng() % 2) != 0;
  o.binarize.orientation_gate_q13 = static_cast<int16_t>(rng() % (kQ13HalfPi + 1));
  o.binarize.shadow_floor_q8 = static_cast<uint16_t>(1 + rng() % 256);
  o.binarize.contrast_floor_q8 = static_cast<uint16_t>(1 + rng() % 256);
  o.kirsch.symmetric = rng() % 2 == 0;
  o.binarize.threshold_cap_q8 = static_cast<uint16_t>(rng() % 2 == 0 ? 0 : rng() % 129);
  o.segmenter.min_pixels = static_cast<int>(rng() % 0x80000000ull);
  return o;
}

TEST(RegisterMap, LayoutIsAlignedDisjointAndInsideItsBlocks) {
  const std::vector<uint32_t> status = {
      kRegId, kRegVersion, kRegCapabilities, kRegFrameCounter, kRegLastIndex, kRegWidth,
      kRegHeight, kRegStrideBytes, kRegNumBuffers, kRegBufferBytes, kRegErrorFlags,
      kRegConfigApplied, kRegLabelCapacity, kRegSegmentCapacity, kRegTimestampLo,
      kRegTimestampHi, regSegmentOverflow(0), regSegmentOverflow(3), regDroppedPixels(0),
      regDroppedPixels(3), regSegmentCount(0), regSegmentCount(3)};
  std::vector<uint32_t> control = {kRegControl, kRegConfigCommit, kRegErrorClear};
  for (const auto& f : kFrontEndRegisterFields) control.push_back(f.offset);
  std::set<uint32_t> all;
  for (int d = 0; d < kNumDirections; ++d) {
    all.insert(regSegmentOverflow(d));
    all.insert(regDroppedPixels(d));
    all.insert(regSegmentCount(d));
  }
  for (uint32_t r : status) {
    EXPECT_EQ(r % 4, 0u);
    EXPECT_LT(r, kStatusBlockEnd);
    all.insert(r);
  }
  for (uint32_t r : control) {
    EXPECT_EQ(r % 4, 0u);
    EXPECT_GE(r, kControlBlockBegin);
    EXPECT_LT(r, kControlBlockEnd);
    EXPECT_TRUE(all.insert(r).second) << "register 0x" << std::hex << r << " used twice";
  }
  // 16 scalar status registers, 12 per-direction ones, the control block.
  EXPECT_EQ(all.size(), 16 + 12 + control.size());
  EXPECT_EQ(kControlBlockEnd, kRegBufferFrameBase);
  EXPECT_LE(regBufferFrame(kMaxBuffers - 1) + 4, kRegisterPageBytes);
  EXPECT_EQ(kFrontEndRegisterFields[0].offset, kRegGrayMode);
  EXPECT_EQ(versionMajor(kVersionWord), kVersionMajor);
}

TEST(RegisterMap, FrameCounterSkipsZero) {
  EXPECT_EQ(nextFrameCounter(0), 1u);
  EXPECT_EQ(nextFrameCounter(41), 42u);
  EXPECT_EQ(nextFrameCounter(0xFFFFFFFFu), 1u);
}

TEST(RegisterMap, DefaultsRoundTrip) {
  for (const FrontEndOptions& o : {FrontEndOptions(), deviceResetOptions()}) {
    FrontEndRegisters r;
    ASSERT_TRUE(frontEndRegistersFromOptions(o, &r).ok());
    EXPECT_EQ(r.k_lo_q8, 768u);
    EXPECT_EQ(r.k_hi_q8, 1792u);
    EXPECT_EQ(r.t_mag_q13, 655u);
    EXPECT_EQ(r.binarize_flags, kBinarizeFlagSplitPolarity);
    FrontEndOptions back;
    // the capacities are the device's (status registers), not fields
    ASSERT_TRUE(frontEndOptionsFromRegisters(r, kLabelCapacity, static_cast<uint32_t>(o.segmenter.segment_capacity),
                                             &back).ok());
    EXPECT_TRUE(sameOptions(o, back));
  }
  EXPECT_EQ(deviceResetOptions().binarize.statistics_mode, StatisticsMode::kPreviousFrame);
  // the library's default capacity is list layout 1's (4096); a device after reset, as the
  // default emulated device (layout 0), holds the results BRAM's 2048
  EXPECT_EQ(FrontEndOptions().segmenter.segment_capacity, kDefaultSegmentCapacity);
  EXPECT_EQ(deviceResetOptions().segmenter.segment_capacity, kSegmentCapacity);
}

TEST(RegisterMap, RandomOptionsRoundTripBothWays) {
  std::mt19937_64 rng(7);
  for (int i = 0; i < 20000; ++i) {
    FrontEndOptions o = randomValidOptions(rng);
    o.segmenter.label_capacity = 1 + static_cast<int>(rng() % 65535);
    o.segmenter.segment_capacity = static_cast<int>(rng() % 65536);
    FrontEndRegisters r;
    ASSERT_TRUE(frontEndRegistersFromOptions(o, &r).ok()) << i;
    FrontEndOptions back;
    ASSERT_TRUE(frontEndOptionsFromRegisters(r, static_cast<uint32_t>(o.segmenter.label_capacity),
                                             static_cast<uint32_t>(o.segmenter.segment_capacity), &back)
                    .ok())
        << i;
    ASSERT_TRUE(sameOptions(o, back)) << i;
    FrontEndRegisters again;
    ASSERT_TRUE(frontEndRegistersFromOptions(back, &again).ok());
    ASSERT_EQ(r, again) << i;
  }
}

TEST(RegisterMap, InvalidRegisterValuesAreRefused) {
  FrontEndRegisters good;
  ASSERT_TRUE(frontEndRegistersFromOptions(FrontEndOptions(), &good).ok());
  FrontEndOptions out;
  const FrontEndOptions sentinel = deviceResetOptions();
  struct Case {
    const char* what;
    uint32_t FrontEndRegisters::*field;
    uint32_t value;
  };
  const Case cases[] = {
      {"gray mode 2", &FrontEndRegisters::gray_mode, 2},
      {"k_lo above 16 bits", &FrontEndRegisters::k_lo_q8, 0x10000},
      {"k_hi above 16 bits", &FrontEndRegisters::k_hi_q8, 0x10300},
      {"k_hi below k_lo", &FrontEndRegisters::k_hi_q8, 100},
      {"t_mag negative as int16", &FrontEndRegisters::t_mag_q13, 0x8000},
      {"statistics mode 2", &FrontEndRegisters::statistics_mode, 2},
      {"reserved binarize flag", &FrontEndRegisters::binarize_flags, 0x3},
      {"gate above pi/2", &FrontEndRegisters::orientation_gate_q13, kQ13HalfPi + 1},
      {"min pixels above int", &FrontEndRegisters::min_pixels, 0x80000000u},
      {"shadow floor 0", &FrontEndRegisters::shadow_floor_q8, 0},
      {"shadow floor above 1", &FrontEndRegisters::shadow_floor_q8, 257},
      {"contrast floor 0", &FrontEndRegisters::contrast_floor_q8, 0},
      {"contrast floor above 1", &FrontEndRegisters::contrast_floor_q8, 257},
      {"kirsch mode 2", &FrontEndRegisters::kirsch_mode, 2},
      {"threshold cap above 0.5", &FrontEndRegisters::threshold_cap_q8, 129},
  };
  for (const Case& c : cases) {
    FrontEndRegisters r = good;
    r.*(c.field) = c.value;
    out = sentinel;
    const Status st = frontEndOptionsFromRegisters(r, kLabelCapacity, kSegmentCapacity, &out);
    EXPECT_EQ(st.code, StatusCode::kInvalidArgument) << c.what;
    EXPECT_TRUE(sameOptions(out, sentinel)) << c.what << ": output touched on error";
  }
  EXPECT_EQ(frontEndOptionsFromRegisters(good, 0, kSegmentCapacity, &out).code,
            StatusCode::kInvalidArgument);
  EXPECT_EQ(frontEndOptionsFromRegisters(good, kLabelCapacity, 70000, &out).code,
            StatusCode::kInvalidArgument);
  EXPECT_EQ(frontEndOptionsFromRegisters(good, kLabelCapacity, kSegmentCapacity, nullptr).code,
            StatusCode::kInvalidArgument);
}

TEST(RegisterMap, InvalidOptionsHaveNoRegisters) {
  FrontEndRegisters r;
  FrontEndOptions o;
  o.binarize.k_hi_q8 = 10;
  o.binarize.k_lo_q8 = 20;
  EXPECT_EQ(frontEndRegistersFromOptions(o, &r).code, StatusCode::kInvalidArgument);
  o = FrontEndOptions();
  o.binarize.t_mag_q13 = -1;
  EXPECT_EQ(frontEndRegistersFromOptions(o, &r).code, StatusCode::kInvalidArgument);
  o = FrontEndOptions();
  o.segmenter.min_pixels = -3;
  EXPECT_EQ(frontEndRegistersFromOptions(o, &r).code, StatusCode::kInvalidArgument);
  o = FrontEndOptions();
  o.preprocess.gray_mode = static_cast<GrayMode>(9);
  EXPECT_EQ(frontEndRegistersFromOptions(o, &r).code, StatusCode::kInvalidArgument);
  o = FrontEndOptions();
  o.binarize.threshold_cap_q8 = 129;
  EXPECT_EQ(frontEndRegistersFromOptions(o, &r).code, StatusCode::kInvalidArgument);
  o.binarize.threshold_cap_q8 = 61;  // the cap of cluttered frames (0.24) has a register
  ASSERT_TRUE(frontEndRegistersFromOptions(o, &r).ok());
  EXPECT_EQ(r.threshold_cap_q8, 61u);
  EXPECT_EQ(frontEndRegistersFromOptions(FrontEndOptions(), nullptr).code, StatusCode::kInvalidArgument);
}

TEST(RegisterMap, RequiredCapabilities) {
  FrontEndOptions o = deviceResetOptions();
  EXPECT_EQ(requiredCapabilities(o), 0u);
  o.binarize.statistics_mode = StatisticsMode::kCurrentFrame;
  EXPECT_EQ(requiredCapabilities(o), kCapCurrentFrameStatistics);
  o.preprocess.gray_mode = GrayMode::kBt601;
  EXPECT_EQ(requiredCapabilities(o), kCapCurrentFrameStatistics | kCapBt601);
}

TEST(RegisterMap, LoadStoreIsOneWordLittleEndianInPlace) {
  alignas(8) uint8_t page[16] = {};
  storeRegister(page, 4, 0x11223344u);
  EXPECT_EQ(page[4], 0x44);
  EXPECT_EQ(page[7], 0x11);
  EXPECT_EQ(page[3], 0);
  EXPECT_EQ(page[8], 0);
  EXPECT_EQ(loadRegister(page, 4), 0x11223344u);
}

}  // namespace
}  // namespace fpga
}  // namespace ravven_tag
