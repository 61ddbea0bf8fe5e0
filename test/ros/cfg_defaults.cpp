// rostest cfg_defaults (cfg_defaults.test): the defaults of every dynamic_reconfigure config
// (declared once in cfg/ravven_params.py) against the core's C++ defaults, through the same
// conversions the nodelets use (nodelets/common/config_options.h): the stage configs and the
// fused Detector's against the default option structs, FpgaFrontend's against the device's reset
// values (fpga::deviceResetOptions). A default changed on one side only fails here.
#include <gtest/gtest.h>
#include <ros/ros.h>

#include "common/config_options.h"
#include "ravven_tag/DetectorConfig.h"
#include "ravven_tag/FpgaFrontendConfig.h"
#include "ravven_tag/KirschBinarizeConfig.h"
#include "ravven_tag/PreprocessConfig.h"
#include "ravven_tag/QuadDecodePoseConfig.h"
#include "ravven_tag/SegmenterConfig.h"
#include "ravven_tag/fpga/register_map.h"

using namespace ravven_tag;

namespace {

void expectSame(const PreprocessOptions& cfg, const PreprocessOptions& core, const char* what) {
  EXPECT_EQ(cfg.gray_mode, core.gray_mode) << what;
}

void expectSame(const KirschOptions& cfg, const KirschOptions& core, const char* what) {
  EXPECT_EQ(cfg.symmetric, core.symmetric) << what;
}

void expectSame(const BinarizeOptions& cfg, const BinarizeOptions& core, const char* what) {
  EXPECT_EQ(cfg.k_lo_q8, core.k_lo_q8) << what;
  EXPECT_EQ(cfg.k_hi_q8, core.k_hi_q8) << what;
  EXPECT_EQ(cfg.t_mag_q13, core.t_mag_q13) << what;
  EXPECT_EQ(cfg.statistics_mode, core.statistics_mode) << what;
  EXPECT_EQ(cfg.split_polarity, core.split_polarity) << what;
  EXPECT_EQ(cfg.orientation_gate_q13, core.orientation_gate_q13) << what;
  EXPECT_EQ(cfg.shadow_floor_q8, core.shadow_floor_q8) << what;
  EXPECT_EQ(cfg.contrast_floor_q8, core.contrast_floor_q8) << what;
  EXPECT_EQ(cfg.threshold_cap_q8, core.threshold_cap_q8) << what;
}

void expectSame(const SegmenterOptions& cfg, const SegmenterOptions& core, const char* what) {
  EXPECT_EQ(cfg.min_pixels, core.min_pixels) << what;
  EXPECT_EQ(cfg.label_capacity, core.label_capacity) << what;
  EXPECT_EQ(cfg.segment_capacity, core.segment_capacity) << what;
}

void expectSame(const QuadOptions& cfg, const QuadOptions& core, const char* what) {
  EXPECT_EQ(cfg.min_segment_length, core.min_segment_length) << what;
  EXPECT_EQ(cfg.max_theta_misalignment_deg, core.max_theta_misalignment_deg) << what;
  EXPECT_EQ(cfg.min_contrast, core.min_contrast) << what;
  EXPECT_EQ(cfg.max_gap_fraction, core.max_gap_fraction) << what;
  EXPECT_EQ(cfg.max_overshoot_fraction, core.max_overshoot_fraction) << what;
  EXPECT_EQ(cfg.min_gap_px, core.min_gap_px) << what;
  EXPECT_EQ(cfg.min_turn_deg, core.min_turn_deg) << what;
  EXPECT_EQ(cfg.merge_angle_deg, core.merge_angle_deg) << what;
  EXPECT_EQ(cfg.merge_gap_px, core.merge_gap_px) << what;
  EXPECT_EQ(cfg.min_area_px2, core.min_area_px2) << what;
  EXPECT_EQ(cfg.refine_edges, core.refine_edges) << what;
  EXPECT_EQ(cfg.refine_search_px, core.refine_search_px) << what;
  EXPECT_EQ(cfg.complete_three_sides, core.complete_three_sides) << what;
  EXPECT_EQ(cfg.max_quads, core.max_quads) << what;
}

void expectSame(const DecoderOptions& cfg, const DecoderOptions& core, const char* what) {
  EXPECT_TRUE(sameDecodeOptions(cfg, core)) << what;
  EXPECT_EQ(cfg.max_hamming, core.max_hamming) << what;
}

void expectSame(const PoseOptions& cfg, const PoseOptions& core, const char* what) {
  EXPECT_TRUE(samePoseOptions(cfg, core)) << what;
  EXPECT_EQ(cfg.corner_sigma_px, core.corner_sigma_px) << what;
}

}  // namespace

TEST(CfgDefaults, StageConfigsAreTheCoreDefaults) {
  expectSame(preprocessFromConfig(PreprocessConfig::__getDefault__()), PreprocessOptions(), "Preprocess.cfg");
  const auto kb = KirschBinarizeConfig::__getDefault__();
  expectSame(kirschFromConfig(kb), KirschOptions(), "KirschBinarize.cfg");
  expectSame(binarizeFromConfig(kb), BinarizeOptions(), "KirschBinarize.cfg");
  expectSame(segmenterFromConfig(SegmenterConfig::__getDefault__()), SegmenterOptions(), "Segmenter.cfg");
  const auto qdp = QuadDecodePoseConfig::__getDefault__();
  expectSame(quadsFromConfig(qdp), QuadOptions(), "QuadDecodePose.cfg");
  expectSame(decodeFromConfig(qdp), DecoderOptions(), "QuadDecodePose.cfg");
  expectSame(poseFromConfig(qdp), PoseOptions(), "QuadDecodePose.cfg");
}

TEST(CfgDefaults, DetectorConfigIsTheCoreDefaults) {
  const auto c = DetectorConfig::__getDefault__();
  expectSame(preprocessFromConfig(c), PreprocessOptions(), "Detector.cfg");
  expectSame(kirschFromConfig(c), KirschOptions(), "Detector.cfg");
  expectSame(binarizeFromConfig(c), BinarizeOptions(), "Detector.cfg");
  expectSame(segmenterFromConfig(c), SegmenterOptions(), "Detector.cfg");
  expectSame(quadsFromConfig(c), QuadOptions(), "Detector.cfg");
  expectSame(decodeFromConfig(c), DecoderOptions(), "Detector.cfg");
  expectSame(poseFromConfig(c), PoseOptions(), "Detector.cfg");
}

TEST(CfgDefaults, FpgaFrontendConfigIsTheDeviceReset) {
  const auto c = FpgaFrontendConfig::__getDefault__();
  const FrontEndOptions reset = fpga::deviceResetOptions();
  expectSame(preprocessFromConfig(c), reset.preprocess, "FpgaFrontend.cfg");
  expectSame(kirschFromConfig(c), reset.kirsch, "FpgaFrontend.cfg");
  expectSame(binarizeFromConfig(c), reset.binarize, "FpgaFrontend.cfg");
  EXPECT_EQ(c.min_pixels, reset.segmenter.min_pixels) << "FpgaFrontend.cfg";
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "cfg_defaults_test");
  return RUN_ALL_TESTS();
}
