// Stage 3 `kirsch`: |N|, |NW|, |W|, |SW| compass responses (thesis 4.3.4.1, Fig. 4.12, 5.4.1),
// optionally symmetric (each with its opposite mask, KirschOptions).
// The row kernels are compiled once per SIMD target (simd.h): this file includes itself through
// Highway's foreach_target.h, and everything but the kernels is compiled once (HWY_ONCE).
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "src/kirsch.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <mutex>

#include "ravven_tag/kirsch.h"
#include "ravven_tag/parallel.h"
#if HWY_ARCH_X86_64
#include <immintrin.h>

#include "src/kernels_sse2.h"
#endif

HWY_BEFORE_NAMESPACE();
namespace ravven_tag {
namespace HWY_NAMESPACE {

// The 3x3 neighbourhood of pixel x of the middle row b (rows a above, c below), as the eight
// compass masks need it. Why 8A - 3T: with T the sum of all eight neighbours and A the sum of the
// three cells a mask weights 5, the mask is 5A - 3(T - A). Like the thesis's two-multiplier
// factorization, but one neighbourhood sum is shared by all directions. Why int16: T <= 2040, so
// 8A and 3T are <= 6120 and 8A - 3T = 5A - 3(T - A) lies in [-3825, 3825]; 16-bit lanes hold
// every intermediate exactly, twice the lanes of int. Inlined into the row kernels (compiled for
// each SIMD target); the sums a kernel does not use are not computed. The types (3T in 16 bits, the A
// sums promoted) are the ones the one-sided kernel had before it shared this: callgrind counts
// the same instructions for computeKirsch (12.91 M over 9 flight frames).
struct KirschCell {
  int16_t t3;          // 3 T
  int n, nw, w, sw;    // A of the thesis's four masks
  int s, se, e, ne;    // A of the opposite ones
};
__attribute__((always_inline)) inline KirschCell kirschCell(const uint8_t* a, const uint8_t* b, const uint8_t* c,
                                                            int x) {
  const int16_t al = a[x - 1], am = a[x], ar = a[x + 1];
  const int16_t bl = b[x - 1], br = b[x + 1];
  const int16_t cl = c[x - 1], cm = c[x], cr = c[x + 1];
  return {static_cast<int16_t>(3 * (al + am + ar + bl + br + cl + cm + cr)),
          al + am + ar, al + am + bl, al + bl + cl, bl + cl + cm,
          cl + cm + cr, cm + cr + br, ar + br + cr, am + ar + br};
}
// |8A - 3T|, in 16 bits as above.
__attribute__((always_inline)) inline uint16_t kirschMagnitude(int a, int16_t t3) {
  const int16_t v = static_cast<int16_t>(8 * a - t3);
  return static_cast<uint16_t>(v < 0 ? -v : v);
}

// One interior row, the thesis's one-sided planes.
void kirschRowImpl(const uint8_t* __restrict a, const uint8_t* __restrict b, const uint8_t* __restrict c, int n,
               uint16_t* __restrict on, uint16_t* __restrict onw, uint16_t* __restrict ow,
               uint16_t* __restrict osw) {
  for (int x = 1; x <= n; ++x) {
    const KirschCell k = kirschCell(a, b, c, x);
    on[x] = kirschMagnitude(k.n, k.t3);
    onw[x] = kirschMagnitude(k.nw, k.t3);
    ow[x] = kirschMagnitude(k.w, k.t3);
    osw[x] = kirschMagnitude(k.sw, k.t3);
  }
}

// One interior row, symmetric (KirschOptions::symmetric): each plane the larger magnitude of its
// mask and the opposite one.
void kirschRowSymmetricImpl(const uint8_t* __restrict a, const uint8_t* __restrict b, const uint8_t* __restrict c,
                        int n, uint16_t* __restrict on, uint16_t* __restrict onw, uint16_t* __restrict ow,
                        uint16_t* __restrict osw) {
  for (int x = 1; x <= n; ++x) {
    const KirschCell k = kirschCell(a, b, c, x);
    on[x] = std::max(kirschMagnitude(k.n, k.t3), kirschMagnitude(k.s, k.t3));
    onw[x] = std::max(kirschMagnitude(k.nw, k.t3), kirschMagnitude(k.se, k.t3));
    ow[x] = std::max(kirschMagnitude(k.w, k.t3), kirschMagnitude(k.e, k.t3));
    osw[x] = std::max(kirschMagnitude(k.sw, k.t3), kirschMagnitude(k.ne, k.t3));
  }
}

// Kirsch responses are <= kKirschMax < 4096, so blocks of 128 fit 32 bits (128 * 4095^2 < 2^31)
// and the squares are 16 x 16 -> 32-bit products (pmaddwd on x86: 16 lanes instead of 32-bit
// squares widened to 64). One pass: the row's maximum is taken on the way and a row with larger
// values (only from direct callers) is redone with the 64-bit loop (the 32-bit sums, unsigned so
// that they may wrap, are then dropped). Both are exact integer sums.
void kirschRowSumsImpl(const uint16_t* __restrict r, int n, uint64_t* sum, uint64_t* sumsq) {
  constexpr int kBlock = 128;
  uint64_t s1 = 0, s2 = 0;
  uint16_t max_v = 0;
  int start = 0;
#if RAVVEN_SSE2_KERNELS
  // GCC's SSE2 code for the loop below took 2.3 instructions a value (kernels_sse2.h: 0.8).
  uint32_t or_bits = 0;
  start = sse2::rowSums(r, n, &s1, &s2, &or_bits);
  if (or_bits >= 4096) max_v = 4096;
#endif
  for (int x0 = start; x0 < n; x0 += kBlock) {
    const int x1 = std::min(n, x0 + kBlock);
    uint32_t b1 = 0, b2 = 0;
    for (int x = x0; x < x1; ++x) {
      const uint16_t v = r[x];
      max_v = v > max_v ? v : max_v;
      const int16_t sv = static_cast<int16_t>(v);
      b1 += v;
      b2 += static_cast<uint32_t>(static_cast<int32_t>(sv) * sv);
    }
    s1 += b1;
    s2 += b2;
  }
  if (max_v >= 4096) {
    s1 = s2 = 0;
    for (int x = 0; x < n; ++x) {
      const uint32_t v = r[x];
      s1 += v;
      s2 += static_cast<uint64_t>(v * v);
    }
  }
  *sum += s1;
  *sumsq += s2;
}

// kirschRowImpl with kirschRowSumsImpl of its four rows in the same pass (the planes are not read
// again): where the SSE2 kernels run (kernels_sse2.h, kirschRowSummed) and on AVX2 and AVX3
// (kirschRowSummed16, AVX2 instructions), the whole groups there and the rest here; false (nothing done) on the
// other targets, where the caller runs the two. Same responses, same exact sums. callgrind,
// the bench's synthetic frames: Kirsch and its sums 5.66 -> 4.41 M instructions a frame on SSE2.
#if (HWY_TARGET == HWY_AVX2 || HWY_TARGET == HWY_AVX3)
// kernels_sse2.h's kirschRowSummed on 16 lanes of AVX2 (the same arithmetic and bounds, the last
// partial group the one that ends at n): pixels 1..n, returns the first pixel it did not do.
HWY_INLINE int kirschRowSummed16(const uint8_t* a, const uint8_t* b, const uint8_t* c, int n, uint16_t* const* o,
                                 uint64_t* sum, uint64_t* sumsq) {
  const __m256i zero = _mm256_setzero_si256();
  const __m256i ones = _mm256_set1_epi16(1);
  alignas(32) static constexpr int16_t kKeepFrom[32] = {0,  0,  0,  0,  0,  0,  0,  0,  0,  0,  0,
                                                        0,  0,  0,  0,  0,  -1, -1, -1, -1, -1, -1,
                                                        -1, -1, -1, -1, -1, -1, -1, -1, -1, -1};
  auto bytes = [](const uint8_t* p) {
    return _mm256_cvtepu8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p)));
  };
  auto fold = [](__m256i v) {
    alignas(32) uint32_t l[8];
    _mm256_store_si256(reinterpret_cast<__m256i*>(l), v);
    uint64_t t = 0;
    for (int i = 0; i < 8; ++i) t += l[i];
    return t;
  };
  __m256i s16[4] = {zero, zero, zero, zero}, s1[4] = {zero, zero, zero, zero}, s2[4] = {zero, zero, zero, zero};
  auto group = [&](int x, __m256i keep) {
    const __m256i al = bytes(a + x - 1), am = bytes(a + x), ar = bytes(a + x + 1);
    const __m256i bl = bytes(b + x - 1), br = bytes(b + x + 1);
    const __m256i cl = bytes(c + x - 1), cm = bytes(c + x), cr = bytes(c + x + 1);
    const __m256i p = _mm256_add_epi16(al, am);
    const __m256i q = _mm256_add_epi16(bl, cl);
    __m256i A[4];
    A[0] = _mm256_add_epi16(p, ar);  // N
    A[1] = _mm256_add_epi16(p, bl);  // NW
    A[2] = _mm256_add_epi16(al, q);  // W
    A[3] = _mm256_add_epi16(q, cm);  // SW
    const __m256i t = _mm256_add_epi16(_mm256_add_epi16(A[0], A[3]), _mm256_add_epi16(br, cr));
    const __m256i t3 = _mm256_add_epi16(_mm256_add_epi16(t, t), t);
    for (int d = 0; d < 4; ++d) {
      const __m256i m = _mm256_abs_epi16(_mm256_sub_epi16(_mm256_slli_epi16(A[d], 3), t3));
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(o[d] + x), m);
      const __m256i mk = _mm256_and_si256(m, keep);
      s16[d] = _mm256_add_epi16(s16[d], mk);
      s2[d] = _mm256_add_epi32(s2[d], _mm256_madd_epi16(mk, mk));
    }
  };
  auto flush16 = [&]() {
    for (int d = 0; d < 4; ++d) {
      s1[d] = _mm256_add_epi32(s1[d], _mm256_madd_epi16(s16[d], ones));
      s16[d] = zero;
    }
  };
  auto flush64 = [&]() {
    flush16();
    for (int d = 0; d < 4; ++d) {
      sum[d] += fold(s1[d]);
      sumsq[d] += fold(s2[d]);
      s1[d] = s2[d] = zero;
    }
  };
  const __m256i all = _mm256_set1_epi16(-1);
  int x = 1, groups = 0;
  for (; x + 16 <= n + 1; x += 16) {
    group(x, all);
    ++groups;
    if (groups % 8 == 0) flush16();
    if (groups % 64 == 0) flush64();
  }
  if (x <= n && n >= 16) {
    group(n + 1 - 16, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(kKeepFrom + (n + 1 - x))));
    x = n + 1;
  }
  flush64();
  return x;
}
#endif

