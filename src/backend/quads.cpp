// Stage 6 `quads`: orientation (winding rule), collinear merge, connection through a grid,
// depth-4 loop search, corners from line intersections, sub-pixel edge refinement on the gray
// image (thesis 2.5, Table 2.3; Olson 2011; see quads.h for the steps and why).
#include "ravven_tag/quads.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <functional>
#include <cstdlib>
#include <cstring>
#include <unordered_map>
#include <vector>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "ravven_tag/fixed_point.h"
#include "ravven_tag/parallel.h"

namespace ravven_tag {

namespace {

constexpr double kDegToRad = M_PI / 180.0;

inline Point2d sub(const Point2d& a, const Point2d& b) { return {a.x - b.x, a.y - b.y}; }
inline double dot(const Point2d& a, const Point2d& b) { return a.x * b.x + a.y * b.y; }
inline double cross(const Point2d& a, const Point2d& b) { return a.x * b.y - a.y * b.x; }
inline double norm(const Point2d& a) { return std::sqrt(dot(a, a)); }
inline double dist(const Point2d& a, const Point2d& b) { return norm(sub(a, b)); }

// A line as a point and a unit direction.
struct Line {
  Point2d p, u;
};

bool intersect(const Line& a, const Line& b, Point2d* out) {
  const double den = cross(a.u, b.u);
  if (std::fabs(den) < 1e-9) return false;
  const double t = cross(sub(b.p, a.p), b.u) / den;
  *out = {a.p.x + t * a.u.x, a.p.y + t * a.u.y};
  return std::isfinite(out->x) && std::isfinite(out->y);
}

Line lineOf(const OrientedSegment& s) {
  const Point2d d = sub(s.end, s.start);
  const double n = norm(d);
  return {s.start, {d.x / n, d.y / n}};
}

// A run of indices in a flat array (a row of a compressed adjacency list).
struct IndexSpan {
  const int* first;
  const int* last;
  const int* begin() const { return first; }
  const int* end() const { return last; }
};

// Row i of the compressed list (begin, items): items[begin[i] .. begin[i + 1]).
IndexSpan rowOf(const std::vector<int>& begin, const std::vector<int>& items, std::size_t i) {
  return {items.data() + begin[i], items.data() + begin[i + 1]};
}

// Indices 0..key.size()-1 bucketed by key (0..buckets-1; a negative key is left out), each
// bucket in index order: bucket b is items[begin[b] .. begin[b + 1]). A counting sort.
void bucketIndices(const std::vector<int>& key, int buckets, std::vector<int>* begin, std::vector<int>* items) {
  begin->assign(static_cast<std::size_t>(buckets) + 1, 0);
  for (const int k : key)
    if (k >= 0) ++(*begin)[static_cast<std::size_t>(k) + 1];
  for (int b = 0; b < buckets; ++b) (*begin)[b + 1] += (*begin)[b];
  items->resize(static_cast<std::size_t>((*begin)[buckets]));
  std::vector<int> fill(begin->begin(), begin->end() - 1);
  for (std::size_t i = 0; i < key.size(); ++i)
    if (key[i] >= 0) (*items)[static_cast<std::size_t>(fill[key[i]]++)] = static_cast<int>(i);
}

// (key, index) pairs ordered by key alone (sorted stably: equal keys keep their order).
bool byKey(const std::pair<uint64_t, int>& x, const std::pair<uint64_t, int>& y) { return x.first < y.first; }

// Uniform grid over the image holding segment indices by a key point, for neighbour queries.
class PointGrid {
 public:
  PointGrid(double cell, const std::vector<Point2d>& points) : cell_(cell) {
    double max_x = 1, max_y = 1;
    for (const auto& p : points) max_x = std::max(max_x, p.x), max_y = std::max(max_y, p.y);
    cols_ = static_cast<int>(max_x / cell_) + 2;
    rows_ = static_cast<int>(max_y / cell_) + 2;
    std::vector<int> cell_of(points.size());
    for (std::size_t i = 0; i < points.size(); ++i) cell_of[i] = cellIndex(points[i]);
    bucketIndices(cell_of, cols_ * rows_, &start_, &items_);
  }

  template <typename F>
  void forNear(const Point2d& p, double radius, F f) const {
    const int x0 = std::max(0, static_cast<int>((p.x - radius) / cell_));
    const int x1 = std::min(cols_ - 1, static_cast<int>((p.x + radius) / cell_));
    const int y0 = std::max(0, static_cast<int>((p.y - radius) / cell_));
    const int y1 = std::min(rows_ - 1, static_cast<int>((p.y + radius) / cell_));
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        const int c = y * cols_ + x;
        for (int k = start_[c]; k < start_[c + 1]; ++k) f(items_[k]);
      }
  }

 private:
  int cellIndex(const Point2d& p) const {
    const int cx = std::min(cols_ - 1, std::max(0, static_cast<int>(p.x / cell_)));
    const int cy = std::min(rows_ - 1, std::max(0, static_cast<int>(p.y / cell_)));
    return cy * cols_ + cx;
  }
  double cell_;
  int cols_ = 0, rows_ = 0;
  std::vector<int> start_, items_;
};

// The point t px along a line (p, u) from p.
inline Point2d pointAt(const Line& l, double t) { return {l.p.x + t * l.u.x, l.p.y + t * l.u.y}; }
// A segment's line for the connection grid's stretches: lineOf's, with no direction for a
// segment of no length (whose stretch is then its start).
inline Line stretchLine(const Line& l, double len) { return len > 1e-9 ? l : Line{l.p, {0, 0}}; }

// How far (px) off a stretch the connection search's cells reach: a corner computed as the two
// lines' intersection lies on both up to rounding.
constexpr double kGridEps = 1.0;

// Uniform grid for the connection search: each segment is stored in the cells along the stretch
// of its line where a corner with a segment before it may lie (cornerFits: from `margin` before
// its start to `overshoot` of its length past it), and a query visits the cells along the
// stretch of the querying segment's line where a corner with a segment after it may lie. A corner
// is the two lines' intersection, on both stretches, so its cell is one that both cover: every
// pair cornerFits accepts is visited. Storing the stretch instead of the bounding box grown by
// the margin (as before) puts a segment in fewer cells, and a query meets fewer entries: the
// same children, found faster.
class SegmentGrid {
 public:
  // Each segment in the cells along its stretch (within `eps`); in a cell, in index order.
  // Stored flat (cell_begin_ / entries_: one allocation each, not one per cell).
  // lines[i]: segment i's line from its start (lineOf), len[i] its length.
  SegmentGrid(double cell, double eps, const std::vector<Line>& lines, const std::vector<double>& len,
              const std::vector<double>& margin, double overshoot)
      : cell_(cell) {
    std::vector<std::pair<Point2d, Point2d>> stretch(lines.size());
    double max_x = 1, max_y = 1;
    for (std::size_t i = 0; i < lines.size(); ++i) {
      const Line l = stretchLine(lines[i], len[i]);
      stretch[i] = {pointAt(l, -margin[i]), pointAt(l, overshoot * len[i])};
      max_x = std::max({max_x, stretch[i].first.x + eps, stretch[i].second.x + eps});
      max_y = std::max({max_y, stretch[i].first.y + eps, stretch[i].second.y + eps});
    }
    cols_ = static_cast<int>(max_x / cell_) + 2;
    rows_ = static_cast<int>(max_y / cell_) + 2;
    const std::size_t ncells = static_cast<std::size_t>(cols_) * rows_;
    // (cell, segment) pairs in segment order, then a counting sort by cell (stable: a cell's
    // segments in index order).
    std::vector<std::pair<uint32_t, int>> pairs;
    pairs.reserve(8 * lines.size());
    for (std::size_t i = 0; i < lines.size(); ++i)
      forCellsAlong(stretch[i].first, stretch[i].second, eps,
                    [&](std::size_t c) { pairs.emplace_back(static_cast<uint32_t>(c), static_cast<int>(i)); });
    cell_begin_.assign(ncells + 1, 0);
    for (const auto& pc : pairs) ++cell_begin_[pc.first + 1];
    for (std::size_t c = 0; c < ncells; ++c) cell_begin_[c + 1] += cell_begin_[c];
    entries_.resize(pairs.size());
    std::vector<uint32_t> fill(cell_begin_.begin(), cell_begin_.end() - 1);
    for (const auto& pc : pairs) entries_[fill[pc.first]++] = pc.second;
  }
  // Which segments a query has visited (a segment spans several cells): one per thread that
  // queries, so that queries from several threads share the grid.
  struct Visits {
    explicit Visits(std::size_t n) : stamp(n, 0) {}
    std::vector<uint32_t> stamp;
    uint32_t query = 0;
  };
  // Calls f(j) once for each segment stored in the cells that pass within `eps` of the line
  // segment p0 -> p1.
  template <typename F>
  void forAlong(const Point2d& p0, const Point2d& p1, double eps, Visits* visits, F f) const {
    const uint32_t q = ++visits->query;
    uint32_t* stamp = visits->stamp.data();
    forCellsAlong(p0, p1, eps, [&](std::size_t c) {
      for (uint32_t e = cell_begin_[c]; e < cell_begin_[c + 1]; ++e) {
        const int j = entries_[e];
        if (stamp[j] == q) continue;
        stamp[j] = q;
        f(j);
      }
    });
  }

