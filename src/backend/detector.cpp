// The fused detector, stages 1-8 on one frame, each stage followed by a timing stamp.
#include "ravven_tag/detector.h"

#include <apriltag/apriltag.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>

#include "ravven_tag/parallel.h"
#include "ravven_tag/stage_names.h"

namespace ravven_tag {

Detector::Detector(const DetectorOptions& options, Decoder decoder)
    : options_(options), decoder_(std::move(decoder)), front_end_(options.front_end) {}

Status Detector::create(const DetectorOptions& options, std::unique_ptr<Detector>* out) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "detector: null output");
  Status st = checkFrontEndOptions(options.front_end);
  if (st.ok()) st = checkQuadOptions(options.quads);
  if (!st.ok()) return st;
  if (options.decimate < 0 || options.decimate > 8)
    return Status::Error(StatusCode::kInvalidArgument,
                         "detector: decimate must be 0 (auto) or 1..8, not " + std::to_string(options.decimate));
  if (options.families.empty()) return Status::Error(StatusCode::kInvalidArgument, "detector: no tag family");
  std::vector<TagFamily> families;
  for (const auto& name : options.families) {
    TagFamily f;
    st = TagFamily::create(name, &f);
    if (!st.ok()) return st;
    families.push_back(std::move(f));
  }
  // The flat-interior test of stage 6 holds for the classic layout only (quads.h); the quads'
  // polarity follows the families' borders (QuadPolarity).
  bool classic = true, dark_inside = false, light_inside = false;
  int border_cells = 0;
  for (const TagFamily& f : families) {
    const apriltag_family_t* a = f.get();
    border_cells = std::max(border_cells, static_cast<int>(a->width_at_border));
    classic = classic && !a->reversed_border && a->total_width == a->width_at_border + 2;
    (a->reversed_border ? light_inside : dark_inside) = true;
  }
  Decoder decoder(std::move(families), options.decode);
  if (!decoder.status().ok()) return decoder.status();
  out->reset(new Detector(options, std::move(decoder)));
  (*out)->classic_layout_ = classic;
  (*out)->border_cells_ = border_cells;
  (*out)->polarity_ = dark_inside && light_inside ? QuadPolarity::kBoth
                      : light_inside             ? QuadPolarity::kLightInside
                                                 : QuadPolarity::kDarkInside;
  return Status::Ok();
}

Status Detector::setFrontEndOptions(const FrontEndOptions& options) {
  const Status st = checkFrontEndOptions(options);
  if (!st.ok()) return st;
  options_.front_end = options;
  front_end_.setOptions(options);
  return Status::Ok();
}

Status Detector::setQuadOptions(const QuadOptions& options) {
  const Status st = checkQuadOptions(options);
  if (!st.ok()) return st;
  options_.quads = options;
  return Status::Ok();
}

double Detector::tagSize(int id) const {
  const auto it = options_.tag_sizes_m.find(id);
  return it != options_.tag_sizes_m.end() ? it->second : options_.default_tag_size_m;
}

int grownCapacity(int configured, int width, int height) {
  // 64-bit: a long is 32 bits on ARMv7, and 2048 x 1504 x 960 overflows it.
  const int64_t area = static_cast<int64_t>(std::max(0, width)) * std::max(0, height);
  if (area <= kCapacityReferencePixels) return configured;
  const int64_t grown = (static_cast<int64_t>(configured) * area + kCapacityReferencePixels - 1) / kCapacityReferencePixels;
  return static_cast<int>(std::min<int64_t>(65535, std::max<int64_t>(configured, grown)));
}

Status Detector::detect(ImageView<const uint8_t> in, PixelFormat format, const CameraIntrinsics* camera,
                        DetectionResult* out) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "detector: null result");
  const WarmHelpers warm(std::max(options_.front_end.threads, options_.quads.threads));
  int factor = options_.decimate;
  if (factor == 0) factor = std::max(1, fittingDecimation(in.width, in.height));  // 0: let the front end say why
  if (in.data == nullptr) factor = 1;
  last_decimation_ = factor;
  // The capacities for this frame's front-end size (grow_capacity); the configured ones stay in
  // options_ (what setFrontEndOptions set), the front end gets the grown copy.
  FrontEndOptions fe = options_.front_end;
  if (options_.grow_capacity) {
    const int fw = in.width / factor, fh = in.height / factor;
    fe.segmenter.segment_capacity = grownCapacity(fe.segmenter.segment_capacity, fw, fh);
    fe.segmenter.label_capacity = grownCapacity(fe.segmenter.label_capacity, fw, fh);
  }
  if (fe.segmenter.segment_capacity != front_end_.options().segmenter.segment_capacity ||
      fe.segmenter.label_capacity != front_end_.options().segmenter.label_capacity)
    front_end_.setOptions(fe);
  if (factor == 1) {
    Status st = front_end_.process(in, format, &frame_);
    if (!st.ok()) return st;
    return backEnd(frame_.segments, frame_.gray.cview(), frame_.gray.cview(), 1, camera, out);
  }
  // Decimated: gray at full size (kept for the back end), then the box mean; both count as the
  // preprocess stage.
  const auto t0 = std::chrono::steady_clock::now();
  Status st = checkFrameSize(in.width / factor, in.height / factor);
  if (!st.ok())
    return Status::Error(st.code, std::to_string(in.width) + "x" + std::to_string(in.height) + " decimated by " +
                                      std::to_string(factor) + ": " + st.message);
  full_gray_.resize(in.width, in.height);
  st = toGray(in, format, options_.front_end.preprocess.gray_mode, full_gray_.view());
  if (!st.ok()) return st;
  decimated_.resize(in.width / factor, in.height / factor);
  st = decimateGray(full_gray_.cview(), factor, decimated_.view());
  if (!st.ok()) return st;
  const double decimate_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  st = front_end_.process(decimated_.cview(), PixelFormat::kMono8, &frame_);
  if (!st.ok()) return st;
  if (!frame_.timings.empty()) frame_.timings.front().ms += decimate_ms;
  return backEnd(frame_.segments, frame_.gray.cview(), full_gray_.cview(), factor, camera, out);
}

