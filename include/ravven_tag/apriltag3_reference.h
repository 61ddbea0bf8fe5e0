// AprilTag 3 (Debian's libapriltag) as the reference detector we measure against, behind the
// same types as ours: corners converted to detection.h's pixel convention (AprilTag 3 puts the
// centre of pixel (i, j) at (i + 0.5, j + 0.5); we subtract 0.5) and corner order (the same).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "ravven_tag/decode.h"
#include "ravven_tag/detection.h"
#include "ravven_tag/image.h"
#include "ravven_tag/status.h"

struct apriltag_detector;

namespace ravven_tag {

struct AprilTag3Options {
  std::vector<std::string> families = {"tag36h11"};
  int max_hamming = 2;              // bits corrected (apriltag_detector_add_family_bits)
  float quad_decimate = 1.0f;       // 1 = full resolution; 2 halves it for the quad search
  float quad_sigma = 0.0f;
  int nthreads = 1;
  bool refine_edges = true;
  double decode_sharpening = 0.25;
};

class AprilTag3Detector {
 public:
  static Status create(const AprilTag3Options& options, std::unique_ptr<AprilTag3Detector>* out);
  ~AprilTag3Detector();
  AprilTag3Detector(const AprilTag3Detector&) = delete;
  AprilTag3Detector& operator=(const AprilTag3Detector&) = delete;

  const AprilTag3Options& options() const { return options_; }
  // gray: 8-bit image (any stride). Replaces *out.
  Status detect(ImageView<const uint8_t> gray, std::vector<Detection>* out);

 private:
  AprilTag3Detector() = default;
  AprilTag3Options options_;
  std::vector<TagFamily> families_;  // owned here only: libapriltag writes its tables into them
  apriltag_detector* td_ = nullptr;
};

}  // namespace ravven_tag