 private:
  // g(cell) for every cell that passes within `eps` of the line segment p0 -> p1, row by row,
  // each row's cells left to right, each once; the cell of every point of the segment is one of
  // them (points outside the grid fall into its edge cells).
  template <typename G>
  void forCellsAlong(const Point2d& p0, const Point2d& p1, double eps, G g) const {
    const int r0 = clampRow(std::min(p0.y, p1.y) - eps), r1 = clampRow(std::max(p0.y, p1.y) + eps);
    const double dx = p1.x - p0.x, dy = p1.y - p0.y;
    for (int r = r0; r <= r1; ++r) {
      // The part of the segment with y in this row's band, grown by eps; the first and last rows
      // take all below / above them.
      double t0 = 0, t1 = 1;
      if (std::fabs(dy) > 1e-9) {
        const double b0 = r == r0 ? -1e300 : r * cell_ - eps, b1 = r == r1 ? 1e300 : (r + 1) * cell_ + eps;
        double ta = (b0 - p0.y) / dy, tb = (b1 - p0.y) / dy;
        if (ta > tb) std::swap(ta, tb);
        t0 = std::max(0.0, ta), t1 = std::min(1.0, tb);
        if (t0 > t1) continue;
      }
      const double xa = p0.x + t0 * dx, xb = p0.x + t1 * dx;
      const int c0 = clampCol(std::min(xa, xb) - eps), c1 = clampCol(std::max(xa, xb) + eps);
      for (int x = c0; x <= c1; ++x) g(static_cast<std::size_t>(r) * cols_ + x);
    }
  }
  int clampCol(double x) const { return std::min(cols_ - 1, std::max(0, static_cast<int>(x / cell_))); }
  int clampRow(double y) const { return std::min(rows_ - 1, std::max(0, static_cast<int>(y / cell_))); }
  double cell_;
  int cols_ = 0, rows_ = 0;
  std::vector<uint32_t> cell_begin_;
  std::vector<int> entries_;
};

// How far past a corner both segments must run for cornerFits to take it for a crossing, pixels:
// more than the blur of a tag's corner draws a segment on past it.
constexpr double kCrossingPx = 3.0;

// Where a corner between segment a (ending there) and b (starting there) may lie: on a's line
// past a's middle and at most `gap` beyond its end; on b's line at most `gap` before b's start
// and before b's middle. Either segment may overshoot the corner (an edge of the tag that runs on
// along a neighbouring edge of the same orientation, e.g. the side of the box a tag is printed on).
bool cornerFits(const Point2d& corner, const OrientedSegment& a, double len_a, const OrientedSegment& b,
                double len_b, double gap, double overshoot) {
  const Point2d ua{(a.end.x - a.start.x) / len_a, (a.end.y - a.start.y) / len_a};
  const Point2d ub{(b.end.x - b.start.x) / len_b, (b.end.y - b.start.y) / len_b};
  const double ta = (corner.x - a.start.x) * ua.x + (corner.y - a.start.y) * ua.y;
  const double tb = (corner.x - b.start.x) * ub.x + (corner.y - b.start.y) * ub.y;
  if (!(ta >= (1 - overshoot) * len_a && ta <= len_a + gap && tb >= -gap && tb <= overshoot * len_b)) return false;
  // Not both: a corner that both segments run on past is where two lines cross (a grid, a tiled
  // floor, a window's bars), not a corner of a tag, whose sides end there or, at most one of
  // them, run on along a straight edge beside it (the box edge, a row of tags). Through the
  // crossings of a grid every pair of its lines with every other closes a loop.
  return !(len_a - ta > kCrossingPx && tb > kCrossingPx);
}

// Bilinear sample of the gray image; false outside.
inline bool insideForSampling(const ImageView<const uint8_t>& g, double x, double y) {
  return x >= 0 && y >= 0 && x <= g.width - 1.001 && y <= g.height - 1.001;
}
// The bilinear sample at a point insideForSampling() accepted.
inline double sampleGrayInside(const ImageView<const uint8_t>& g, double x, double y) {
  const int ix = static_cast<int>(x), iy = static_cast<int>(y);
  const double fx = x - ix, fy = y - iy;
  const uint8_t* r0 = g.row(iy) + ix;
  const uint8_t* r1 = g.row(iy + 1) + ix;
  return (1 - fy) * ((1 - fx) * r0[0] + fx * r0[1]) + fy * ((1 - fx) * r1[0] + fx * r1[1]);
}
inline bool sampleGray(const ImageView<const uint8_t>& g, double x, double y, double* v) {
  if (!insideForSampling(g, x, y)) return false;
  *v = sampleGrayInside(g, x, y);
  return true;
}

#if defined(__SSE2__)
// sampleGrayInside at the two points (x[0], y[0]) and (x[1], y[1]), both inside: the same
// operations in the same order, two lanes at a time (SSE2 has no fused multiply-add), so the bits
// are the scalar ones.
inline __m128d sampleGrayInside2(const ImageView<const uint8_t>& g, __m128d x, __m128d y) {
  const __m128i ix = _mm_cvttpd_epi32(x), iy = _mm_cvttpd_epi32(y);
  const __m128d fx = _mm_sub_pd(x, _mm_cvtepi32_pd(ix)), fy = _mm_sub_pd(y, _mm_cvtepi32_pd(iy));
  const int x0 = _mm_cvtsi128_si32(ix), x1 = _mm_cvtsi128_si32(_mm_shuffle_epi32(ix, 1));
  const int y0 = _mm_cvtsi128_si32(iy), y1 = _mm_cvtsi128_si32(_mm_shuffle_epi32(iy, 1));
  // Each point's two pixel pairs (this row's and the next's) as one 32-bit word; the bytes of
  // both words interleaved and widened: 32-bit lanes (a0[0], a1[0], a0[1], a1[1]) and
  // (b0[0], b1[0], b0[1], b1[1]).
  auto pairsAt = [&](int x, int y) {
    uint16_t top, bottom;
    std::memcpy(&top, g.row(y) + x, 2);
    std::memcpy(&bottom, g.row(y + 1) + x, 2);
    return _mm_cvtsi32_si128(static_cast<int>(top | (static_cast<uint32_t>(bottom) << 16)));
  };
  const __m128i zero = _mm_setzero_si128();
  const __m128i words = _mm_unpacklo_epi8(_mm_unpacklo_epi8(pairsAt(x0, y0), pairsAt(x1, y1)), zero);
  const __m128i upper = _mm_unpacklo_epi16(words, zero), lower = _mm_unpackhi_epi16(words, zero);
  const __m128d v00 = _mm_cvtepi32_pd(upper), v01 = _mm_cvtepi32_pd(_mm_shuffle_epi32(upper, 0xEE));
  const __m128d v10 = _mm_cvtepi32_pd(lower), v11 = _mm_cvtepi32_pd(_mm_shuffle_epi32(lower, 0xEE));
  const __m128d one = _mm_set1_pd(1.0);
  const __m128d gx = _mm_sub_pd(one, fx), gy = _mm_sub_pd(one, fy);
  const __m128d top = _mm_add_pd(_mm_mul_pd(gx, v00), _mm_mul_pd(fx, v01));
  const __m128d bottom = _mm_add_pd(_mm_mul_pd(gx, v10), _mm_mul_pd(fx, v11));
  return _mm_add_pd(_mm_mul_pd(gy, top), _mm_mul_pd(fy, bottom));
}
#endif

// sampleGray at (x0, y0) and (x1, y1): false (and nothing written) unless both are inside.
inline bool sampleGrayPair(const ImageView<const uint8_t>& g, double x0, double y0, double x1, double y1, double* v0,
                           double* v1) {
  if (!insideForSampling(g, x0, y0) || !insideForSampling(g, x1, y1)) return false;
#if defined(__SSE2__)
  double v[2];
  _mm_storeu_pd(v, sampleGrayInside2(g, _mm_set_pd(x1, x0), _mm_set_pd(y1, y0)));
  *v0 = v[0];
  *v1 = v[1];
#else
  *v0 = sampleGrayInside(g, x0, y0);
  *v1 = sampleGrayInside(g, x1, y1);
#endif
  return true;
}

// out[i] = sampleGrayInside(g, p + ((i - origin) * step) n) for i in [first, last], every point
// inside (insideForSampling), two points at a time where SSE2 is there (x86-64: always), with
// the scalar bits. Refinement samples its edge profiles so, most of its time.
inline void sampleLineInside(const ImageView<const uint8_t>& g, const Point2d& p, const Point2d& n, int origin,
                             double step, int first, int last, double* out) {
  int i = first;
#if defined(__SSE2__)
  const __m128d px = _mm_set1_pd(p.x), py = _mm_set1_pd(p.y), nx = _mm_set1_pd(n.x), ny = _mm_set1_pd(n.y);
  const __m128d st = _mm_set1_pd(step);
  for (; i < last; i += 2) {
    const __m128d s = _mm_mul_pd(_mm_cvtepi32_pd(_mm_set_epi32(0, 0, i + 1 - origin, i - origin)), st);
    _mm_storeu_pd(out + i, sampleGrayInside2(g, _mm_add_pd(px, _mm_mul_pd(s, nx)), _mm_add_pd(py, _mm_mul_pd(s, ny))));
  }
#endif
  for (; i <= last; ++i) {
    const double s = (i - origin) * step;
    out[i] = sampleGrayInside(g, p.x + s * n.x, p.y + s * n.y);
  }
}

// Locates one edge of the quad (from a to b, its inside on the left) to sub-pixel precision.
// `sign` is +1 when the inside is the dark side, -1 when it is the light side (Quad::light_inside).
// refineEdge's scratch, kept from call to call (eight calls per candidate quad, hundreds of
// candidates a frame: fresh vectors each were a tenth of the stage's instructions).
struct EdgePoint {
  double x, y, w;
};
struct EdgeScratch {
  std::vector<double> profile, rise;
  std::vector<EdgePoint> pts;
};

bool refineEdge(const ImageView<const uint8_t>& g, const Point2d& a, const Point2d& b, double search,
                double extent, double sign, int max_samples, EdgeScratch* scratch, Line* out) {
  const Point2d d = sub(b, a);
  const double len = norm(d);
  if (len < 4) return false;
  const Point2d u{d.x / len, d.y / len};
  const Point2d n_out{-u.y, u.x};  // from the inside to the outside
  const int samples = std::clamp(static_cast<int>(len / 2), 6, max_samples);
  constexpr double kStep = 0.5;
  const int steps = static_cast<int>(search / kStep);
  // The profile reaches `extent` (>= search) each side: the peak is looked for within the
  // search range, the ramp it sits on may run on beyond it.
  const int wide = std::max(steps, static_cast<int>(extent / kStep));
  const int lo = wide - steps;  // first index of the search range (profile index of s = -search - 0.5)
  // Every entry of profile and rise that is read was written before for this sample point, so
  // the scratch needs no clearing (its sizes only grow).
  std::vector<double>& profile = scratch->profile;
  std::vector<double>& rise = scratch->rise;
  std::vector<EdgePoint>& pts = scratch->pts;
  const std::size_t profile_size = static_cast<std::size_t>(2 * wide + 3);
  if (profile.size() < profile_size) profile.resize(profile_size), rise.resize(profile_size);
  pts.clear();
  for (int k = 0; k < samples; ++k) {
    // Skip the ends: near a corner the profile sees the other edge too.
    const double t = 0.12 + 0.76 * (k + 0.5) / samples;
    const Point2d p{a.x + t * d.x, a.y + t * d.y};
    const int np = static_cast<int>(profile_size);
    // Profile index i samples the normal at s = (i - wide - 1) * kStep.
    auto posAt = [&](int i) {
      const double s = (i - wide - 1) * kStep;
      return Point2d{p.x + s * n_out.x, p.y + s * n_out.y};
    };
    // The search range first; the rest of the profile only as the run around the peak reaches it.
    auto sampleAt = [&](int i) {
      const Point2d q = posAt(i);
      return sampleGray(g, q.x, q.y, &profile[i]);
    };
    int s_lo = lo, s_hi = np - 1 - lo;  // sampled: [s_lo, s_hi]
    // p + s * n_out is monotonic in s in floating point too, so the whole range is inside the
    // image when both of its ends are (and the sample point is skipped when either is not: as
    // sampling each point and stopping at the first outside would do).
    const Point2d e0 = posAt(s_lo), e1 = posAt(s_hi);
    if (!insideForSampling(g, e0.x, e0.y) || !insideForSampling(g, e1.x, e1.y)) continue;
    double* const prof = profile.data();
    double* const rs = rise.data();
    sampleLineInside(g, p, n_out, wide + 1, kStep, s_lo, s_hi, prof);
    // The rise over the search range (s_lo = lo, s_hi = np - 1 - lo here) and its strongest
    // point, from the inside's tone to the outside's.
    int best = -1;
    double best_v = 0;
    for (int i = s_lo + 1; i < s_hi; ++i) {
      const double v = sign * (prof[i + 1] - prof[i - 1]);
      rs[i] = v;
      if (v > best_v) best_v = v, best = i;
    }
    if (best < lo + 2 || best > np - lo - 3 || best_v < 4.0) continue;
    // The edge is the centre of the rise around that peak: the centroid of the rise above half
    // the peak, over the run of samples that stay above it. On a sharp edge the run is a pixel or
    // two and this is the peak to sub-pixel precision; on an edge smeared by motion the rise is a
    // plateau as wide as the smear, its peak is wherever the noise puts it, and its centre is
    // where the edge was in the middle of the exposure.
    const double half = 0.5 * best_v;
    int l = best, r = best;
    while (l > 1) {
      if (l - 2 < s_lo) {
        if (!sampleAt(l - 2)) break;
        s_lo = l - 2;
        rise[l - 1] = sign * (profile[l] - profile[l - 2]);
      }
      if (rise[l - 1] < half) break;
      --l;
    }
    while (r < np - 2) {
      if (r + 2 > s_hi) {
        if (!sampleAt(r + 2)) break;
        s_hi = r + 2;
        rise[r + 1] = sign * (profile[r + 2] - profile[r]);
      }
      if (rise[r + 1] < half) break;
      ++r;
    }
    double sw = 0, si = 0;
    for (int i = l; i <= r; ++i) sw += rise[i] - half, si += (rise[i] - half) * i;
    const double s = (si / sw - wide - 1) * kStep;
    const double ex = p.x + s * n_out.x, ey = p.y + s * n_out.y;
    pts.push_back({ex, ey, best_v});
  }
  // Weighted total least squares over the edge points: the principal direction of the scatter.
  auto fit = [&](Line* line) {
    double sw = 0, sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
    for (const EdgePoint& e : pts)
      sw += e.w, sx += e.w * e.x, sy += e.w * e.y, sxx += e.w * e.x * e.x, syy += e.w * e.y * e.y,
          sxy += e.w * e.x * e.y;
    if (pts.size() < 3 || sw <= 0) return false;
    const double mx = sx / sw, my = sy / sw;
    const double cxx = sxx / sw - mx * mx, cyy = syy / sw - my * my, cxy = sxy / sw - mx * my;
    const double angle = 0.5 * std::atan2(2 * cxy, cxx - cyy);
    Point2d dir{std::cos(angle), std::sin(angle)};
    if (dot(dir, u) < 0) dir = {-dir.x, -dir.y};
    *line = {{mx, my}, dir};
    return true;
  };
  Line line;
  if (!fit(&line)) return false;
  // Once more without the points far off the first line: on a small tag a sample near a data
  // cell can lock onto that cell's edge, which has the same polarity, and tilt the whole line.
  double ss = 0;
  for (const EdgePoint& e : pts) ss += std::pow(cross(line.u, Point2d{e.x - line.p.x, e.y - line.p.y}), 2);
  const double keep = std::max(0.75, 2.5 * std::sqrt(ss / static_cast<double>(pts.size())));
  const std::size_t before = pts.size();
  pts.erase(std::remove_if(pts.begin(), pts.end(),
                           [&](const EdgePoint& e) {
                             return std::fabs(cross(line.u, Point2d{e.x - line.p.x, e.y - line.p.y})) > keep;
                           }),
            pts.end());
  if (pts.size() != before && !fit(&line)) return false;
  if (dot(line.u, u) < std::cos(20 * kDegToRad)) return false;  // the fit turned away: not this edge
  *out = line;
  return true;
}

bool convexCcw(const Quad& q, double min_area) {
  double area2 = 0;
  for (int i = 0; i < 4; ++i) {
    const Point2d& a = q.p[i];
    const Point2d& b = q.p[(i + 1) % 4];
    const Point2d& c = q.p[(i + 2) % 4];
    // Counter-clockwise on the screen (y down) turns have a negative cross product.
    if (cross(sub(b, a), sub(c, b)) >= 0) return false;
    area2 += cross(a, b);
  }
  return -0.5 * area2 >= min_area;
}

// A candidate's outline, for the containment test of the waves (findQuads in quads.h).
constexpr double kPieceArea = 0.7;
struct QuadShape {
  Quad q;
  double area = 0, cx = 0, cy = 0, x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  QuadShape() = default;
  explicit QuadShape(const Quad& quad) : q(quad) {
    x0 = x1 = q.p[0].x;
    y0 = y1 = q.p[0].y;
    double a2 = 0;
    for (int k = 0; k < 4; ++k) {
      const Point2d& p = q.p[k];
      const Point2d& n = q.p[(k + 1) % 4];
      a2 += p.x * n.y - n.x * p.y;
      cx += 0.25 * p.x, cy += 0.25 * p.y;
      x0 = std::min(x0, p.x), x1 = std::max(x1, p.x), y0 = std::min(y0, p.y), y1 = std::max(y1, p.y);
    }
    area = 0.5 * std::fabs(a2);
  }
  // True when `l` is a piece of this quad: under kPieceArea of its area (two loops of one tag's
  // outline are not), every corner inside it grown by a tenth of its side (a border cell is an
  // eighth of a tag; the next tag is at least two cells away).
  bool holds(const QuadShape& l) const { return l.area < kPieceArea * area && covers(l); }
  // True when every corner of `l` lies inside this quad grown by a tenth of its side: `l` is
  // this quad again or a piece of it, whatever its area.
  bool covers(const QuadShape& l) const {
    const double grow = 0.1 * std::sqrt(area);
    if (l.x0 < x0 - grow || l.x1 > x1 + grow || l.y0 < y0 - grow || l.y1 > y1 + grow) return false;
    for (int k = 0; k < 4; ++k) {
      const Point2d& a = q.p[k];
      const Point2d e = sub(q.p[(k + 1) % 4], a);
      const double len = norm(e);
      if (!(len > 0)) return false;
      const double inside = cross(e, Point2d{cx - a.x, cy - a.y}) > 0 ? 1.0 : -1.0;
      for (const Point2d& p : l.q.p) {
        if (inside * cross(e, sub(p, a)) / len < -grow) return false;
      }
    }
    return true;
  }
};

bool sameQuad(const Quad& a, const Quad& b, double tol) {
  for (int shift = 0; shift < 4; ++shift) {
    bool all = true;
    for (int i = 0; i < 4 && all; ++i) all = dist(a.p[i], b.p[(i + shift) % 4]) <= tol;
    if (all) return true;
  }
  return false;
}

// The key of grid cell (cx, cy) in a map of cells.
uint64_t cellKey(long cx, long cy) {
  return (static_cast<uint64_t>(static_cast<uint32_t>(cx)) << 32) | static_cast<uint32_t>(cy);
}

// The centroid of a quad's corners.
Point2d centroidOf(const Quad& q) {
  return {0.25 * (q.p[0].x + q.p[1].x + q.p[2].x + q.p[3].x), 0.25 * (q.p[0].y + q.p[1].y + q.p[2].y + q.p[3].y)};
}

// The quads output so far by the cell of their corners' centroid, for the near-copy test of the
// output (sameQuad within kNearCopyPx: the centroids are then that close too, so a quad's copies
// lie in its cell or a neighbour). A scan over the whole output instead grew with the square of
// the quads of a busy frame.
constexpr double kNearCopyPx = 0.5;
class OutputIndex {
 public:
  explicit OutputIndex(const std::vector<Quad>* out) : out_(out) {
    for (std::size_t i = 0; i < out->size(); ++i) add(static_cast<int>(i));
  }
  // Adds (*out)[i].
  void add(int i) {
    const std::pair<long, long> c = cellOf((*out_)[static_cast<std::size_t>(i)]);
    cells_[cellKey(c.first, c.second)].push_back(i);
  }
  // True when an indexed quad has q's corners (within kNearCopyPx).
  bool holdsCopy(const Quad& q) const {
    const std::pair<long, long> c = cellOf(q);
    for (long dx = -1; dx <= 1; ++dx) {
      for (long dy = -1; dy <= 1; ++dy) {
        const auto it = cells_.find(cellKey(c.first + dx, c.second + dy));
        if (it == cells_.end()) continue;
        for (int i : it->second)
          if (sameQuad((*out_)[static_cast<std::size_t>(i)], q, kNearCopyPx)) return true;
      }
    }
    return false;
  }

