// The fused detector, stages 1-8 on one frame, each stage followed by a timing stamp.
#include "ravven_tag/detector.h"

#include <apriltag/apriltag.h>

#include <chrono>
#include <cmath>

#include "ravven_tag/stage_names.h"

namespace ravven_tag {

Detector::Detector(const DetectorOptions& options, Decoder decoder)
    : options_(options), decoder_(std::move(decoder)), front_end_(options.front_end) {}

Status Detector::create(const DetectorOptions& options, std::unique_ptr<Detector>* out) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "detector: null output");
  Status st = checkFrontEndOptions(options.front_end);
  if (st.ok()) st = checkQuadOptions(options.quads);
  if (!st.ok()) return st;
  if (options.families.empty()) return Status::Error(StatusCode::kInvalidArgument, "detector: no tag family");
  std::vector<TagFamily> families;
  for (const auto& name : options.families) {
    TagFamily f;
    st = TagFamily::create(name, &f);
    if (!st.ok()) return st;
    families.push_back(std::move(f));
  }
  // The flat-interior test of stage 6 holds for the classic layout only (quads.h).
  bool classic = true;
  for (const TagFamily& f : families) {
    const apriltag_family_t* a = f.get();
    classic = classic && !a->reversed_border && a->total_width == a->width_at_border + 2;
  }
  Decoder decoder(std::move(families), options.decode);
  if (!decoder.status().ok()) return decoder.status();
  out->reset(new Detector(options, std::move(decoder)));
  (*out)->classic_layout_ = classic;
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

Status Detector::detect(ImageView<const uint8_t> in, PixelFormat format, const CameraIntrinsics* camera,
                        DetectionResult* out) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "detector: null result");
  Status st = front_end_.process(in, format, &frame_);
  if (!st.ok()) return st;
  return detectFromSegments(frame_.segments, frame_.gray.cview(), camera, out);
}

Status Detector::detectFromSegments(const std::array<SegmentList, kNumDirections>& segments,
                                    ImageView<const uint8_t> gray, const CameraIntrinsics* camera,
                                    DetectionResult* out) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "detector: null result");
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
  // Each quad is decoded as findQuads outputs it, so that it can skip the pieces of a tag it has
  // read (classic layouts only: other layouts may hold a tag inside a tag). The decodes' time
  // is moved from the quads stage to the decode stage.
  Status decoded = Status::Ok();
  double decode_ms = 0;
  const QuadVisitor visit = [&](const Quad& q) {
    if (!decoded.ok()) return false;
    const auto t0 = std::chrono::steady_clock::now();
    const std::size_t before = out->detections.size();
    decoded = decoder_.decode(gray, q, &out->detections);
    decode_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return decoded.ok() && classic_layout_ && out->detections.size() > before;
  };
  Status st = findQuads(segments, gray, quad_options, &quads_, &out->counters.quads, &visit);
  if (!st.ok()) return st;
  if (!decoded.ok()) return decoded;
  clock.stamp(kStageQuads);
  out->timings.back().ms = std::max(0.0, out->timings.back().ms - decode_ms);
  out->counters.decoded = static_cast<uint32_t>(out->detections.size());
  deduplicate(&out->detections);
  out->counters.detections = static_cast<uint32_t>(out->detections.size());
  clock.stamp(kStageDecode);
  out->timings.back().ms += decode_ms;

  if (camera != nullptr) {
    out->poses.resize(out->detections.size());
    out->pose_status.resize(out->detections.size());
    for (std::size_t i = 0; i < out->detections.size(); ++i) {
      const double size = tagSize(out->detections[i].id);
      if (!(size > 0)) {
        out->pose_status[i] = Status::Error(StatusCode::kInvalidArgument,
                                            "unknown size of tag " + std::to_string(out->detections[i].id));
        continue;
      }
      out->pose_status[i] = estimateTagPose(out->detections[i], *camera, size, options_.pose, &out->poses[i]);
    }
  }
  clock.stamp(kStagePose);
  return Status::Ok();
}

}  // namespace ravven_tag