bool kirschRowSummedImpl(const uint8_t* __restrict a, const uint8_t* __restrict b, const uint8_t* __restrict c,
                         int n, uint16_t* __restrict on, uint16_t* __restrict onw, uint16_t* __restrict ow,
                         uint16_t* __restrict osw, uint64_t* sum, uint64_t* sumsq) {
#if RAVVEN_SSE2_KERNELS || (HWY_TARGET == HWY_AVX2 || HWY_TARGET == HWY_AVX3)
  uint16_t* const o[4] = {on, onw, ow, osw};
#if (HWY_TARGET == HWY_AVX2 || HWY_TARGET == HWY_AVX3)
  const int x0 = kirschRowSummed16(a, b, c, n, o, sum, sumsq);
#else
  const int x0 = sse2::kirschRowSummed(a, b, c, n, o, sum, sumsq);
#endif
  for (int x = x0; x <= n; ++x) {
    const KirschCell k = kirschCell(a, b, c, x);
    const int cell[4] = {k.n, k.nw, k.w, k.sw};
    for (int d = 0; d < 4; ++d) {
      const uint16_t v = kirschMagnitude(cell[d], k.t3);
      o[d][x] = v;
      sum[d] += v;
      sumsq[d] += static_cast<uint64_t>(v) * v;
    }
  }
  return true;
#else
  (void)a, (void)b, (void)c, (void)n, (void)on, (void)onw, (void)ow, (void)osw, (void)sum, (void)sumsq;
  return false;
#endif
}

}  // namespace HWY_NAMESPACE
}  // namespace ravven_tag
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
#include "src/simd_dispatch.h"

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

