// The blob word of hw/rtl/segmenter.v (344 bits as Verilator's VlWide<11>) as the model's
// BlobFeatures: point i (min_x, max_x, min_y, max_y, min_sum, max_sum, min_diff, max_diff) in bits
// [40 i +: 40] as {theta[15:0], y[11:0], x[11:0]}, the pixel count in [320 +: 24].
#pragma once

#include <cstdint>

#include "verilated.h"

#include "ravven_tag/segmenter.h"

inline uint32_t tbBlobBits(const VlWide<11>& w, int lsb, int n) {
  uint64_t v = 0;
  for (int i = 0; i < n; ++i) v |= static_cast<uint64_t>((w[(lsb + i) / 32] >> ((lsb + i) % 32)) & 1u) << i;
  return static_cast<uint32_t>(v);
}

inline ravven_tag::BlobFeatures tbDecodeBlob(const VlWide<11>& w) {
  ravven_tag::BlobFeatures f;
  ravven_tag::FeaturePoint* p[8] = {&f.min_x, &f.max_x, &f.min_y, &f.max_y,
                                    &f.min_sum, &f.max_sum, &f.min_diff, &f.max_diff};
  for (int i = 0; i < 8; ++i) {
    p[i]->x = static_cast<uint16_t>(tbBlobBits(w, 40 * i, 12));
    p[i]->y = static_cast<uint16_t>(tbBlobBits(w, 40 * i + 12, 12));
    p[i]->theta_q13 = static_cast<int16_t>(tbBlobBits(w, 40 * i + 24, 16));
  }
  f.pixel_count = tbBlobBits(w, 320, 24);
  return f;
}
