// Stage 3 `kirsch`: |N|, |NW|, |W|, |SW| compass responses (thesis 4.3.4.1, Fig. 4.12, 5.4.1).
#include "ravven_tag/parallel.h"
#include "ravven_tag/kirsch.h"

#include <cstdlib>
#include <cstring>

namespace ravven_tag {

const char* directionName(Direction d) {
  switch (d) {
    case Direction::kN: return "N";
    case Direction::kNW: return "NW";
    case Direction::kW: return "W";
    case Direction::kSW: return "SW";
  }
  return "?";
}

const std::array<std::array<int, 9>, kNumDirections> kKirschMasks = {{
    {{5, 5, 5, -3, 0, -3, -3, -3, -3}},   // N
    {{5, 5, -3, 5, 0, -3, -3, -3, -3}},   // NW
    {{5, -3, -3, 5, 0, -3, 5, -3, -3}},   // W
    {{-3, -3, -3, 5, 0, -3, 5, 5, -3}},   // SW
}};

Status computeKirsch(ImageView<const uint8_t> g, const std::array<ImageView<uint16_t>, kNumDirections>& out,
                     int threads) {
  if (g.empty() || g.stride < g.width) return Status::Error(StatusCode::kInvalidArgument, "computeKirsch: empty input");
  const int w = g.width;
  const int h = g.height;
  for (const auto& o : out) {
    if (o.empty() || o.width != w || o.height != h || o.stride < o.width) {
      return Status::Error(StatusCode::kInvalidArgument, "computeKirsch: output size mismatch");
    }
  }
  forBands(h, threads, [&](int y_begin, int y_end) {
  for (int y = y_begin; y < y_end; ++y) {
    if (y == 0 || y == h - 1 || w < 3) {
      for (const auto& o : out) std::memset(o.row(y), 0, sizeof(uint16_t) * static_cast<std::size_t>(w));
      continue;
    }
    const uint8_t* a = g.row(y - 1);
    const uint8_t* b = g.row(y);
    const uint8_t* c = g.row(y + 1);
    uint16_t* on = out[0].row(y);
    uint16_t* onw = out[1].row(y);
    uint16_t* ow = out[2].row(y);
    uint16_t* osw = out[3].row(y);
    on[0] = onw[0] = ow[0] = osw[0] = 0;
    on[w - 1] = onw[w - 1] = ow[w - 1] = osw[w - 1] = 0;
    for (int x = 1; x < w - 1; ++x) {
      // Why 8A - 3T: with T the sum of all eight neighbours and A the sum of the three cells
      // weighted 5, the mask is 5A - 3(T - A). Like the thesis's two-multiplier factorization,
      // but one neighbourhood sum is shared by all four directions.
      const int t = a[x - 1] + a[x] + a[x + 1] + b[x - 1] + b[x + 1] + c[x - 1] + c[x] + c[x + 1];
      const int t3 = 3 * t;
      const int an = a[x - 1] + a[x] + a[x + 1];
      const int anw = a[x - 1] + a[x] + b[x - 1];
      const int aw = a[x - 1] + b[x - 1] + c[x - 1];
      const int asw = b[x - 1] + c[x - 1] + c[x];
      on[x] = static_cast<uint16_t>(std::abs(8 * an - t3));
      onw[x] = static_cast<uint16_t>(std::abs(8 * anw - t3));
      ow[x] = static_cast<uint16_t>(std::abs(8 * aw - t3));
      osw[x] = static_cast<uint16_t>(std::abs(8 * asw - t3));
    }
  }
  });
  return Status::Ok();
}

}  // namespace ravven_tag
