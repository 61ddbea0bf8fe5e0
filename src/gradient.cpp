// Stage 2 `gradient`: central differences on the smoothed image (thesis 4.3.3, Fig. 4.10, 5.3.1)
// and the CORDIC per pixel (5.3.2).
// The row kernels are compiled once per SIMD target (simd.h): this file includes itself through
// Highway's foreach_target.h, and everything but the kernels is compiled once (HWY_ONCE).
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "src/gradient.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "ravven_tag/cordic.h"
#include "ravven_tag/fixed_point.h"
#include "ravven_tag/gradient.h"
#include "ravven_tag/parallel.h"
#if HWY_ARCH_X86_64
#include "src/kernels_sse2.h"
#endif

HWY_BEFORE_NAMESPACE();
namespace ravven_tag {
namespace HWY_NAMESPACE {

// Central differences of one row into the 32-bit CORDIC inputs; returns max(|dx|, |dy|). A plain
// loop (no optional stores inside), compiled for each SIMD target: the compiler vectorizes it
// with that target's instructions (the kernel tests run each target).
int32_t differenceRowImpl(const int16_t* __restrict up, const int16_t* __restrict mid, const int16_t* __restrict dn,
                      int n, int32_t* __restrict dx_row, int32_t* __restrict dy_row) {
  int32_t max_abs = 0;
  int x0 = 0;
#if RAVVEN_SSE2_KERNELS
  // Highway's x86 baseline is one lane wide, and GCC's SSE2 code for this loop emulates the 32-bit
  // abs and max: the 16-bit SSE2 kernel (kernels_sse2.h) does the groups of 8.
  x0 = sse2::differenceRow<false>(up, mid, dn, n, dx_row, dy_row, nullptr, nullptr, &max_abs);
  if (max_abs >= 32767) x0 = max_abs = 0;  // a difference may have wrapped: the whole row below
#endif
  for (int x = x0; x < n; ++x) {
    const int32_t dx = mid[x + 1] - mid[x - 1];
    const int32_t dy = dn[x] - up[x];
    dx_row[x] = dx;
    dy_row[x] = dy;
    const int32_t adx = dx < 0 ? -dx : dx;
    const int32_t ady = dy < 0 ? -dy : dy;
    const int32_t m = adx > ady ? adx : ady;
    max_abs = m > max_abs ? m : max_abs;
  }
  return max_abs;
}

// The same with the int16 ix / iy planes (the differences truncated, as before) in the same pass.
int32_t differenceRowStoreImpl(const int16_t* __restrict up, const int16_t* __restrict mid,
                           const int16_t* __restrict dn, int n, int32_t* __restrict dx_row,
                           int32_t* __restrict dy_row, int16_t* __restrict gx, int16_t* __restrict gy) {
  int32_t max_abs = 0;
  int x0 = 0;
#if RAVVEN_SSE2_KERNELS
  x0 = sse2::differenceRow<true>(up, mid, dn, n, dx_row, dy_row, gx, gy, &max_abs);
  if (max_abs >= 32767) x0 = max_abs = 0;
#endif
  for (int x = x0; x < n; ++x) {
    const int32_t dx = mid[x + 1] - mid[x - 1];
    const int32_t dy = dn[x] - up[x];
    dx_row[x] = dx;
    dy_row[x] = dy;
    gx[x] = static_cast<int16_t>(dx);
    gy[x] = static_cast<int16_t>(dy);
    const int32_t adx = dx < 0 ? -dx : dx;
    const int32_t ady = dy < 0 ? -dy : dy;
    const int32_t m = adx > ady ? adx : ady;
    max_abs = m > max_abs ? m : max_abs;
  }
  return max_abs;
}

// The int16 ix or iy plane alone (only when the caller wants one of them).
void narrowRowImpl(const int32_t* __restrict v, int n, int16_t* __restrict out) {
  for (int x = 0; x < n; ++x) out[x] = static_cast<int16_t>(v[x]);
}

}  // namespace HWY_NAMESPACE
}  // namespace ravven_tag
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
#include "src/simd_dispatch.h"