 private:
  static constexpr double kCell = 4.0;  // > 2 kNearCopyPx
  static std::pair<long, long> cellOf(const Quad& q) {
    const Point2d m = centroidOf(q);
    return {static_cast<long>(std::floor(m.x / kCell)), static_cast<long>(std::floor(m.y / kCell))};
  }
  const std::vector<Quad>* out_;
  std::unordered_map<uint64_t, std::vector<int>> cells_;
};

}  // namespace

namespace {

// Contrast across the segment (right side minus left side) `offset` px to each side, at 1/4, 1/2
// and 3/4 of its length; 0 when the three disagree in sign or one is weaker than `min_contrast`. (Measured on the peer
// photos: five samples with a 3-of-5 vote find fewer tags, 47 against 49 of 58, because more
// stray segments then compete for the collinear merges.)
double sideContrastAt(const ImageView<const uint8_t>& g, const Point2d& a, const Point2d& b, double min_contrast,
                      double offset) {
  const Point2d d = sub(b, a);
  const double n = norm(d);
  const Point2d left{d.y / n, -d.x / n};
  double sum = 0;
  int sign = 0;
  for (double t : {0.25, 0.5, 0.75}) {
    const Point2d p{a.x + t * d.x, a.y + t * d.y};
    double l = 0, r = 0;
    if (!sampleGrayPair(g, p.x + offset * left.x, p.y + offset * left.y, p.x - offset * left.x, p.y - offset * left.y,
                        &l, &r))
      return 0;
    const double c = r - l;
    if (std::fabs(c) < min_contrast) return 0;
    const int s = c > 0 ? 1 : -1;
    if (sign != 0 && s != sign) return 0;
    sign = s;
    sum += c;
  }
  return sum;
}

// Sampled 2 px to each side, and where that fails 1.25 px: on a small tag the black border is
// only about 2 px wide, and 2 px inside lands on a data cell.
double sideContrast(const ImageView<const uint8_t>& g, const Point2d& a, const Point2d& b, double min_contrast) {
  const double c = sideContrastAt(g, a, b, min_contrast, 2.0);
  return c != 0 ? c : sideContrastAt(g, a, b, min_contrast, 1.25);
}

// The stretches of the line a -> b along which the contrast across it keeps one sign and at
// least `min_contrast` (sampled every pixel, 2 px to each side, else 1.25 px; one weak sample
// is bridged), at least `min_len` long and shorter than the whole line.
std::vector<std::pair<Point2d, Point2d>> contrastRuns(const ImageView<const uint8_t>& g, const Point2d& a,
                                                      const Point2d& b, double min_contrast, double min_len) {
  std::vector<std::pair<Point2d, Point2d>> runs;
  const Point2d d = sub(b, a);
  const double n = norm(d);
  const Point2d u{d.x / n, d.y / n};
  const Point2d left{u.y, -u.x};
  const int steps = static_cast<int>(n);
  auto signAt = [&](double t) {
    const Point2d p{a.x + t * u.x, a.y + t * u.y};
    for (double off : {2.0, 1.25}) {
      double l = 0, r = 0;
      if (!sampleGrayPair(g, p.x + off * left.x, p.y + off * left.y, p.x - off * left.x, p.y - off * left.y, &l, &r))
        return 0;
      if (std::fabs(r - l) >= min_contrast) return r > l ? 1 : -1;
    }
    return 0;
  };
  int run_sign = 0, run_begin = 0, run_end = 0, weak = 0;
  auto close = [&]() {
    if (run_sign != 0 && run_end - run_begin >= min_len && run_end - run_begin < steps - 1)
      runs.push_back({{a.x + run_begin * u.x, a.y + run_begin * u.y}, {a.x + run_end * u.x, a.y + run_end * u.y}});
    run_sign = 0;
    weak = 0;
  };
  for (int i = 0; i <= steps; ++i) {
    const int s = signAt(i);
    if (s != 0 && s == run_sign) {
      run_end = i;
      weak = 0;
    } else if (s == 0 && run_sign != 0 && weak == 0) {
      weak = 1;
    } else {
      close();
      if (s != 0) run_sign = s, run_begin = run_end = i;
    }
  }
  close();
  return runs;
}

}  // namespace