RAVVEN_SIMD_EXPORT(kirschRowImpl);
RAVVEN_SIMD_EXPORT(kirschRowSymmetricImpl);
RAVVEN_SIMD_EXPORT(kirschRowSumsImpl);
RAVVEN_SIMD_EXPORT(kirschRowSummedImpl);

void kirschRowSums(const uint16_t* r, int n, uint64_t* sum, uint64_t* sumsq) {
  RAVVEN_SIMD_DISPATCH(kirschRowSumsImpl)(r, n, sum, sumsq);
}

void kirschRows(ImageView<const uint8_t> g, int y, const KirschOptions& options, uint16_t* const* rows) {
  const int w = g.width;
  const int h = g.height;
  if (y == 0 || y == h - 1 || w < 3) {
    for (int d = 0; d < kNumDirections; ++d) std::memset(rows[d], 0, sizeof(uint16_t) * static_cast<std::size_t>(w));
    return;
  }
  const uint8_t* a = g.row(y - 1);
  const uint8_t* b = g.row(y);
  const uint8_t* c = g.row(y + 1);
  for (int d = 0; d < kNumDirections; ++d) rows[d][0] = rows[d][w - 1] = 0;
  if (options.symmetric) {
    RAVVEN_SIMD_DISPATCH(kirschRowSymmetricImpl)(a, b, c, w - 2, rows[0], rows[1], rows[2], rows[3]);
  } else {
    RAVVEN_SIMD_DISPATCH(kirschRowImpl)(a, b, c, w - 2, rows[0], rows[1], rows[2], rows[3]);
  }
}