namespace ravven_tag {

namespace {

template <typename T>
bool sameSize(const ImageView<T>& v, int w, int h) {
  return !v.empty() && v.width == w && v.height == h && v.stride >= v.width;
}

template <typename T>
void zeroRow(const ImageView<T>& v, int y) {
  if (!v.empty()) std::memset(v.row(y), 0, sizeof(T) * static_cast<std::size_t>(v.width));
}

RAVVEN_SIMD_EXPORT(differenceRowImpl);
RAVVEN_SIMD_EXPORT(differenceRowStoreImpl);
RAVVEN_SIMD_EXPORT(narrowRowImpl);

int32_t differenceRow(const int16_t* up, const int16_t* mid, const int16_t* dn, int n, int32_t* dx_row,
                      int32_t* dy_row) {
  return RAVVEN_SIMD_DISPATCH(differenceRowImpl)(up, mid, dn, n, dx_row, dy_row);
}
int32_t differenceRowStore(const int16_t* up, const int16_t* mid, const int16_t* dn, int n, int32_t* dx_row,
                           int32_t* dy_row, int16_t* gx, int16_t* gy) {
  return RAVVEN_SIMD_DISPATCH(differenceRowStoreImpl)(up, mid, dn, n, dx_row, dy_row, gx, gy);
}
void narrowRow(const int32_t* v, int n, int16_t* out) { RAVVEN_SIMD_DISPATCH(narrowRowImpl)(v, n, out); }

}  // namespace

Status computeGradient(ImageView<const int16_t> s, ImageView<int16_t> ix_q13, ImageView<int16_t> iy_q13,
                       ImageView<int16_t> magnitude_q13, ImageView<int16_t> theta_q13, int threads) {
  if (s.empty() || s.stride < s.width) return Status::Error(StatusCode::kInvalidArgument, "computeGradient: empty input");
  const int w = s.width;
  const int h = s.height;
  if (!sameSize(magnitude_q13, w, h) || !sameSize(theta_q13, w, h) ||
      (!ix_q13.empty() && !sameSize(ix_q13, w, h)) || (!iy_q13.empty() && !sameSize(iy_q13, w, h))) {
    return Status::Error(StatusCode::kInvalidArgument, "computeGradient: output size mismatch");
  }
  forBands(h, threads, [&](int y_begin, int y_end) {
  std::vector<int32_t> dx_row(static_cast<std::size_t>(w)), dy_row(static_cast<std::size_t>(w));
  for (int y = y_begin; y < y_end; ++y) {
    if (y == 0 || y == h - 1 || w < 3) {
      zeroRow(ix_q13, y);
      zeroRow(iy_q13, y);
      zeroRow(magnitude_q13, y);
      zeroRow(theta_q13, y);
      continue;
    }
    const int16_t* up = s.row(y - 1);
    const int16_t* mid = s.row(y);
    const int16_t* dn = s.row(y + 1);
    int16_t* mag = magnitude_q13.row(y);
    int16_t* th = theta_q13.row(y);
    int16_t* gx = ix_q13.empty() ? nullptr : ix_q13.row(y);
    int16_t* gy = iy_q13.empty() ? nullptr : iy_q13.row(y);
    mag[0] = mag[w - 1] = th[0] = th[w - 1] = 0;
    if (gx) gx[0] = gx[w - 1] = 0;
    if (gy) gy[0] = gy[w - 1] = 0;
    // Without the ix / iy planes, the CORDIC straight from the smoothed rows where the target
    // has that form (cordicDifferenceRow: the leading pixels it did, x0 - 1 of them); the rest
    // of the row (all of it elsewhere) as differences into 32-bit row buffers, then the CORDIC
    // over them in one vectorized call.
    const int x0 = (gx || gy) ? 1 : 1 + cordicDifferenceRow(up + 1, mid + 1, dn + 1, w - 2, mag + 1, th + 1);
    if (x0 >= w - 1) continue;
    const int n = w - 1 - x0;
    int32_t max_abs = 0;
    if (gx && gy) {
      max_abs = differenceRowStore(up + 1, mid + 1, dn + 1, w - 2, dx_row.data() + 1, dy_row.data() + 1, gx + 1,
                                   gy + 1);
    } else {
      max_abs = differenceRow(up + x0, mid + x0, dn + x0, n, dx_row.data() + x0, dy_row.data() + x0);
      if (gx) narrowRow(dx_row.data() + 1, w - 2, gx + 1);
      if (gy) narrowRow(dy_row.data() + 1, w - 2, gy + 1);
    }
    if (max_abs <= kCordicRowMaxAbs) {
      cordicRow(dx_row.data() + x0, dy_row.data() + x0, n, mag + x0, th + x0);
    } else {
      // Only reachable with smoothed values outside [0, 1]: the scalar model handles any input.
      for (int x = x0; x < w - 1; ++x) {
        const CordicResult r = cordicAtan2(dy_row[x], dx_row[x]);
        mag[x] = static_cast<int16_t>(std::min(r.magnitude_q13, 32767));
        th[x] = static_cast<int16_t>(r.theta_q13);
      }
    }
  }
  });
  return Status::Ok();
}

}  // namespace ravven_tag
#endif  // HWY_ONCE