// Shortest blob line whose bend bendByGray looks for, pixels.
constexpr double kMinBendSearchPx = 40.0;

// A bend that no extremum of the eight reaches: a flat corner (165 degrees and more) of a tag
// seen nearly edge-on, whose two legs run between the same extrema, so that the blob's line is
// the chord from one acute corner to the other. Such a chord lies inside the tag (a convex
// outline), so the edge lies on its bright side: it is located at five points across the chord
// a -> b, from 2 px behind it to a sixth of the length ahead along the blob's gradient direction
// `theta`, as the outermost dark-to-bright rise of at least half the strongest (the border's
// outer edge; a tag's data cells are inside it). The point farthest off the chord is the corner
// when it stands off by `wanted` or more and the others lie on the two legs from it to the ends.
bool bendByGray(const ImageView<const uint8_t>& g, const Point2d& a, const Point2d& b, double theta, double wanted,
                Point2d* corner) {
  const Point2d d = sub(b, a);
  const double len = norm(d);
  Point2d n{-d.y / len, d.x / len};
  if (dot(n, Point2d{std::cos(theta), std::sin(theta)}) < 0) n = {-n.x, -n.y};  // dark -> bright
  constexpr double kStep = 0.5;
  constexpr int kBehind = 4;  // samples behind the chord (2 px)
  const int ahead = static_cast<int>(std::min(len / 6, 24.0) / kStep);
  const int np = kBehind + ahead + 1;  // at most kBehind + 48 + 1
  std::array<double, kBehind + 48 + 1> v{};
  std::array<double, 5> off{};
  std::array<Point2d, 5> at{};
  for (int k = 0; k < 5; ++k) {
    const double t = (k + 1) / 6.0;
    at[k] = {a.x + t * d.x, a.y + t * d.y};
    // The profile's ends inside the image: every point between is (as in refineEdge).
    const double s0 = -kBehind * kStep, s1 = ahead * kStep;
    if (!insideForSampling(g, at[k].x + s0 * n.x, at[k].y + s0 * n.y) ||
        !insideForSampling(g, at[k].x + s1 * n.x, at[k].y + s1 * n.y))
      return false;
    sampleLineInside(g, at[k], n, kBehind, kStep, 0, np - 1, v.data());
    double strongest = 0;
    for (int i = 1; i + 1 < np; ++i) strongest = std::max(strongest, v[i + 1] - v[i - 1]);
    if (strongest < 8.0) return false;  // no edge there
    int outer = -1;
    for (int i = np - 2; i >= 1 && outer < 0; --i) {
      const double r = v[i + 1] - v[i - 1];
      const double next = i + 2 < np ? v[i + 2] - v[i] : 0;  // the rise one step further out
      if (r >= 0.5 * strongest && r >= next) outer = i;
    }
    off[k] = (outer - kBehind) * kStep;
  }
  int k = 0;
  for (int j = 1; j < 5; ++j)
    if (off[j] > off[k]) k = j;
  if (k == 0 || k == 4 || off[k] < wanted) return false;
  // Two straight legs from the chord's ends to the corner: the offset falls linearly to 0 at
  // both ends. An edge parallel to the chord, or one that wanders, is no bend of this blob.
  const double tk = (k + 1) / 6.0;
  for (int j = 0; j < 5; ++j) {
    const double tj = (j + 1) / 6.0;
    const double expected = off[k] * (j < k ? tj / tk : (1 - tj) / (1 - tk));
    if (std::fabs(off[j] - expected) > std::max(1.5, 0.25 * off[k])) return false;
  }
  *corner = {at[k].x + off[k] * n.x, at[k].y + off[k] * n.y};
  return true;
}

// The segments of one direction's list (and the legs of its L-shaped blobs), oriented and
// filtered, appended to *raw in list order.
void orientList(const SegmentList& list, std::size_t first, std::size_t end, ImageView<const uint8_t> gray,
                const QuadOptions& o, std::vector<OrientedSegment>* out) {
  const double min_align = std::cos(o.max_theta_misalignment_deg * kDegToRad);
  std::vector<OrientedSegment>& raw = *out;
  // Orients the line a -> b (by the gray image, else by theta) and keeps it when it passes.
  std::function<bool(const Point2d&, const Point2d&, double, bool)> add;
  add = [&](const Point2d& a, const Point2d& b, double theta, bool split_runs) {
    if (std::abs(a.x - b.x) + std::abs(a.y - b.y) < o.min_segment_length) return false;
    OrientedSegment os{a, b, theta};
    const Point2d d = sub(os.end, os.start);
    const double n = norm(d);
    const Point2d left{d.y / n, -d.x / n};  // left of travel on the screen (y down)
    if (!gray.empty()) {
      const double contrast = sideContrast(gray, os.start, os.end, o.min_contrast);
      if (contrast == 0) {
        // A long blob that follows a tag's edge and then runs on along something else (a row
        // of tags on one baseline, the edge of the box a tag is printed on) fails the test as a
        // whole; the stretches of it with one steady contrast are candidate edges of their own.
        if (split_runs && n >= 3.0 * o.min_segment_length)
          for (const auto& run : contrastRuns(gray, a, b, o.min_contrast, o.min_segment_length))
            add(run.first, run.second, theta, false);
        return false;
      }
      // Dark on the left: the right side must be the brighter one.
      if (contrast < 0) std::swap(os.start, os.end);
      os.theta = std::atan2(contrast > 0 ? -left.y : left.y, contrast > 0 ? -left.x : left.x);
    } else {
      const Point2d g{std::cos(os.theta), std::sin(os.theta)};
      const double align = dot(g, left);
      if (std::fabs(align) < min_align) return false;
      // Dark on the left means the gradient (dark -> bright) points to the right.
      if (align > 0) std::swap(os.start, os.end);
    }
    raw.push_back(os);
    return true;
  };
  auto point = [](const FeaturePoint& p) { return Point2d{static_cast<double>(p.x), static_cast<double>(p.y)}; };
  {
    const bool have_features = list.features.size() == list.segments.size();
    for (std::size_t i = first; i < end; ++i) {
      const LineSegment& s = list.segments[i];
      const Point2d a{static_cast<double>(s.x0), static_cast<double>(s.y0)};
      const Point2d b{static_cast<double>(s.x1), static_cast<double>(s.y1)};
      add(a, b, q13ToDouble(s.theta_q13), true);
      if (!have_features || gray.empty()) continue;
      // An L-shaped blob: two edges joined at a corner whose normals fall in one plane's window
      // (an obtuse corner of a strongly foreshortened tag). Its longest line is the hypotenuse;
      // the corner is the extremum (of the eight) farthest from it: try both legs.
      const BlobFeatures& f = list.features[i];
      const Point2d ext[8] = {point(f.min_x),   point(f.max_x),   point(f.min_y),    point(f.max_y),
                              point(f.min_sum), point(f.max_sum), point(f.min_diff), point(f.max_diff)};
      const Point2d d = sub(b, a);
      const double len = norm(d);
      if (len < 2 * o.min_segment_length) continue;
      // A bend of a few pixels on a long blob can still pass the contrast test as one line (a
      // flat corner of a strongly tilted tag): then the legs are added beside it. The corner must
      // stand off the hypotenuse by 6% of its length (and 3 px): two equal legs meeting at 160
      // degrees stand off by 9%, a tag's 162-degree corner between legs of 66 and 146 px seen
      // from 83 degrees within a metre by 6.9%. (At 15%, a threshold from before, the 150-degree
      // corners of tags tilted past 70 degrees were lost: 7 tags of the synthetic set that
      // AprilTag 3 finds; at 8% where the hypotenuse failed the contrast test, 2 of the bench's
      // 15 steepest tags within a metre. Every leg still has to pass the contrast test.)
      int corner = -1;
      const double wanted = std::max(3.0, 0.06 * len);
      double best = wanted;
      for (const Point2d& q : ext) {
        const double off = std::fabs(cross(d, sub(q, a))) / len;
        if (off > best) best = off, corner = static_cast<int>(&q - ext);
      }
      Point2d c{};
      if (corner >= 0) {
        c = ext[corner];
      } else if (len < kMinBendSearchPx || !bendByGray(gray, a, b, q13ToDouble(s.theta_q13), wanted, &c)) {
        continue;
      }
      add(a, c, q13ToDouble(s.theta_q13), true);
      add(c, b, q13ToDouble(s.theta_q13), true);
    }
  }
}

// Gaps of the collinear merge longer than this (pixels) must show the pieces' edge.
constexpr double kMergeGapCheckPx = 1.5;