Status Detector::detectFromSegments(const std::array<SegmentList, kNumDirections>& segments,
                                    ImageView<const uint8_t> gray, const CameraIntrinsics* camera,
                                    DetectionResult* out) {
  return backEnd(segments, gray, gray, 1, camera, out);
}

Status Detector::backEnd(const std::array<SegmentList, kNumDirections>& segments, ImageView<const uint8_t> gray,
                         ImageView<const uint8_t> full_gray, int factor, const CameraIntrinsics* camera,
                         DetectionResult* out) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "detector: null result");
  const WarmHelpers warm(options_.quads.threads);  // (nested in detect()'s: no change there)
  // The front end's timings when it ran in this call (detect()), none otherwise.
  const bool from_frame = &segments == &frame_.segments;
  out->timings = from_frame ? frame_.timings : std::vector<StageTiming>();
  out->detections.clear();
  out->poses.clear();
  out->pose_status.clear();
  out->counters = DetectorCounters();
  for (int d = 0; d < kNumDirections; ++d) {
    out->counters.segments[d] = static_cast<uint32_t>(segments[d].segments.size());
    out->counters.segment_overflow[d] = segments[d].segment_overflow;
    out->counters.dropped_pixels[d] = segments[d].dropped_pixels;
  }
  StageClock clock(&out->timings);
  QuadOptions quad_options = options_.quads;
  if (!classic_layout_) quad_options.min_interior_range_fraction = 0;
  quad_options.border_cells = border_cells_;
  quad_options.polarity = polarity_;
  // Each quad is decoded as findQuads outputs it, so that it can skip the pieces of a tag it has
  // read (classic layouts only: other layouts may hold a tag inside a tag). Each batch it is
  // about to output is read at once on the back end's threads (prepare: a quad's reading is a
  // pure function of the quad and the image), then handed out in order (visit). The decodes'
  // time is moved from the quads stage to the decode stage.
  Status decoded = Status::Ok();
  double decode_ms = 0;
  std::vector<std::vector<Detection>> read;
  std::vector<Status> read_status;
  QuadVisitor visitor;
  visitor.prepare = [&](const std::vector<Quad>& batch) {
    const auto t0 = std::chrono::steady_clock::now();
    const int n = static_cast<int>(batch.size());
    read.resize(batch.size());
    read_status.assign(batch.size(), Status::Ok());
    forChunks(n, quad_options.threads, 8 * quad_options.threads, [&](int begin, int end) {
      for (int i = begin; i < end; ++i) {
        read[i].clear();
        if (factor == 1) {
          read_status[i] = decoder_.decode(gray, batch[i], &read[i]);
          continue;
        }
        // Decimated pixel i covers full pixels factor i .. factor i + factor - 1: its centre is
        // at factor i + (factor - 1) / 2. Refined again on the full image (kept unrefined if
        // that fails: it was refined on the decimated one).
        Quad full;
        const double f = factor, shift = 0.5 * (f - 1);
        for (int k = 0; k < 4; ++k) full.p[k] = {f * batch[i].p[k].x + shift, f * batch[i].p[k].y + shift};
        Quad refined = full;
        if (quad_options.refine_edges && refineQuad(full_gray, quad_options.refine_search_px, &refined)) full = refined;
        read_status[i] = decoder_.decode(full_gray, full, &read[i]);
      }
    });
    decode_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  };
  visitor.visit = [&](const Quad&, int index) {
    if (!decoded.ok() || index < 0 || index >= static_cast<int>(read.size())) return false;
    decoded = read_status[static_cast<std::size_t>(index)];
    const std::vector<Detection>& found = read[static_cast<std::size_t>(index)];
    out->detections.insert(out->detections.end(), found.begin(), found.end());
    return decoded.ok() && classic_layout_ && !found.empty();
  };
  Status st = findQuads(segments, gray, quad_options, &quads_, &out->counters.quads, &visitor);
  if (!st.ok()) return st;
  if (!decoded.ok()) return decoded;
  clock.stamp(kStageQuads);
  out->timings.back().ms = std::max(0.0, out->timings.back().ms - decode_ms);
  out->counters.decoded = static_cast<uint32_t>(out->detections.size());
  deduplicate(&out->detections, classic_layout_);
  out->counters.detections = static_cast<uint32_t>(out->detections.size());
  clock.stamp(kStageDecode);
  out->timings.back().ms += decode_ms;

  if (camera != nullptr) {
    out->poses.resize(out->detections.size());
    out->pose_status.resize(out->detections.size());
    // Each tag's pose is independent: drawn tag by tag by the back end's threads.
    forChunks(static_cast<int>(out->detections.size()), options_.quads.threads, kMaxChunks, [&](int begin, int end) {
      for (int i = begin; i < end; ++i) {
        const double size = tagSize(out->detections[i].id);
        if (!(size > 0)) {
          out->pose_status[i] = Status::Error(StatusCode::kInvalidArgument,
                                              "unknown size of tag " + std::to_string(out->detections[i].id));
          continue;
        }
        out->pose_status[i] = estimateTagPose(out->detections[i], *camera, size, options_.pose, &out->poses[i]);
      }
    });
  }
  clock.stamp(kStagePose);
  return Status::Ok();
}

}  // namespace ravven_tag
