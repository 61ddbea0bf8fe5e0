// AprilTag 3 (libapriltag) behind our detection types, the reference of every benchmark.
#include "ravven_tag/apriltag3_reference.h"

#include <apriltag/apriltag.h>
#include <apriltag/common/matd.h>

namespace ravven_tag {

Status AprilTag3Detector::create(const AprilTag3Options& options, std::unique_ptr<AprilTag3Detector>* out) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "apriltag3: null output");
  if (options.families.empty()) return Status::Error(StatusCode::kInvalidArgument, "apriltag3: no tag family");
  if (options.max_hamming < 0 || options.max_hamming > 3 || !(options.quad_decimate >= 1) || options.nthreads < 1) {
    return Status::Error(StatusCode::kInvalidArgument, "apriltag3: option out of range");
  }
  std::unique_ptr<AprilTag3Detector> d(new AprilTag3Detector());
  d->options_ = options;
  for (const auto& name : options.families) {
    TagFamily f;
    Status st = TagFamily::create(name, &f);
    if (!st.ok()) return st;
    d->families_.push_back(std::move(f));
  }
  d->td_ = apriltag_detector_create();
  if (d->td_ == nullptr) return Status::Error(StatusCode::kInvalidArgument, "apriltag3: cannot create the detector");
  d->td_->quad_decimate = options.quad_decimate;
  d->td_->quad_sigma = options.quad_sigma;
  d->td_->nthreads = options.nthreads;
  d->td_->refine_edges = options.refine_edges;
  d->td_->decode_sharpening = options.decode_sharpening;
  for (auto& f : d->families_) {
    // libapriltag stores its quick-decode table in the family; this instance is ours alone.
    apriltag_detector_add_family_bits(d->td_, const_cast<apriltag_family_t*>(f.get()), options.max_hamming);
  }
  *out = std::move(d);
  return Status::Ok();
}

AprilTag3Detector::~AprilTag3Detector() {
  if (td_ != nullptr) apriltag_detector_destroy(td_);  // before the families it points to
}

Status AprilTag3Detector::detect(ImageView<const uint8_t> gray, std::vector<Detection>* out) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "apriltag3: null output");
  out->clear();
  if (gray.empty() || gray.stride < gray.width) return Status::Error(StatusCode::kInvalidArgument, "apriltag3: empty image");
  image_u8_t im{gray.width, gray.height, static_cast<int32_t>(gray.stride), const_cast<uint8_t*>(gray.data)};
  zarray_t* dets = apriltag_detector_detect(td_, &im);
  if (dets == nullptr) return Status::Error(StatusCode::kInvalidArgument, "apriltag3: detector failed");
  for (int i = 0; i < zarray_size(dets); ++i) {
    apriltag_detection_t* det = nullptr;
    zarray_get(dets, i, &det);
    Detection t;
    t.family = det->family->name;
    t.id = det->id;
    t.hamming = det->hamming;
    t.decision_margin = det->decision_margin;
    for (int k = 0; k < 4; ++k) t.p[k] = {det->p[k][0] - 0.5, det->p[k][1] - 0.5};
    t.c = {det->c[0] - 0.5, det->c[1] - 0.5};
    // H' = T(-0.5, -0.5) H: the same homography in our pixel convention.
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) {
        const double h = MATD_EL(det->H, r, c);
        const double h2 = MATD_EL(det->H, 2, c);
        t.H[r * 3 + c] = r < 2 ? h - 0.5 * h2 : h;
      }
    out->push_back(t);
  }
  apriltag_detections_destroy(dets);
  return Status::Ok();
}

}  // namespace ravven_tag