void orientSegments(const std::array<SegmentList, kNumDirections>& segments, ImageView<const uint8_t> gray,
                    const QuadOptions& o, std::vector<OrientedSegment>* out, QuadCounters* counters) {
  out->clear();
  // Each segment is oriented on its own: pieces of each direction's list (four per list with
  // several threads: the lists differ in length and cost, and four lists on two threads left
  // one idle), drawn as threads come free, joined in direction and list order (one thread's
  // output). Heavy flight frames, 2 threads: 0.177 ms for whole lists, one thread 0.213.
  const int pieces = o.threads > 1 ? 4 : 1;
  std::vector<std::vector<OrientedSegment>> per_piece(static_cast<std::size_t>(kNumDirections * pieces));
  forChunks(kNumDirections * pieces, o.threads, kNumDirections * pieces, [&](int begin, int end) {
    for (int c = begin; c < end; ++c) {
      const SegmentList& list = segments[c / pieces];
      const std::size_t n = list.segments.size(), k = static_cast<std::size_t>(c % pieces);
      orientList(list, n * k / pieces, n * (k + 1) / pieces, gray, o, &per_piece[static_cast<std::size_t>(c)]);
    }
  });
  std::vector<OrientedSegment> raw;
  std::size_t total = 0;
  for (const auto& l : per_piece) total += l.size();
  raw.reserve(total);
  for (const auto& l : per_piece) raw.insert(raw.end(), l.begin(), l.end());
  if (counters)
    for (int d = 0; d < kNumDirections; ++d) counters->segments_in += static_cast<uint32_t>(segments[d].segments.size());
  if (counters) counters->segments_used += static_cast<uint32_t>(raw.size());

  // Collinear merge: link each segment's end to the nearest start of a nearly parallel,
  // nearly collinear segment ahead of it; chains become one segment.
  std::vector<Point2d> starts(raw.size());
  for (std::size_t i = 0; i < raw.size(); ++i) starts[i] = raw[i].start;
  const PointGrid grid(std::max(8.0, o.merge_gap_px), starts);
  const double cos_merge = std::cos(o.merge_angle_deg * kDegToRad);
  // Each segment's nearest successor (independent queries, in bands), then the links in order:
  // a successor already claimed by an earlier segment stays with it.
  // The unit vector of each theta too, for the chains' mean direction below (the same values
  // as computed there, off the serial part).
  std::vector<int> successor(raw.size(), -1);
  std::vector<Point2d> theta_unit(raw.size());
  forChunks(static_cast<int>(raw.size()), o.threads, 4 * o.threads, [&](int begin, int end) {
    for (int i = begin; i < end; ++i) {
      theta_unit[i] = {std::cos(raw[i].theta), std::sin(raw[i].theta)};
      const Line la = lineOf(raw[i]);
      int best = -1;
      double best_d = o.merge_gap_px;
      grid.forNear(raw[i].end, o.merge_gap_px, [&](int j) {
        if (j == i) return;
        const Line lb = lineOf(raw[j]);
        if (dot(la.u, lb.u) < cos_merge) return;
        const Point2d gap = sub(raw[j].start, raw[i].end);
        const double along = dot(gap, la.u);
        const double across = std::fabs(cross(la.u, gap));
        if (along < -3.0 || across > 2.0) return;
        const double dd = norm(gap);
        // Across a gap of more than a pixel or two the gray image must show the same edge (the
        // pieces' contrast, dark on the left): an edge broken by noise or a threshold does, the
        // edges of a row of dark cells with light lines between them (or of a line broken by the
        // lines crossing it) do not, and merged they become long lines through a grid.
        if (!gray.empty() && along > kMergeGapCheckPx &&
            !(sideContrast(gray, raw[i].end, raw[j].start, o.min_contrast) > 0 ||
              sideContrastAt(gray, raw[i].end, raw[j].start, o.min_contrast, 3.0) > 0))
          return;
        if (dd <= best_d) best_d = dd, best = j;
      });
      successor[i] = best;
    }
  });
  std::vector<int> next(raw.size(), -1), prev(raw.size(), -1);
  for (std::size_t i = 0; i < raw.size(); ++i) {
    const int best = successor[i];
    if (best >= 0 && prev[best] < 0) {
      next[i] = best;
      prev[best] = static_cast<int>(i);
    }
  }
  std::vector<uint8_t> done(raw.size(), 0);
  for (std::size_t i = 0; i < raw.size(); ++i) {
    if (done[i] || prev[i] >= 0) continue;  // chain heads only (cycles are handled below)
    OrientedSegment m = raw[i];
    double sc = theta_unit[i].x, ss = theta_unit[i].y;
    done[i] = 1;
    for (int j = next[i]; j >= 0 && !done[j]; j = next[j]) {
      done[j] = 1;
      m.end = raw[j].end;
      sc += theta_unit[j].x, ss += theta_unit[j].y;
    }
    m.theta = std::atan2(ss, sc);
    out->push_back(m);
  }
  for (std::size_t i = 0; i < raw.size(); ++i)
    if (!done[i]) out->push_back(raw[i]);  // segments on a cycle of merges (degenerate), as they are
  if (counters) counters->segments_merged += static_cast<uint32_t>(out->size());
}

// The unit square (0,0) (1,0) (1,1) (0,1) onto the quad's corners p[0..3] (square-to-quad
// projective map); false when degenerate.
bool squareToQuad(const Quad& q, std::array<double, 9>* h) {
  const double x0 = q.p[0].x, y0 = q.p[0].y, x1 = q.p[1].x, y1 = q.p[1].y;
  const double x2 = q.p[2].x, y2 = q.p[2].y, x3 = q.p[3].x, y3 = q.p[3].y;
  const double sx = x0 - x1 + x2 - x3, sy = y0 - y1 + y2 - y3;
  const double dx1 = x1 - x2, dx2 = x3 - x2, dy1 = y1 - y2, dy2 = y3 - y2;
  const double den = dx1 * dy2 - dx2 * dy1;
  if (!(std::fabs(den) > 1e-12)) return false;
  const double g = (sx * dy2 - dx2 * sy) / den, hh = (dx1 * sy - sx * dy1) / den;
  *h = {x1 - x0 + g * x1, x3 - x0 + hh * x3, x0, y1 - y0 + g * y1, y3 - y0 + hh * y3, y0, g, hh, 1.0};
  return true;
}

// The image point of the unit-square point (u, v) under squareToQuad's map h; false behind the
// camera (w <= 0).
inline bool squareToImage(const std::array<double, 9>& h, double u, double v, double* x, double* y) {
  const double w = h[6] * u + h[7] * v + h[8];
  if (!(w > 0)) return false;
  *x = (h[0] * u + h[1] * v + h[2]) / w;
  *y = (h[3] * u + h[4] * v + h[5]) / w;
  return true;
}

// A square seen in perspective: opposite sides within a factor kMinOppositeRatio of each other
// (the far side of a tag at 3x the near side's depth), and no side under kMinAspect of the
// longest (a tag seen 84 degrees off its normal). Slivers and near-triangles that close through a
// tag's data cells or along a smeared edge fail this.
constexpr double kMinOppositeRatio = 0.3;
constexpr double kMinAspect = 0.1;
bool plausibleShape(const Quad& q) {
  double side[4];
  for (int k = 0; k < 4; ++k) side[k] = dist(q.p[k], q.p[(k + 1) % 4]);
  const double longest = std::max(std::max(side[0], side[1]), std::max(side[2], side[3]));
  for (int k = 0; k < 2; ++k) {
    if (std::min(side[k], side[k + 2]) < kMinOppositeRatio * std::max(side[k], side[k + 2])) return false;
  }
  for (double l : side)
    if (l < kMinAspect * longest) return false;
  return true;
}

// Candidates whose corners are all within this of a group leader's are refined through it: 2 px,
// or an eighth of the leader's shortest side (a tag's loop found through different pieces of its
// edges has corners that far apart before refinement; the next quad of the same polarity, the
// border's inner edge, is a border cell away, i.e. 0.125 of the side along each axis and
// 0.18 at the corner).
double groupTolerance(const Quad& q) {
  double shortest = 1e300;
  for (int k = 0; k < 4; ++k) shortest = std::min(shortest, dist(q.p[k], q.p[(k + 1) % 4]));
  return std::max(2.0, 0.12 * shortest);
}

// Depth of the contrast ring below which interiorHasTwoTones cannot tell a quad without the
// border's contrast from a small blurred one, pixels.
constexpr double kRingUndecidedPx = 2.0;

// min_interior_range_fraction's test (quads.h): true when the quad has two tones inside, or
// when its edge contrast is too low to tell.
bool interiorHasTwoTones(const ImageView<const uint8_t>& g, const Quad& q, double fraction, double min_contrast) {
  std::array<double, 9> h;
  if (!squareToQuad(q, &h)) return true;
  auto toImage = [&](double u, double v, double* x, double* y) { return squareToImage(h, u, v, x, y); };
  auto at = [&](double u, double v, double* out) {
    double x = 0, y = 0;
    return toImage(u, v, &x, &y) && sampleGray(g, x, y, out);
  };
  // Contrast across the edges: a ring a sixteenth of the side outside against one inside, three
  // samples per side. On a side whose ring lies within kRingUndecidedPx of the unrefined edge (a
  // small or foreshortened quad: the ring is on the edge's blur) the contrast cannot tell; a side
  // whose ring lies deeper lies inside the border band (an eighth of the side) and shows the
  // border's contrast on a tag of these layouts. A quad with two sides without it is cut (one
  // may lack it on a tag: a tag cut by the image border): the rectangles of a grid or a tiled
  // floor bounded by the outer edges of its lines, whose rings lie in the cells (on a line grid,
  // every strip of cells between two lines with every other: nearly all of a frame's candidates
  // and its refinement time).
  double out_sum = 0, in_sum = 0;
  int n = 0;
  std::array<double, 4> side_out{}, side_in{};
  std::array<bool, 4> decided{};
  for (double t : {0.25, 0.5, 0.75}) {
    const double ring[4][4] = {{t, -0.0625, t, 0.0625}, {1.0625, t, 0.9375, t}, {t, 1.0625, t, 0.9375},
                               {-0.0625, t, 0.0625, t}};
    for (int k = 0; k < 4; ++k) {
      const auto& r = ring[k];
      double o = 0, i = 0, xo = 0, yo = 0, xi = 0, yi = 0;
      if (!toImage(r[0], r[1], &xo, &yo) || !toImage(r[2], r[3], &xi, &yi) ||
          !sampleGrayPair(g, xo, yo, xi, yi, &o, &i))
        return true;
      out_sum += o, in_sum += i, ++n;
      side_out[k] += o, side_in[k] += i;
      if (t == 0.5) decided[k] = 0.5 * std::hypot(xo - xi, yo - yi) >= kRingUndecidedPx;
    }
  }
  int without = 0;
  for (int k = 0; k < 4; ++k) without += decided[k] && !((side_out[k] - side_in[k]) / 3 > min_contrast);
  if (without >= 2) return false;
  const double contrast = (out_sum - in_sum) / n;
  if (!(contrast > min_contrast)) return true;  // too low to tell (every side undecided or weak)
  // The range only grows, and a sample outside the image also answers true: so the first
  // sample that makes the range wide enough ends the test with the answer of all 36 (on a tag,
  // within the first few data cells).
  const double wanted = fraction * contrast;
  double lo = 1e9, hi = -1e9;
  for (int a = 0; a < 6; ++a) {
    for (int b = 0; b < 6; ++b) {
      double v = 0;
      if (!at(0.2 + 0.12 * a, 0.2 + 0.12 * b, &v)) return true;
      lo = std::min(lo, v), hi = std::max(hi, v);
      if (hi - lo >= wanted) return true;
    }
  }
  return false;
}

Status checkQuadOptions(const QuadOptions& q) {
  if (q.min_segment_length < 1 || !(q.max_gap_fraction >= 0) || !(q.min_gap_px >= 0) ||
      !(q.min_area_px2 >= 0) || !(q.refine_search_px > 0) || q.max_quads < 0 ||
      !(q.merge_gap_px >= 0) || !(q.merge_angle_deg >= 0) || !(q.min_contrast >= 0) ||
      !(q.max_overshoot_fraction >= 0.5 && q.max_overshoot_fraction < 1) || q.threads < 1 ||
      !(q.min_interior_range_fraction >= 0 && q.min_interior_range_fraction <= 1) ||
      q.border_cells < 0 || q.border_cells > 64 ||
      q.threads > kMaxThreads) {
    return Status::Error(StatusCode::kInvalidArgument, "quads: an option is out of range");
  }
  return Status::Ok();
}

// Half-width of the widest ramp refinement follows, pixels: a 12 px motion smear.
constexpr double kMaxRampHalfWidthPx = 6.0;
// Points located per edge (one every 2 px of it, at least 6): at most 20 in the first pass, whose
// lines only start the second, at most 48 in the second. The first pass is most quads' last on
// frames of grids and tiles (they fail it, or the border-ring test after it). 20 there instead
// of 48 finds the same tags on the flight bag, the peer photos and the synthetic frames, with
// corners as close to the truth within noise (flight bag mean error 0.0762 -> 0.0764 px), and
// saves a tenth to a fifth of the instructions of frames full of grid or tile edges.
constexpr int kFirstPassSamples = 20;
constexpr int kSecondPassSamples = 48;

constexpr double kBorderRingUndecidedPx = 1.0;

