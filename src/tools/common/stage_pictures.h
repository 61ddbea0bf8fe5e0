// Pictures of every front-end stage output (stages 1-5), as the thesis's Figs. 5.28-5.52:
// gray, smoothed, gradient magnitude and direction, the four Kirsch responses, the four binary
// planes in red over the gray image (Figs. 5.40-5.42), the segments per direction over a dimmed
// gray image (Fig. 5.51) and all directions together (Fig. 5.52a). Each picture is 8-bit BGR, the
// size of the frame, with a small legend in its top-left corner.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "ravven_tag/front_end.h"

namespace ravven_tag {
namespace tools {

struct StagePicture {
  std::string name;  // file stem, e.g. "kirsch_NW"; see stagePictureNames()
  cv::Mat bgr;       // CV_8UC3, frame width x height
};

struct StagePictureOptions {
  // Gradient magnitude drawn white, in Q13 (8192 = 1.0). 0 = auto: the 99.5th percentile of the
  // frame's magnitude, so a frame of faint edges is still visible. The legend says which.
  int magnitude_white_q13 = 0;
  // Gray level factor under the segment drawings (Fig. 5.51's dimmed background).
  double segment_background_dim = 0.4;
  // The shadow compensation's floor the frame was binarized with (BinarizeOptions), for the
  // "shadow" picture.
  uint16_t shadow_floor_q8 = BinarizeOptions().shadow_floor_q8;
};

// The picture names in the order makeStagePictures() returns them: gray, smoothed, magnitude,
// theta, kirsch_{N,NW,W,SW}, binary_{N,NW,W,SW}, shadow, segments_{N,NW,W,SW}, segments_all.
std::vector<std::string> stagePictureNames();

// Draws every picture of one processed frame. The frame must come from a successful
// FrontEnd::process (all planes of one size); an empty frame gives an empty list.
std::vector<StagePicture> makeStagePictures(const FrontEndFrame& frame,
                                            const StagePictureOptions& options = StagePictureOptions());

}  // namespace tools
}  // namespace ravven_tag
