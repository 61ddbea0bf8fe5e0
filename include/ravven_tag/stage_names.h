// One name per pipeline stage (docs/design.md "Pipeline"): used for timer labels, parameter namespaces, topics
// and file names alike, so a stage is called the same thing everywhere.
#pragma once

namespace ravven_tag {

constexpr const char* kStagePreprocess = "preprocess";
constexpr const char* kStageGradient = "gradient";
constexpr const char* kStageKirsch = "kirsch";
constexpr const char* kStageBinarize = "binarize";
constexpr const char* kStageSegmenter = "segmenter";
constexpr const char* kStageQuads = "quads";
constexpr const char* kStageDecode = "decode";
constexpr const char* kStagePose = "pose";
constexpr const char* kStageLocalize = "localize";

}  // namespace ravven_tag