// For each side (edge i from p[i] to p[i + 1]), how many of 8 points along it lack the contrast
// between the cell rings `depth` (of the side) inside and outside it (QuadOptions::border_cells);
// points outside the image, or too near the edge to tell, count as having it.
std::array<int, 4> borderRingGaps(const ImageView<const uint8_t>& g, const Quad& q, double depth, double min_contrast) {
  std::array<int, 4> gaps_of_side{8, 8, 8, 8};
  std::array<double, 9> h;
  if (!squareToQuad(q, &h)) return gaps_of_side;
  const double sign = q.light_inside ? -1.0 : 1.0;
  for (int k = 0; k < 4; ++k) {
    int gaps = 0;
    for (int j = 0; j < 8; ++j) {
      const double t = (j + 0.5) / 8;
      const double ring[4][4] = {{t, -depth, t, depth},
                                 {1 + depth, t, 1 - depth, t},
                                 {t, 1 + depth, t, 1 - depth},
                                 {-depth, t, depth, t}};
      const double* r = ring[k];
      double xo = 0, yo = 0, xi = 0, yi = 0;
      if (!squareToImage(h, r[0], r[1], &xo, &yo) || !squareToImage(h, r[2], r[3], &xi, &yi)) continue;
      // A point whose rings lie within kBorderRingUndecidedPx of the edge (a cell of under two
      // pixels: a small or foreshortened tag) cannot tell: the edge's blur is there.
      if (0.5 * std::hypot(xo - xi, yo - yi) < kBorderRingUndecidedPx) continue;
      double o = 0, i = 0;
      if (!sampleGrayPair(g, xo, yo, xi, yi, &o, &i)) continue;
      gaps += !(sign * (o - i) > min_contrast);
    }
    gaps_of_side[k] = gaps;
  }
  return gaps_of_side;
}

// A side of 8 ring points with this many gaps lacks the border (QuadOptions::border_cells).
constexpr int kBorderRingMaxGaps = 2;
// How many sides lack it: after the second pass one drops the quad, after the first too when
// every side is at least kStrictRingSidePx long. A smaller quad's first-pass corners can still be
// a few pixels off where a side was a guess (on the peer photos, tags of 16-40 px seen at an
// angle): there two sides drop it.
int sidesWithoutBorder(const std::array<int, 4>& gaps) {
  return static_cast<int>(std::count_if(gaps.begin(), gaps.end(), [](int n) { return n >= kBorderRingMaxGaps; }));
}
constexpr double kStrictRingSidePx = 24.0;
int sidesThatDrop(const Quad& q, bool first_pass) {
  if (!first_pass) return 1;
  double shortest = 1e300;
  for (int k = 0; k < 4; ++k) shortest = std::min(shortest, dist(q.p[k], q.p[(k + 1) % 4]));
  return shortest >= kStrictRingSidePx ? 1 : 2;
}

namespace {
enum class Refined { kOk, kNoEdge, kNoBorder };

// refineQuad; with border_cells > 0, the border-ring test after each pass (sidesThatDrop).
Refined refineQuadChecked(ImageView<const uint8_t> gray, double search_px, Quad* quad, int first_edge,
                          int border_cells, double min_contrast) {
  thread_local EdgeScratch scratch;
  Quad q = *quad;
  // Across edge i the search stays within a sixth of the two sides next to it: the black border
  // is an eighth of the tag wide (tag36h11 and the other standard families) and the next edge
  // of the same polarity, a data cell's, lies a quarter inside. A wider search on a small or
  // foreshortened tag can lock onto that cell.
  std::array<double, 4> cap;
  for (int i = 0; i < 4; ++i)
    cap[i] = std::max(1.0, std::min(dist(q.p[(i + 3) % 4], q.p[i]), dist(q.p[(i + 1) % 4], q.p[(i + 2) % 4])) / 6);
  // How far a corner may move: a few search widths, or a tenth of its longer side. A corner
  // from an open end (three-side completion, a segment that stops short of the corner) can be
  // well off on a large tag while each edge line is found within the search range.
  std::array<double, 4> walk;
  for (int i = 0; i < 4; ++i)
    walk[i] = std::max(2 * search_px + 2,
                       0.1 * std::max(dist(q.p[(i + 3) % 4], q.p[i]), dist(q.p[i], q.p[(i + 1) % 4])));
  // Two passes: the second starts from the first's corners with half the search range.
  bool first_pass = true;
  for (double search : {search_px, std::max(1.0, search_px / 2)}) {
    std::array<Line, 4> lines;
    for (int k = 0; k < 4; ++k) {
      const int i = (first_edge + k) & 3;
      const double s = std::min(search, cap[i]);
      // The rise around the peak may be followed for up to a border cell (an eighth of the tag)
      // each side: a smeared edge's ramp, but not on into the data cells.
      const double extent = std::clamp(0.75 * cap[i], s, kMaxRampHalfWidthPx);
      if (!refineEdge(gray, q.p[i], q.p[(i + 1) % 4], s, extent, q.light_inside ? -1.0 : 1.0,
                      first_pass ? kFirstPassSamples : kSecondPassSamples, &scratch, &lines[i]))
        return Refined::kNoEdge;
    }
    Quad r = q;
    for (int i = 0; i < 4; ++i) {
      if (!intersect(lines[(i + 3) % 4], lines[i], &r.p[i])) return Refined::kNoEdge;
      if (dist(r.p[i], quad->p[i]) > walk[i]) return Refined::kNoEdge;  // walked away
    }
    if (border_cells > 0 &&
        sidesWithoutBorder(borderRingGaps(gray, r, 0.5 / border_cells, 0.5 * min_contrast)) >= sidesThatDrop(r, first_pass))
      return Refined::kNoBorder;
    q = r;
    first_pass = false;
  }
  *quad = q;
  return Refined::kOk;
}
}  // namespace

bool refineQuad(ImageView<const uint8_t> gray, double search_px, Quad* quad, int first_edge) {
  return refineQuadChecked(gray, search_px, quad, first_edge, 0, 0) == Refined::kOk;
}

namespace {
void quadsOfPolarity(const std::vector<OrientedSegment>& segs, ImageView<const uint8_t> gray, const QuadOptions& o,
                     bool light, std::vector<Quad>* out, QuadCounters* counters, const QuadVisitor* visit);
}  // namespace

Status findQuads(const std::array<SegmentList, kNumDirections>& segments, ImageView<const uint8_t> gray,
                 const QuadOptions& o, std::vector<Quad>* out, QuadCounters* counters, const QuadVisitor* visit) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "findQuads: null output");
  out->clear();
  const Status valid = checkQuadOptions(o);
  if (!valid.ok()) return valid;
  QuadCounters local;
  QuadCounters& c = counters ? *counters : local;
  c = QuadCounters();
  if (o.refine_edges && (gray.empty() || gray.stride < gray.width)) {
    return Status::Error(StatusCode::kInvalidArgument, "findQuads: refinement needs the gray image");
  }
  std::vector<OrientedSegment> segs;
  orientSegments(segments, gray, o, &segs, &c);
  if (o.polarity != QuadPolarity::kLightInside) quadsOfPolarity(segs, gray, o, false, out, &c, visit);
  if (o.polarity != QuadPolarity::kDarkInside) {
    // Light inside: the same search over the segments turned round (the light side on the left),
    // so that the loops it closes counter-clockwise have the light side inside.
    for (OrientedSegment& s : segs) {
      std::swap(s.start, s.end);
      s.theta = s.theta > 0 ? s.theta - M_PI : s.theta + M_PI;
    }
    quadsOfPolarity(segs, gray, o, true, out, &c, visit);
  }
  c.quads = static_cast<uint32_t>(out->size());
  return Status::Ok();
}