namespace {

// computeKirsch and kirschSums: rows in bands, each row into `rows_of(y, buffer)` (the planes'
// rows, or the band's row buffer) and, when sums is given, its interior summed; each band's sums
// are added to *sums at its end (integer sums: any order, same total).
template <typename RowsOf>
void kirschBands(ImageView<const uint8_t> g, int threads, const KirschOptions& options, bool row_buffers,
                 KirschSums* sums, const RowsOf& rows_of) {
  const int w = g.width;
  const int h = g.height;
  if (sums != nullptr) *sums = KirschSums();
  std::mutex sums_mutex;
  forBands(h, threads, [&](int y_begin, int y_end) {
    KirschRowBuffer buffer(row_buffers ? w : 0);
    KirschSums band;
    for (int y = y_begin; y < y_end; ++y) {
      const std::array<uint16_t*, kNumDirections> rows = rows_of(y, &buffer);
      const bool interior = y != 0 && y != h - 1 && w >= 3;
      if (sums != nullptr && interior && !options.symmetric) {
        for (int d = 0; d < kNumDirections; ++d) rows[d][0] = rows[d][w - 1] = 0;
        if (RAVVEN_SIMD_DISPATCH(kirschRowSummedImpl)(g.row(y - 1), g.row(y), g.row(y + 1), w - 2, rows[0], rows[1],
                                                      rows[2], rows[3], band.sum.data(), band.sumsq.data()))
          continue;
      }
      kirschRows(g, y, options, rows.data());
      if (sums == nullptr || !interior) continue;  // border rows add nothing
      for (int d = 0; d < kNumDirections; ++d) kirschRowSums(rows[d] + 1, w - 2, &band.sum[d], &band.sumsq[d]);
    }
    if (sums != nullptr) {
      const std::lock_guard<std::mutex> lock(sums_mutex);
      for (int d = 0; d < kNumDirections; ++d) sums->sum[d] += band.sum[d], sums->sumsq[d] += band.sumsq[d];
    }
  });
}

}  // namespace

Status computeKirsch(ImageView<const uint8_t> g, const std::array<ImageView<uint16_t>, kNumDirections>& out,
                     int threads, const KirschOptions& options, KirschSums* sums) {
  if (g.empty() || g.stride < g.width) return Status::Error(StatusCode::kInvalidArgument, "computeKirsch: empty input");
  for (const auto& o : out) {
    if (o.empty() || o.width != g.width || o.height != g.height || o.stride < o.width) {
      return Status::Error(StatusCode::kInvalidArgument, "computeKirsch: output size mismatch");
    }
  }
  kirschBands(g, threads, options, false, sums, [&](int y, KirschRowBuffer*) {
    return std::array<uint16_t*, kNumDirections>{out[0].row(y), out[1].row(y), out[2].row(y), out[3].row(y)};
  });
  return Status::Ok();
}

Status kirschSums(ImageView<const uint8_t> g, int threads, const KirschOptions& options, KirschSums* sums) {
  if (g.empty() || g.stride < g.width) return Status::Error(StatusCode::kInvalidArgument, "kirschSums: empty input");
  if (sums == nullptr) return Status::Error(StatusCode::kInvalidArgument, "kirschSums: null sums");
  kirschBands(g, threads, options, true, sums, [](int, KirschRowBuffer* buffer) {
    return std::array<uint16_t*, kNumDirections>{buffer->rows[0], buffer->rows[1], buffer->rows[2], buffer->rows[3]};
  });
  return Status::Ok();
}

}  // namespace ravven_tag
#endif  // HWY_ONCE
