// The fused detector: stages 1-8 (`preprocess` .. `pose`) on one frame in one call, with
// per-stage timing and counters (docs/design.md "Pipeline"; the thesis's pipeline with the back end in software).
//
// Reentrant: a Detector holds only its configuration, the decoder's immutable code-book tables
// and per-instance scratch (the front end's previous-frame statistics and buffers). Use one
// instance per thread or camera; nothing is shared between instances.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "ravven_tag/decode.h"
#include "ravven_tag/detection.h"
#include "ravven_tag/front_end.h"
#include "ravven_tag/pose.h"
#include "ravven_tag/quads.h"
#include "ravven_tag/status.h"

namespace ravven_tag {

struct DetectorOptions {
  FrontEndOptions front_end;   // stages 1-5
  QuadOptions quads;           // stage 6
  DecoderOptions decode;       // stage 7
  PoseOptions pose;            // stage 8
  // Tag families to decode (libapriltag names). Default tag36h11.
  std::vector<std::string> families = {"tag36h11"};
  // Tag edge length in metres (outer edge of the black border) for the pose: per id, else the
  // default; <= 0 means "unknown size": no pose for that tag (reported in pose_status).
  double default_tag_size_m = 0.0;
  std::map<int, double> tag_sizes_m;
  // Images larger than the front end's kMaxImageWidth x kMaxImageHeight (2048 x 2048: the
  // hardware's 11-bit coordinates), such as an 8-12 MP photo: stages 1-6 run on the gray image
  // box-decimated by this factor (decimateGray), then every quad found is scaled up, refined
  // again on the full image and decoded there, so corners and poses keep full-resolution
  // precision. 0 (default): automatic, 1 for every image that fits (no change), else the smallest
  // factor that fits (fittingDecimation); 1..8: that factor always (as AprilTag 3's quad_decimate,
  // e.g. 2 for speed on a large image with large tags).
  int decimate = 0;
  // The segmenter keeps at most SegmenterOptions::segment_capacity segments per direction and
  // frame (2048 by default, the hardware's results BRAM); on a busy image of several megapixels
  // that runs out, and the tags in the lowest rows are lost. true (default): the segment and
  // label capacities grow with the front end's image area beyond kCapacityReferencePixels
  // (2^19, e.g. x3.3 for 1600 x 1064), up to 65535. Frames up to 2^19 pixels (752 x 480 and
  // 1024 x 512 included) keep the configured capacity, so the fused Detector stays identical to
  // the stage chain and the FPGA there. false: the configured capacity at every size.
  bool grow_capacity = true;
};

// See DetectorOptions::grow_capacity.
constexpr int64_t kCapacityReferencePixels = int64_t{1} << 19;
// The capacity `configured` grown for a front-end image of width x height (at least configured,
// at most 65535).
int grownCapacity(int configured, int width, int height);

struct DetectorCounters {
  std::array<uint32_t, kNumDirections> segments{};
  std::array<uint32_t, kNumDirections> segment_overflow{};
  std::array<uint32_t, kNumDirections> dropped_pixels{};
  QuadCounters quads;
  uint32_t decoded = 0;       // detections before de-duplication
  uint32_t detections = 0;    // after
};

struct DetectionResult {
  std::vector<Detection> detections;
  // Parallel to detections when detect() was given a camera: the pose, and per detection its
  // status (an unknown tag size or a failed solve is reported here, not as a frame error).
  std::vector<TagPose> poses;
  std::vector<Status> pose_status;
  std::vector<StageTiming> timings;  // preprocess .. segmenter, quads, decode, pose
  DetectorCounters counters;
  double totalMs() const { return ravven_tag::totalMs(timings); }
};

class Detector {
 public:
  // Checks the options and builds the code-book tables; `out` is replaced.
  static Status create(const DetectorOptions& options, std::unique_ptr<Detector>* out);

  const DetectorOptions& options() const { return options_; }
  // Thresholds and the other options that may change in flight (not the families: create a new
  // Detector for those). Invalid values are refused.
  Status setFrontEndOptions(const FrontEndOptions& options);
  Status setQuadOptions(const QuadOptions& options);

  // `in` as for toGray(). `camera` may be null (no pose). The last front-end frame (every stage's
  // plane, for pictures and debug topics) stays available through lastFrame(); for a decimated
  // image (DetectorOptions::decimate) it is the decimated one, and lastDecimation() says by how
  // much. Detections and poses are always in the coordinates of `in`.
  Status detect(ImageView<const uint8_t> in, PixelFormat format, const CameraIntrinsics* camera,
                DetectionResult* out);
  const FrontEndFrame& lastFrame() const { return frame_; }
  int lastDecimation() const { return last_decimation_; }
  // The last frame's gray image at the input's size (lastFrame().gray unless it was decimated).
  ImageView<const uint8_t> lastGray() const { return last_decimation_ > 1 ? full_gray_.cview() : frame_.gray.cview(); }

  // Stages 6-8 alone, on segments and a gray image from elsewhere (the FPGA front end).
  Status detectFromSegments(const std::array<SegmentList, kNumDirections>& segments,
                            ImageView<const uint8_t> gray, const CameraIntrinsics* camera,
                            DetectionResult* out);

  double tagSize(int id) const;

 private:
  Detector(const DetectorOptions& options, Decoder decoder);
  // Stages 6-8 on segments found in `gray`; quads are scaled by `factor` and refined and decoded
  // on `full_gray` when factor > 1 (gray is then full_gray decimated by factor).
  Status backEnd(const std::array<SegmentList, kNumDirections>& segments, ImageView<const uint8_t> gray,
                 ImageView<const uint8_t> full_gray, int factor, const CameraIntrinsics* camera,
                 DetectionResult* out);

  DetectorOptions options_;
  Decoder decoder_;
  FrontEnd front_end_;
  FrontEndFrame frame_;
  std::vector<Quad> quads_;
  Image<uint8_t> full_gray_, decimated_;  // decimation only
  int last_decimation_ = 1;
  bool classic_layout_ = true;  // every family has its data inside the black border
  int border_cells_ = 0;        // QuadOptions::border_cells: the families' largest width_at_border
  QuadPolarity polarity_ = QuadPolarity::kDarkInside;  // of the families' borders (create())
};

}  // namespace ravven_tag