namespace {

// Candidate states of quadsOfPolarity's cuts.
enum : uint8_t { kCut = 0, kPending = 1 };

// Steps 4-5 for one polarity (quadsOfPolarity): the candidates in the order found, the loops
// first, then the three-side completions; returns the number of loops. Counts into `c`.
std::size_t findCandidates(const std::vector<OrientedSegment>& segs, const QuadOptions& o, bool light,
                           std::vector<Quad>* candidates, QuadCounters& c) {
  const std::size_t n = segs.size();
  std::vector<double> len(n);
  std::vector<Line> lines(n);
  for (std::size_t i = 0; i < n; ++i) {
    len[i] = dist(segs[i].start, segs[i].end);
    lines[i] = lineOf(segs[i]);
  }
  // Children: segments turning left by min_turn_deg .. 180 - min_turn_deg degrees whose line meets this one's near its end
  // and near their own start (cornerFits), found through a grid of the stretches where such a
  // corner may lie (SegmentGrid). The gap is at most max(min_gap, fraction * len) of either
  // segment: each is stored with that margin before its start, and queries with it past its end.
  std::vector<double> margin(n);
  for (std::size_t i = 0; i < n; ++i) margin[i] = std::max(o.min_gap_px, o.max_gap_fraction * len[i]);
  const SegmentGrid grid(16.0, kGridEps, lines, len, margin, o.max_overshoot_fraction);
  // The searches below are independent per segment: bands of segments (four per thread, drawn
  // as threads come free: their costs differ) on o.threads threads, each band's results in its
  // own lists, joined in band order (the same lists as one thread).
  const int bands = o.threads > 1 ? std::clamp(4 * o.threads, 1, std::min(kMaxChunks, std::max<int>(1, static_cast<int>(n)))) : 1;
  auto bandBegin = [&](int b) { return static_cast<int>(static_cast<long long>(n) * b / bands); };
  // f(band, first, end) for every band [first, end) of segments, on the threads.
  auto inBands = [&](const auto& f) {
    forChunks(bands, o.threads, bands, [&](int b_begin, int b_end) {
      for (int b = b_begin; b < b_end; ++b) f(b, bandBegin(b), bandBegin(b + 1));
    });
  };
  // Flat (child_begin / child_list, each segment's children by index): one allocation, not one
  // per segment.
  std::vector<int> child_begin(n + 1, 0), child_list;
  {
    std::vector<std::vector<int>> band_children(static_cast<std::size_t>(bands));
    const double min_sin = std::sin(o.min_turn_deg * kDegToRad);
    inBands([&](int b, int first_segment, int end_segment) {
      SegmentGrid::Visits visits(n);
      std::vector<int>& list = band_children[static_cast<std::size_t>(b)];
      list.reserve(4 * static_cast<std::size_t>(end_segment - first_segment));
      for (int i = first_segment; i < end_segment; ++i) {
        const std::size_t first = list.size();
        child_begin[static_cast<std::size_t>(i)] = static_cast<int>(first);  // within the band, for now
        // Where a child's corner may lie (cornerFits): on this segment's line from (1 - overshoot)
        // of its length to its end plus the largest gap; every child is stored (with its margin)
        // in the cell that holds the corner, so only the cells along that stretch are visited.
        const Line l = stretchLine(lines[i], len[i]);
        const Point2d p0 = pointAt(l, (1 - o.max_overshoot_fraction) * len[i]);
        const Point2d p1 = pointAt(l, len[i] + margin[i]);
        grid.forAlong(p0, p1, kGridEps, &visits, [&](int j) {
          if (j == i) return;
          if (cross(lines[i].u, lines[j].u) > -min_sin) return;  // must turn left on the screen
          const double gap = std::max(o.min_gap_px, o.max_gap_fraction * std::min(len[i], len[j]));
          Point2d corner;
          if (!intersect(lines[i], lines[j], &corner) ||
              !cornerFits(corner, segs[i], len[i], segs[j], len[j], gap, o.max_overshoot_fraction))
            return;
          list.push_back(j);
        });
        std::sort(list.begin() + static_cast<std::ptrdiff_t>(first), list.end());  // by index, as segments come
      }
    });
    std::size_t total = 0;
    for (const auto& l : band_children) total += l.size();
    child_list.reserve(total);
    for (int b = 0; b < bands; ++b) {
      const int offset = static_cast<int>(child_list.size());
      for (int i = bandBegin(b); i < bandBegin(b + 1); ++i) child_begin[static_cast<std::size_t>(i)] += offset;
      const auto& l = band_children[static_cast<std::size_t>(b)];
      child_list.insert(child_list.end(), l.begin(), l.end());
    }
  }
  child_begin[n] = static_cast<int>(child_list.size());
  const auto children = [&](std::size_t i) { return rowOf(child_begin, child_list, i); };
  // Depth-4 loop search; the first segment has the smallest index, so each loop is found once.
  // Every three consecutive sides of a loop are remembered with the loop's quad, so that the
  // completion below does not refine the same quad again from each of its four three-side chains
  // (it still tries a chain whose closing side differs from the loop's fourth side).
  std::vector<Quad>& quads = *candidates;
  // (key, quad) of every three consecutive sides of a loop, in the order found; sorted by key
  // (stably: the first loop of a chain is the one looked up) before the completions.
  std::vector<std::pair<uint64_t, int>> in_loop;
  auto chainKey = [](int x, int y, int z) {
    return (static_cast<uint64_t>(x) << 42) | (static_cast<uint64_t>(y) << 21) | static_cast<uint64_t>(z);
  };
  // What one band of first segments finds: quads in order, their chain keys (quad index within
  // the band), and its counts.
  struct BandQuads {
    std::vector<Quad> quads;
    std::vector<std::pair<uint64_t, int>> in_loop;
    uint32_t loops = 0, rejected = 0, completed = 0;
  };
  std::vector<BandQuads> found(static_cast<std::size_t>(bands));
  // Joins the bands' quads onto `quads` in band order, their keys onto `in_loop` (if given).
  auto join = [&](std::vector<std::pair<uint64_t, int>>* keys) {
    for (BandQuads& f : found) {
      const int offset = static_cast<int>(quads.size());
      quads.insert(quads.end(), f.quads.begin(), f.quads.end());
      if (keys != nullptr)
        for (const auto& k : f.in_loop) keys->emplace_back(k.first, k.second + offset);
      c.loops += f.loops, c.rejected += f.rejected, c.completed += f.completed;
      f = BandQuads();
    }
  };
  inBands([&](int band, int first_segment, int end_segment) {
    BandQuads& f = found[static_cast<std::size_t>(band)];
    for (int a = first_segment; a < end_segment; ++a) {
      for (int b : children(a)) {
        if (b <= a) continue;
        for (int cc : children(b)) {
          if (cc <= a) continue;
          for (int d : children(cc)) {
            if (d <= a || d == b) continue;
            const IndexSpan kids = children(d);
            if (std::find(kids.begin(), kids.end(), a) == kids.end()) continue;
            ++f.loops;
            const int loop[4] = {a, b, cc, d};
            Quad q;
            q.light_inside = light;
            bool ok = true;
            for (int k = 0; k < 4 && ok; ++k) {
              // Corner k sits between segment k-1 and segment k.
              ok = intersect(lines[loop[(k + 3) % 4]], lines[loop[k]], &q.p[k]);
            }
            if (!ok || !convexCcw(q, o.min_area_px2)) {
              ++f.rejected;
              continue;
            }
            for (int k = 0; k < 4; ++k)
              f.in_loop.emplace_back(chainKey(loop[k], loop[(k + 1) % 4], loop[(k + 2) % 4]),
                                     static_cast<int>(f.quads.size()));
            f.quads.push_back(q);
          }
        }
      }
    }
  });
  join(&in_loop);
  // Three sides found, the fourth missing (on small tags one side often gives no usable
  // segment: its band merges with a neighbouring edge): close a -> b -> c with the line from c's
  // end to a's start, when the result looks like a quad (the closing side between half and twice
  // the length of the side opposite it). Only kept if refinement then finds all four edges on the
  // gray image, and the decoder still has to read a code in it.
  const std::size_t complete_quads = quads.size();
  std::stable_sort(in_loop.begin(), in_loop.end(), byKey);
  if (o.complete_three_sides && o.refine_edges) {
    inBands([&](int band, int first_segment, int end_segment) {
      BandQuads& f = found[static_cast<std::size_t>(band)];
      for (int a = first_segment; a < end_segment; ++a) {
        for (int b : children(a)) {
          for (int cc : children(b)) {
            if (cc == a) continue;
            Point2d ab, bc;
            if (!intersect(lines[a], lines[b], &ab) || !intersect(lines[b], lines[cc], &bc)) continue;
            const Point2d cd = segs[cc].end, da = segs[a].start;
            const double closing = dist(cd, da), opposite = dist(ab, bc);
            if (!(closing > 0.5 * opposite && closing < 2.0 * opposite)) continue;
            // Each of the three segments covers at least half its side: chains of short pieces
            // through a tag's data cells close into long thin quads that rarely do, and there are
            // many of them on a floor of tags (most of this stage's time before this test).
            if (len[a] < 0.5 * dist(da, ab) || len[b] < 0.5 * opposite || len[cc] < 0.5 * dist(bc, cd)) continue;
            Quad q;
            q.p = {da, ab, bc, cd};
            q.light_inside = light;
            if (!convexCcw(q, o.min_area_px2)) continue;
            const std::pair<uint64_t, int> key{chainKey(a, b, cc), 0};
            const auto loop = std::lower_bound(in_loop.begin(), in_loop.end(), key, byKey);
            if (loop != in_loop.end() && loop->first == key.first && sameQuad(quads[loop->second], q, 3.0)) continue;
            ++f.completed;
            f.quads.push_back(q);
          }
        }
      }
    });
    join(nullptr);
  }
  return complete_quads;
}

// The cuts 1 and 2 before refinement (quadsOfPolarity): a candidate that fails one gets kCut.
void cutCandidates(const std::vector<Quad>& quads, std::size_t complete_quads, ImageView<const uint8_t> gray,
                   const QuadOptions& o, double sign, std::vector<uint8_t>* state_out, QuadCounters& c) {
  std::vector<uint8_t>& state = *state_out;
  const int nq = static_cast<int>(quads.size());
  std::atomic<uint32_t> no_contrast{0}, flat{0};
  forChunks(nq, o.threads, 8 * o.threads, [&](int begin, int end) {
    for (int qi = begin; qi < end; ++qi) {
      // A loop's four sides are segments, each with the border's contrast when it was oriented;
      // at the loop's corners (unrefined: lines may sit a pixel or two off the edge) each must
      // still show it, sampled 2, 1.25 or 3 px each side. A completion is not tested here:
      // its closing side is a guess, and refinement confirms it.
      if (!plausibleShape(quads[qi])) {
        state[qi] = kCut;
        ++no_contrast;
        continue;
      }
      bool edges = true;
      for (int k = 0; k < 4 && edges && static_cast<std::size_t>(qi) < complete_quads; ++k) {
        const Point2d& p0 = quads[qi].p[k];
        const Point2d& p1 = quads[qi].p[(k + 1) % 4];
        edges = sign * sideContrast(gray, p0, p1, o.min_contrast) > 0 ||
                sign * sideContrastAt(gray, p0, p1, o.min_contrast, 3.0) > 0;
      }
      if (!edges) {
        state[qi] = kCut;
        ++no_contrast;
      } else if (o.min_interior_range_fraction > 0 &&
                 !interiorHasTwoTones(gray, quads[qi], o.min_interior_range_fraction, o.min_contrast)) {
        state[qi] = kCut;
        ++flat;
      }
    }
  });
  c.no_contrast += no_contrast;
  c.flat_interior += flat;
}

// Cut 3's groups of the candidates not cut: group[qi] for each (-1 for a cut one), numbered in
// the order their leaders came; returns the number of groups.
int groupCandidates(const std::vector<Quad>& quads, const std::vector<uint8_t>& state, ImageView<const uint8_t> gray,
                    std::vector<int>* group_out) {
  const int nq = static_cast<int>(quads.size());
  // Groups: a grid of corner centroids (cells of 8 px; a match within 8 px of every corner has
  // its centroid in this cell or a neighbour; larger tolerances group less, never wrongly).
  // A cell's leaders in the order they came: first_leader / last_leader per cell, next_leader
  // per candidate (a list threaded through the candidates, no vector per cell). The cells over
  // the image and a margin of 8 cells are an array; a centroid beyond it (a quad mostly off the
  // image) has its cell in a map: the same cells either way (the map for all of them cost a
  // tenth of this stage on frames of 30 tags).
  std::vector<int>& group = *group_out;
  group.assign(quads.size(), -1);
  std::vector<int> next_leader(quads.size(), -1);
  int groups = 0;
  constexpr long kGroupCell = 8, kGroupMargin = 8;
  const long grid_w = (gray.width + kGroupCell - 1) / kGroupCell + 2 * kGroupMargin;
  const long grid_h = (gray.height + kGroupCell - 1) / kGroupCell + 2 * kGroupMargin;
  std::vector<std::pair<int, int>> dense_cells(static_cast<std::size_t>(grid_w * grid_h), {-1, -1});
  std::unordered_map<uint64_t, std::pair<int, int>> far_cells;
  // Cell (cx, cy)'s (first, last) leader; nullptr when it has none, unless `create`.
  auto cellAt = [&](long cx, long cy, bool create) -> std::pair<int, int>* {
    const long ix = cx + kGroupMargin, iy = cy + kGroupMargin;
    if (ix >= 0 && ix < grid_w && iy >= 0 && iy < grid_h) {
      std::pair<int, int>* e = &dense_cells[static_cast<std::size_t>(iy * grid_w + ix)];
      return create || e->first >= 0 ? e : nullptr;
    }
    if (create) return &far_cells.emplace(cellKey(cx, cy), std::make_pair(-1, -1)).first->second;
    const auto it = far_cells.find(cellKey(cx, cy));
    return it == far_cells.end() ? nullptr : &it->second;
  };
  for (int qi = 0; qi < nq; ++qi) {
    if (state[qi] == kCut) continue;
    const Quad& q = quads[qi];
    const Point2d m = centroidOf(q);
    const long cx = static_cast<long>(std::floor(m.x / kGroupCell)), cy = static_cast<long>(std::floor(m.y / kGroupCell));
    for (long dx = -1; dx <= 1 && group[qi] < 0; ++dx) {
      for (long dy = -1; dy <= 1 && group[qi] < 0; ++dy) {
        const std::pair<int, int>* e = cellAt(cx + dx, cy + dy, false);
        if (e == nullptr) continue;
        for (int leader = e->first; leader >= 0; leader = next_leader[leader]) {
          if (sameQuad(quads[leader], q, groupTolerance(quads[leader]))) {
            group[qi] = group[leader];
            break;
          }
        }
      }
    }
    if (group[qi] < 0) {
      group[qi] = groups++;
      std::pair<int, int>* e = cellAt(cx, cy, true);
      if (e->first < 0) {
        *e = {qi, qi};
      } else {
        next_leader[e->second] = qi;
        e->second = qi;
      }
    }
  }
  return groups;
}

// The last step of every quad output: near-copies dropped, max_quads, the visitor.
// Only near-copies (0.5 px) are dropped here. Two loops of one tag that refine to corners a
// pixel or two apart both go to the decoder, whose de-duplication keeps the better read
// (hamming, then margin), i.e. the better-placed quad: on a small tag whose edge runs beside
// a bright one (the lit edge of its box) one loop's line can start on the bright edge and
// refine there, while another's starts on the tag's edge. At 2 px the first in order was kept.
// quads[list[0]], quads[list[1]] .. are output in turn; those kept then go to the visitor as
// one batch (its prepare, then a visit each, in order); `tags` (unless null) gets those it
// read as tags. Whether a quad is kept depends only on the quads output before it, so the
// visits need not come between the outputs.
class QuadEmitter {
 public:
  QuadEmitter(std::vector<Quad>* out, const QuadVisitor* visit, int max_quads, QuadCounters* c)
      : out_(out), visit_(visit), max_quads_(max_quads), c_(*c), index_(out) {}
  void emit(const std::vector<Quad>& quads, const std::vector<int>& list, std::vector<QuadShape>* tags) {
    batch_.clear();
    for (int qi : list) {
      const Quad& q = quads[static_cast<std::size_t>(qi)];
      if (index_.holdsCopy(q)) {
        ++c_.rejected;
      } else if (static_cast<int>(out_->size()) >= max_quads_) {
        ++c_.dropped;
      } else {
        out_->push_back(q);
        index_.add(static_cast<int>(out_->size()) - 1);
        batch_.push_back(q);
      }
    }
    if (visit_ == nullptr || !visit_->visit || batch_.empty()) return;
    if (visit_->prepare) visit_->prepare(batch_);
    for (std::size_t k = 0; k < batch_.size(); ++k)
      if (visit_->visit(batch_[k], static_cast<int>(k)) && tags != nullptr) tags->emplace_back(batch_[k]);
  }

