// The front end, stages 1-5 (`preprocess`, `gradient`, `kirsch`, `binarize`, `segmenter`), run
// on one frame with per-stage timing: what the FPGA does on the Zynq, as the bit-exact CPU model.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "ravven_tag/binarize.h"
#include "ravven_tag/image.h"
#include "ravven_tag/kirsch.h"
#include "ravven_tag/preprocess.h"
#include "ravven_tag/segmenter.h"
#include "ravven_tag/stage_timing.h"
#include "ravven_tag/status.h"

namespace ravven_tag {

struct FrontEndOptions {
  PreprocessOptions preprocess;
  KirschOptions kirsch;
  BinarizeOptions binarize;
  SegmenterOptions segmenter;
  // Threads per stage, 1 .. kMaxThreads (parallel.h): rows in bands for stages 1-4, two
  // directions per thread for the segmenter. The output does not depend on it (tested). Default 1;
  // 2 on a dual-core target halves the latency of a frame when nothing else needs the cores.
  int threads = 1;
  // Keep the four Kirsch planes in FrontEndFrame::kirsch (the FPGA stream encoder, the stage
  // pictures and the debug topics read them). false: the binarize stage computes each Kirsch row
  // as it needs it (kirschSums, then kirschBinarize) and FrontEndFrame::kirsch is left empty (0 x
  // 0); the binary planes, statistics and segments are the same bit for bit, and a 752x480 frame
  // neither writes the 2.9 MB of planes nor reads them back.
  bool keep_kirsch = true;
};

// Ok when every option is inside its documented range.
Status checkFrontEndOptions(const FrontEndOptions& options);

// Every intermediate plane of one frame, kept so that a viewer, a debug topic or the stream
// encoder can use it. Buffers are reused when the same object is passed again.
struct FrontEndFrame {
  Image<uint8_t> gray;
  Image<int16_t> smoothed_q13;
  // (Not Ix and Iy: nothing downstream reads them, and writing the two planes cost 1.4 MB of
  // memory traffic a 752x480 frame; computeGradient gives them to a caller that asks.)
  Image<int16_t> magnitude_q13, theta_q13;
  std::array<Image<uint16_t>, kNumDirections> kirsch;  // empty unless FrontEndOptions::keep_kirsch
  std::array<Image<uint8_t>, kNumDirections> binary;
  FrameStatistics statistics;       // this frame's own Kirsch statistics
  FrameStatistics thresholds_from;  // the statistics the planes were thresholded with
  std::array<SegmentList, kNumDirections> segments;
  std::vector<StageTiming> timings;  // in pipeline order

  double totalMs() const { return ravven_tag::totalMs(timings); }
};

// Stages 3 `kirsch` and 4 `binarize` in their one order of work, for FrontEnd::process and the
// chain's KirschBinarize nodelet alike: runKirsch() takes the Kirsch planes into `planes` (kept),
// or, with no planes, only their sums (binarize then computes each row again as it needs it: the
// same bits without writing and reading back the planes); runBinarize() takes this frame's
// statistics from those sums, thresholds with this frame's or the previous frame's statistics
// (BinarizeOptions::statistics_mode; this frame's become the "previous" of the next whichever
// mode thresholds this one), then binarizes, gated by the gradient's magnitude and theta. Holds
// the previous frame's statistics, the one state that crosses frames. Call runKirsch, then
// runBinarize on the same gray image with the same Kirsch options.
class KirschBinarizeStages {
 public:
  Status runKirsch(ImageView<const uint8_t> gray, const KirschOptions& options, int threads,
                   const std::array<ImageView<uint16_t>, kNumDirections>* planes);
  Status runBinarize(ImageView<const uint8_t> gray, const KirschOptions& kirsch_options,
                     ImageView<const int16_t> magnitude_q13, ImageView<const int16_t> theta_q13,
                     const BinarizeOptions& options, const std::array<ImageView<uint8_t>, kNumDirections>& bw,
                     int threads);
  // The last runBinarize's: this frame's statistics and those it thresholded with.
  const FrameStatistics& statistics() const { return statistics_; }
  const FrameStatistics& thresholdsFrom() const { return thresholds_from_; }
  // Forgets the previous frame's statistics (as a hardware reset).
  void reset() { previous_ = FrameStatistics(); }

 private:
  FrameStatistics previous_;
  FrameStatistics statistics_, thresholds_from_;
  KirschSums sums_;
  bool have_sums_ = false;
  bool kept_ = false;
  std::array<ImageView<const uint16_t>, kNumDirections> planes_;
};

// Runs stages 1-5. Holds the one piece of state that crosses frames (the previous frame's
// statistics, for StatisticsMode::kPreviousFrame) and the segmenter's scratch memory; no globals,
// one instance per thread or camera.
class FrontEnd {
 public:
  explicit FrontEnd(const FrontEndOptions& options = FrontEndOptions()) : options_(options) {}

  const FrontEndOptions& options() const { return options_; }
  void setOptions(const FrontEndOptions& options) { options_ = options; }
  // Forgets the previous frame's statistics (as a hardware reset).
  void reset() { kirsch_binarize_.reset(); }

  // `in` as for toGray(). On error `frame` is left in an unspecified but valid state.
  Status process(ImageView<const uint8_t> in, PixelFormat format, FrontEndFrame* frame);

 private:
  FrontEndOptions options_;
  KirschBinarizeStages kirsch_binarize_;  // and with it the previous frame's statistics
  // One per direction, so that directions can be segmented on different threads.
  std::array<Segmenter, kNumDirections> segmenters_;
};

}  // namespace ravven_tag
