// The front end, stages 1-5 on one frame, each followed by a timing stamp (stage_timing.h), so
// the per-stage table of thesis Tables 5.19-5.22 comes for free.
#include "ravven_tag/front_end.h"
#include "ravven_tag/parallel.h"

#include "ravven_tag/gradient.h"
#include "ravven_tag/stage_names.h"

namespace ravven_tag {

namespace {

template <typename T, std::size_t N>
std::array<ImageView<T>, N> views(std::array<Image<T>, N>& images) {
  std::array<ImageView<T>, N> v;
  for (std::size_t i = 0; i < N; ++i) v[i] = images[i].view();
  return v;
}

}  // namespace

Status checkFrontEndOptions(const FrontEndOptions& options) {
  if (options.threads < 1 || options.threads > kMaxThreads)
    return Status::Error(StatusCode::kInvalidArgument,
                         "front end: threads must be 1.." + std::to_string(kMaxThreads));
  Status st = checkBinarizeOptions(options.binarize);
  if (!st.ok()) return st;
  return checkSegmenterOptions(options.segmenter);
}

Status KirschBinarizeStages::runKirsch(ImageView<const uint8_t> gray, const KirschOptions& options, int threads,
                                       const std::array<ImageView<uint16_t>, kNumDirections>* planes) {
  have_sums_ = false;
  kept_ = planes != nullptr;
  Status st;
  if (kept_) {
    for (int d = 0; d < kNumDirections; ++d) planes_[d] = ImageView<const uint16_t>((*planes)[d]);
    st = computeKirsch(gray, *planes, threads, options, &sums_);
  } else {
    st = kirschSums(gray, threads, options, &sums_);
  }
  have_sums_ = st.ok();
  return st;
}

Status KirschBinarizeStages::runBinarize(ImageView<const uint8_t> gray, const KirschOptions& kirsch_options,
                                         ImageView<const int16_t> magnitude_q13, ImageView<const int16_t> theta_q13,
                                         const BinarizeOptions& options,
                                         const std::array<ImageView<uint8_t>, kNumDirections>& bw, int threads) {
  if (!have_sums_) {
    return Status::Error(StatusCode::kInvalidArgument, "binarize: no Kirsch stage ran on this frame");
  }
  have_sums_ = false;
  statistics_ = statisticsFromSums(sums_, gray.width, gray.height, gray);
  thresholds_from_ = options.statistics_mode == StatisticsMode::kCurrentFrame ? statistics_ : previous_;
  previous_ = statistics_;
  return kept_ ? binarize(planes_, magnitude_q13, theta_q13, thresholds_from_, options, bw, threads)
               : kirschBinarize(gray, kirsch_options, magnitude_q13, theta_q13, thresholds_from_, options, bw,
                                threads);
}

Status FrontEnd::process(ImageView<const uint8_t> in, PixelFormat format, FrontEndFrame* f) {
  if (f == nullptr) return Status::Error(StatusCode::kInvalidArgument, "FrontEnd::process: null frame");
  const WarmHelpers warm(options_.threads);  // the stages' bands follow each other
  if (in.data == nullptr) return Status::Error(StatusCode::kInvalidArgument, "empty image (no data)");
  Status st = checkFrameSize(in.width, in.height);
  if (!st.ok()) return st;
  const int w = in.width;
  const int h = in.height;
  f->gray.resize(w, h);
  f->smoothed_q13.resize(w, h);
  f->magnitude_q13.resize(w, h);
  f->theta_q13.resize(w, h);
  const bool keep_kirsch = options_.keep_kirsch;
  for (int d = 0; d < kNumDirections; ++d) {
    f->kirsch[d].resize(keep_kirsch ? w : 0, keep_kirsch ? h : 0);
    f->binary[d].resize(w, h);
  }

  st = checkFrontEndOptions(options_);
  if (!st.ok()) return st;
  const int threads = options_.threads;
  f->timings.clear();
  StageClock clock(&f->timings);
  st = toGray(in, format, options_.preprocess.gray_mode, f->gray.view());
  if (st.ok()) st = gaussianSmooth(f->gray.cview(), f->smoothed_q13.view(), threads);
  if (!st.ok()) return st;
  clock.stamp(kStagePreprocess);

  st = computeGradient(f->smoothed_q13.cview(), ImageView<int16_t>(), ImageView<int16_t>(), f->magnitude_q13.view(),
                       f->theta_q13.view(), threads);
  if (!st.ok()) return st;
  clock.stamp(kStageGradient);

  // The Kirsch planes, or (not kept) only their sums for the statistics: binarize then computes
  // the rows again as it goes, which costs less than the planes' memory traffic.
  const std::array<ImageView<uint16_t>, kNumDirections> kirsch = views(f->kirsch);
  st = kirsch_binarize_.runKirsch(f->gray.cview(), options_.kirsch, threads, keep_kirsch ? &kirsch : nullptr);
  if (!st.ok()) return st;
  clock.stamp(kStageKirsch);

  st = kirsch_binarize_.runBinarize(f->gray.cview(), options_.kirsch, f->magnitude_q13.cview(), f->theta_q13.cview(),
                                    options_.binarize, views(f->binary), threads);
  f->statistics = kirsch_binarize_.statistics();
  f->thresholds_from = kirsch_binarize_.thresholdsFrom();
  if (!st.ok()) return st;
  clock.stamp(kStageBinarize);

  std::array<ImageView<const uint8_t>, kNumDirections> planes;
  for (int d = 0; d < kNumDirections; ++d) planes[d] = f->binary[d].cview();
  st = segmentDirections(&segmenters_, planes, f->theta_q13.cview(), options_.segmenter, threads, &f->segments);
  if (!st.ok()) return st;
  clock.stamp(kStageSegmenter);
  return Status::Ok();
}

}  // namespace ravven_tag