 private:
  std::vector<Quad>* out_;
  const QuadVisitor* visit_;
  int max_quads_;
  QuadCounters& c_;
  OutputIndex index_;
  std::vector<Quad> batch_;
};

// Steps 6-7 with refinement on (quadsOfPolarity): the cuts, the groups, the waves, refinement
// and the output through `emitter`.
void refineAndEmit(const std::vector<Quad>& quads, std::size_t complete_quads, ImageView<const uint8_t> gray,
                   const QuadOptions& o, double sign, const QuadVisitor* visit, QuadEmitter& emitter, QuadCounters& c) {
  std::vector<uint8_t> state(quads.size(), kPending);
  std::vector<Quad> refined = quads;
  cutCandidates(quads, complete_quads, gray, o, sign, &state, c);
  std::vector<int> group;
  const int groups = groupCandidates(quads, state, gray, &group);
  // Each group's members in candidate order, flat (member_begin / member_list).
  std::vector<int> member_begin, member_list;
  bucketIndices(group, groups, &member_begin, &member_list);
  const auto members = [&](int gi) { return rowOf(member_begin, member_list, static_cast<std::size_t>(gi)); };
  c.duplicates += static_cast<uint32_t>(std::count_if(state.begin(), state.end(), [](uint8_t v) { return v != kCut; })) -
                 static_cast<uint32_t>(groups);
  // Waves (with a visitor): a group whose leader lies inside a larger group's leader waits
  // for the second wave (findQuads in quads.h). Leaders are found through a grid of their
  // bounding boxes (cells of 32 px), queried at the smaller one's centroid.
  std::vector<QuadShape> shape;
  std::vector<int> wave1, wave2;
  if (visit == nullptr) {
    for (int gi = 0; gi < groups; ++gi) wave1.push_back(gi);
  } else {
    shape.reserve(static_cast<std::size_t>(groups));
    for (int gi = 0; gi < groups; ++gi) shape.emplace_back(quads[*members(gi).begin()]);
    constexpr double kCell = 32;
    // (cell, group) for every cell each leader's box touches, sorted by cell (stably: a cell's
    // groups in group order).
    std::vector<std::pair<uint64_t, int>> boxes;
    for (int gi = 0; gi < groups; ++gi) {
      const QuadShape& m = shape[gi];
      for (long cx = static_cast<long>(std::floor(m.x0 / kCell)); cx <= static_cast<long>(std::floor(m.x1 / kCell)); ++cx)
        for (long cy = static_cast<long>(std::floor(m.y0 / kCell)); cy <= static_cast<long>(std::floor(m.y1 / kCell)); ++cy)
          boxes.emplace_back(cellKey(cx, cy), gi);
    }
    std::stable_sort(boxes.begin(), boxes.end(), byKey);
    for (int gi = 0; gi < groups; ++gi) {
      const QuadShape& l = shape[gi];
      bool inner = false;
      const std::pair<uint64_t, int> cell{
          cellKey(static_cast<long>(std::floor(l.cx / kCell)), static_cast<long>(std::floor(l.cy / kCell))), 0};
      const auto range = std::equal_range(boxes.begin(), boxes.end(), cell, byKey);
      for (auto it = range.first; it != range.second && !inner; ++it) inner = it->second != gi && shape[it->second].holds(l);
      (inner ? wave2 : wave1).push_back(gi);
    }
  }
  std::vector<int> winner(static_cast<std::size_t>(groups), -1);
  // Refines each listed group's members in order until one refines (its winner); a group none
  // of whose members refined: a loop (four segments) stands unrefined, a completion needed the
  // confirmation and is dropped.
  std::atomic<uint32_t> no_border{0};
  constexpr int kNoBorderGroup = -2;
  auto refineGroups = [&](const std::vector<int>& list) {
    forChunks(static_cast<int>(list.size()), o.threads, 8 * o.threads, [&](int begin, int end) {
      for (int li = begin; li < end; ++li) {
        const int gi = list[static_cast<std::size_t>(li)];
        for (int qi : members(gi)) {
          Quad r = quads[qi];
          // A completion's closing side (p[3] -> p[0]) first: it is the edge most often absent
          // (most completions are chains that do not close on a tag), and the order of the
          // edges does not change the result.
          const int first = static_cast<std::size_t>(qi) < complete_quads ? 0 : 3;
          const Refined how = refineQuadChecked(gray, o.refine_search_px, &r, first, o.border_cells, o.min_contrast);
          // The group's other members have the same corners (groupTolerance), the ring the same
          // tones: they would refine to this quad again. The group is dropped, not output
          // unrefined as one without edges is.
          if (how == Refined::kNoBorder) {
            ++no_border;
            winner[static_cast<std::size_t>(gi)] = kNoBorderGroup;
            break;
          }
          if (how == Refined::kOk && convexCcw(r, o.min_area_px2)) {
            refined[qi] = r;
            winner[static_cast<std::size_t>(gi)] = qi;
            break;
          }
        }
      }
    });
    std::vector<int> kept;
    for (int gi : list) {
      if (winner[static_cast<std::size_t>(gi)] == kNoBorderGroup) continue;
      if (winner[static_cast<std::size_t>(gi)] < 0) {
        for (int qi : members(gi)) {
          if (static_cast<std::size_t>(qi) < complete_quads) {
            // Unrefined, its corners are the segments' (a pixel or so off): two sides without
            // the border's rings drop it, as after the first pass.
            if (o.border_cells > 0 &&
                sidesWithoutBorder(borderRingGaps(gray, quads[qi], 0.5 / o.border_cells, 0.5 * o.min_contrast)) >= 2) {
              ++no_border;
              break;
            }
            winner[static_cast<std::size_t>(gi)] = qi;
            break;
          }
        }
      }
      if (winner[static_cast<std::size_t>(gi)] >= 0) kept.push_back(winner[static_cast<std::size_t>(gi)]);
    }
    std::sort(kept.begin(), kept.end());  // output in candidate order
    return kept;
  };
  std::vector<QuadShape> tags;  // the first wave's quads the visitor read as tags
  // The first wave in two steps. Loops come before completions in candidate order (and so in
  // the output), and a group led by a loop lists its loops first: the groups led by loops are
  // refined first and their winners that are loops output. Then the completions: the winners
  // of those groups that are completions, and the groups led by completions less those that a
  // tag read from a loop covers (QuadShape::covers). On a floor of tags most completions are
  // the tag its loop has read with a corner or two elsewhere (an open end), refined to its
  // corners and dropped as near-copies (QuadEmitter): a third of a busy frame's refinements.
  // What is skipped can only be that tag or a piece of it (classic layouts: tags are a margin
  // apart), as in the second wave.
  // The groups of `list` that no tag read so far covers (`whole`: QuadShape::covers) or holds
  // as a piece (QuadShape::holds); the others are counted in inside_tag.
  auto awayFromTags = [&](const std::vector<int>& list, bool whole) {
    std::vector<int> away;
    for (int gi : list) {
      bool on_tag = false;
      for (const QuadShape& t : tags) on_tag = on_tag || (whole ? t.covers(shape[gi]) : t.holds(shape[gi]));
      if (on_tag) {
        ++c.inside_tag;
      } else {
        away.push_back(gi);
      }
    }
    return away;
  };
  std::vector<int> loop_led, completion_led;
  for (int gi : wave1)
    (*members(gi).begin() < static_cast<int>(complete_quads) ? loop_led : completion_led).push_back(gi);
  std::vector<int> loop_winners, completion_winners;
  for (int qi : refineGroups(loop_led))
    (qi < static_cast<int>(complete_quads) ? loop_winners : completion_winners).push_back(qi);
  emitter.emit(refined, loop_winners, &tags);
  for (int qi : refineGroups(awayFromTags(completion_led, true))) completion_winners.push_back(qi);
  std::sort(completion_winners.begin(), completion_winners.end());
  emitter.emit(refined, completion_winners, &tags);
  if (!wave2.empty()) emitter.emit(refined, refineGroups(awayFromTags(wave2, false)), nullptr);
  c.no_border += no_border;
}

// Steps 4-7 of findQuads for one polarity of the border (Quad::light_inside): `segs` are
// oriented with the quad's inside on their left. Appends to *out, adds to *counters.
void quadsOfPolarity(const std::vector<OrientedSegment>& segs, ImageView<const uint8_t> gray, const QuadOptions& o,
                     bool light, std::vector<Quad>* out, QuadCounters* counters, const QuadVisitor* visit) {
  QuadCounters& c = *counters;
  // Contrast across a side, right minus left, is positive when the inside (left) is dark.
  const double sign = light ? -1.0 : 1.0;
  std::vector<Quad> quads;
  const std::size_t complete_quads = findCandidates(segs, o, light, &quads, c);
  // Refinement is most of this stage's time and each quad's is independent: bands of quads on
  // o.threads threads; the de-duplication after it stays in order.
  // Before refinement, which is most of this stage's time, three cheap cuts:
  //  1. every side of a loop must show the dark-inside contrast at its unrefined position: loops
  //     through a tag's data cells cut across cells and fail this;
  //  2. the interior must have two tones (min_interior_range_fraction);
  //  3. candidates with the same corners (to groupTolerance: one tag's loop found through
  //     different pieces of its edges, and its completions) are refined once: the first that
  //     refines stands for its group, the next is tried only if it fails.
  // Each candidate's cuts and refinement are independent: bands of candidates on o.threads
  // threads; grouping and the de-duplication after refinement stay in order.
  QuadEmitter emitter(out, visit, o.max_quads, &c);
  if (o.refine_edges) {
    refineAndEmit(quads, complete_quads, gray, o, sign, visit, emitter, c);
  } else {
    std::vector<int> kept(quads.size());
    for (std::size_t qi = 0; qi < quads.size(); ++qi) kept[qi] = static_cast<int>(qi);
    emitter.emit(quads, kept, nullptr);
  }
}

}  // namespace

}  // namespace ravven_tag
