// Stage 2 `gradient`: central differences on the smoothed image and the CORDIC per pixel
// (thesis 4.3.3, 5.3).
#pragma once

#include <cstdint>

#include "ravven_tag/image.h"
#include "ravven_tag/status.h"

namespace ravven_tag {

// Ix = S(x+1,y) - S(x-1,y), Iy = S(x,y+1) - S(x,y-1) in Q13; image y grows downwards, so theta is
// measured from +x towards +y (clockwise on screen). Border pixels (first/last row and column)
// have no centred difference and are 0 in all four outputs. ix_q13 / iy_q13 may be empty views
// when the caller does not need them. `threads` > 1 splits the rows into that many bands
// (parallel.h); the output is the same.
Status computeGradient(ImageView<const int16_t> smoothed_q13, ImageView<int16_t> ix_q13,
                       ImageView<int16_t> iy_q13, ImageView<int16_t> magnitude_q13,
                       ImageView<int16_t> theta_q13, int threads = 1);

}  // namespace ravven_tag
