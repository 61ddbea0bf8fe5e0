// Stage 7 `decode` (thesis 2.5; Olson 2011; AprilTag 3): homography through the quad, black /
// white border model, bit sampling with sharpening, 4 rotations, pigeonhole Hamming lookup,
// AprilTag 3's decision margin; and the de-duplication of detections. See decode.h.
#include "ravven_tag/decode.h"

#include <apriltag/apriltag.h>
#include <apriltag/tag16h5.h>
#include <apriltag/tag25h9.h>
#include <apriltag/tag36h10.h>
#include <apriltag/tag36h11.h>
#include <apriltag/tagCircle21h7.h>
#include <apriltag/tagCircle49h12.h>
#include <apriltag/tagCustom48h12.h>
#include <apriltag/tagStandard41h12.h>
#include <apriltag/tagStandard52h13.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <utility>

namespace ravven_tag {
namespace {

struct FamilyConstructor {
  const char* name;
  apriltag_family_t* (*create)();
  void (*destroy)(apriltag_family_t*);
};

const FamilyConstructor kFamilyConstructors[] = {
    {"tag16h5", tag16h5_create, tag16h5_destroy},
    {"tag25h9", tag25h9_create, tag25h9_destroy},
    {"tag36h10", tag36h10_create, tag36h10_destroy},
    {"tag36h11", tag36h11_create, tag36h11_destroy},
    {"tagCircle21h7", tagCircle21h7_create, tagCircle21h7_destroy},
    {"tagCircle49h12", tagCircle49h12_create, tagCircle49h12_destroy},
    {"tagCustom48h12", tagCustom48h12_create, tagCustom48h12_destroy},
    {"tagStandard41h12", tagStandard41h12_create, tagStandard41h12_destroy},
    {"tagStandard52h13", tagStandard52h13_create, tagStandard52h13_destroy},
};

constexpr int kMaxHammingLimit = 3;
// Cell grid bound: the largest libapriltag layout is 11x11 (tagCircle49h12).
constexpr int kMaxGridSide = 16;
constexpr int kMaxGridCells = kMaxGridSide * kMaxGridSide;
// Ring samples (8 * width_at_border at most) plus data bits (<= 64) fit in this.
constexpr int kMaxSamples = 8 * kMaxGridSide + 64;
// Corners beyond this (pixels) cannot belong to any image the front end takes (2048 px); it also
// keeps every product in the homography far from overflow.
constexpr double kMaxCornerCoordinate = 1e6;
// Smallest |cross product| of two consecutive quad edges (px^2) for a quad to count as convex.
constexpr double kMinCornerCross = 1e-6;
// Smallest homogeneous w of a sample point relative to w at the tag centre: below it the point
// is at or beyond the vanishing line of the tag plane.
constexpr double kMinRelativeW = 1e-9;
constexpr uint64_t kHashMultiplier = 0x9E3779B97F4A7C15ull;

int popcount64(uint64_t v) { return __builtin_popcountll(v); }

}  // namespace

// ---- TagFamily ---------------------------------------------------------------------------------

Status TagFamily::create(const std::string& name, TagFamily* out) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "null output");
  out->reset();
  for (const FamilyConstructor& c : kFamilyConstructors) {
    if (name != c.name) continue;
    apriltag_family_t* fam = c.create();
    if (fam == nullptr) {
      return Status::Error(StatusCode::kInvalidArgument, "libapriltag could not create " + name);
    }
    out->family_ = fam;
    out->destroy_ = c.destroy;
    out->name_ = name;
    return Status::Ok();
  }
  std::string known;
  for (const std::string& n : knownNames()) known += (known.empty() ? "" : ", ") + n;
  return Status::Error(StatusCode::kInvalidArgument,
                       "unknown tag family '" + name + "' (known: " + known + ")");
}

std::vector<std::string> TagFamily::knownNames() {
  std::vector<std::string> names;
  for (const FamilyConstructor& c : kFamilyConstructors) names.emplace_back(c.name);
  return names;
}

TagFamily::~TagFamily() { reset(); }

TagFamily::TagFamily(TagFamily&& other) noexcept
    : family_(other.family_), destroy_(other.destroy_), name_(std::move(other.name_)) {
  other.family_ = nullptr;
  other.destroy_ = nullptr;
  other.name_.clear();
}

TagFamily& TagFamily::operator=(TagFamily&& other) noexcept {
  if (this != &other) {
    reset();
    family_ = other.family_;
    destroy_ = other.destroy_;
    name_ = std::move(other.name_);
    other.family_ = nullptr;
    other.destroy_ = nullptr;
    other.name_.clear();
  }
  return *this;
}

void TagFamily::reset() {
  if (family_ != nullptr && destroy_ != nullptr) destroy_(family_);
  family_ = nullptr;
  destroy_ = nullptr;
  name_.clear();
}

// ---- Per-family layout and lookup --------------------------------------------------------------

struct Decoder::FamilyTable {
  std::string name;
  int nbits = 0;
  int width_at_border = 0;
  int total_width = 0;
  int min_coord = 0;  // bit coordinate of grid cell 0: (width_at_border - total_width) / 2
  bool reversed_border = false;
  uint32_t ncodes = 0;
  const uint64_t* codes = nullptr;  // owned by the TagFamily

  // Sample points in tag coordinates: first the ring cells, then the data bits (bit order).
  int ring_count = 0;
  std::vector<double> sample_x, sample_y;
  std::vector<int> sample_cell;     // grid cell of each sample
  std::vector<uint8_t> ring_outer;  // per ring sample: 1 = ring just outside the border edge
  // Per data bit: its 4-neighbour grid cells (-1 where off the grid), for the sharpening.
  std::vector<std::array<int, 4>> bit_neighbours;
  // rotated_cell[r][i]: the grid cell that holds bit i when the tag is turned by r quarter turns.
  std::array<std::vector<int>, 4> rotated_cell;

  // Pigeonhole index: chunk j is bits [chunk_shift[j], chunk_shift[j] + chunk_len[j]) of a code;
  // bucket b of chunk j lists entries[offsets[j * buckets + b] .. offsets[j * buckets + b + 1]).
  int max_hamming = 0;
  int chunks = 0;
  int bucket_log2 = 1;
  std::vector<int> chunk_shift, chunk_len;
  std::vector<uint32_t> offsets;
  std::vector<uint32_t> entries;

  uint32_t bucketOf(int chunk, uint64_t word) const {
    const int len = chunk_len[chunk];
    const uint64_t key =
        (word >> chunk_shift[chunk]) & (len >= 64 ? ~uint64_t{0} : (uint64_t{1} << len) - 1);
    // Mixing the chunk number in keeps equal values of different chunks apart.
    const uint64_t h =
        (key + static_cast<uint64_t>(chunk) * 0x632BE59BD9B4E019ull) * kHashMultiplier;
    return static_cast<uint32_t>(h >> (64 - bucket_log2));
  }

  // Nearest code within max_hamming: code index or -1 (none or a tie between two codes).
  int nearest(uint64_t word, int* hamming) const {
    int best = -1;
    int best_d = max_hamming + 1;
    bool tie = false;
    const uint32_t buckets = uint32_t{1} << bucket_log2;
    for (int j = 0; j < chunks; ++j) {
      const uint32_t b = static_cast<uint32_t>(j) * buckets + bucketOf(j, word);
      for (uint32_t e = offsets[b]; e < offsets[b + 1]; ++e) {
        const int idx = static_cast<int>(entries[e]);
        const int d = popcount64(codes[idx] ^ word);
        if (d < best_d) {
          best_d = d;
          best = idx;
          tie = false;
        } else if (d == best_d && idx != best) {
          tie = true;
        }
      }
    }
    if (best < 0 || tie) return -1;
    *hamming = best_d;
    return best;
  }

  std::size_t bytes() const {
    return entries.size() * sizeof(uint32_t) + offsets.size() * sizeof(uint32_t) +
           (sample_x.size() + sample_y.size()) * sizeof(double) + sample_cell.size() * sizeof(int) +
           ring_outer.size() + bit_neighbours.size() * sizeof(std::array<int, 4>) +
           4 * rotated_cell[0].size() * sizeof(int);
  }
};

namespace {

Status buildTable(const TagFamily& family, int max_hamming, Decoder::FamilyTable* t) {
  const apriltag_family_t* f = family.get();
  auto bad = [&](const std::string& why) {
    return Status::Error(StatusCode::kInvalidArgument, "family " + family.name() + ": " + why);
  };
  if (f->nbits < 1 || f->nbits > 64) return bad("nbits outside 1..64");
  if (f->ncodes < 1 || f->codes == nullptr) return bad("empty code book");
  if (f->width_at_border < 1 || f->total_width < f->width_at_border ||
      f->total_width > kMaxGridSide || (f->total_width - f->width_at_border) % 2 != 0) {
    return bad("unsupported layout");
  }
  if (static_cast<int>(f->nbits) <= max_hamming) return bad("fewer bits than max_hamming + 1");
  t->name = family.name();
  t->nbits = static_cast<int>(f->nbits);
  t->width_at_border = f->width_at_border;
  t->total_width = f->total_width;
  t->min_coord = (f->width_at_border - f->total_width) / 2;
  t->reversed_border = f->reversed_border;
  t->ncodes = f->ncodes;
  t->codes = f->codes;

  const int wab = t->width_at_border;
  const int tw = t->total_width;
  const int mc = t->min_coord;
  auto cellOf = [&](int bx, int by) { return (by - mc) * tw + (bx - mc); };
  auto tagCoord = [&](int b) { return 2.0 * (b + 0.5) / wab - 1.0; };

  // Data bits: bit_x / bit_y are uint32_t in libapriltag but hold negative values for the
  // layouts with bits outside the border; the int conversion recovers them (as apriltag.c does).
  std::vector<int> bit_cell(t->nbits);
  std::vector<int> cell_bit(kMaxGridCells, -1);
  for (int i = 0; i < t->nbits; ++i) {
    const int bx = static_cast<int>(f->bit_x[i]);
    const int by = static_cast<int>(f->bit_y[i]);
    if (bx < mc || by < mc || bx >= mc + tw || by >= mc + tw) return bad("bit outside the grid");
    bit_cell[i] = cellOf(bx, by);
    if (cell_bit[bit_cell[i]] >= 0) return bad("two bits in one cell");
    cell_bit[bit_cell[i]] = i;
  }

  // Ring cells: the ring just inside the outer edge of the border (bit coordinates 0 and
  // wab - 1) and the ring just outside it (-1 and wab), where they are not data cells and lie
  // on the grid.
  t->sample_x.clear();
  t->sample_y.clear();
  t->sample_cell.clear();
  t->ring_outer.clear();
  for (int outer = 0; outer <= 1; ++outer) {
    const int lo = outer ? -1 : 0;
    const int hi = outer ? wab : wab - 1;
    for (int by = lo; by <= hi; ++by) {
      for (int bx = lo; bx <= hi; ++bx) {
        if (bx != lo && bx != hi && by != lo && by != hi) continue;
        if (bx < mc || by < mc || bx >= mc + tw || by >= mc + tw) continue;
        if (cell_bit[cellOf(bx, by)] >= 0) continue;
        t->sample_x.push_back(tagCoord(bx));
        t->sample_y.push_back(tagCoord(by));
        t->sample_cell.push_back(cellOf(bx, by));
        t->ring_outer.push_back(static_cast<uint8_t>(outer));
      }
    }
  }
  t->ring_count = static_cast<int>(t->sample_x.size());
  for (int i = 0; i < t->nbits; ++i) {
    t->sample_x.push_back(tagCoord(static_cast<int>(f->bit_x[i])));
    t->sample_y.push_back(tagCoord(static_cast<int>(f->bit_y[i])));
    t->sample_cell.push_back(bit_cell[i]);
  }
  if (static_cast<int>(t->sample_x.size()) > kMaxSamples) return bad("too many samples");

  t->bit_neighbours.assign(t->nbits, {-1, -1, -1, -1});
  for (int i = 0; i < t->nbits; ++i) {
    const int gx = bit_cell[i] % tw;
    const int gy = bit_cell[i] / tw;
    const int dx[4] = {-1, 1, 0, 0};
    const int dy[4] = {0, 0, -1, 1};
    for (int k = 0; k < 4; ++k) {
      const int nx = gx + dx[k];
      const int ny = gy + dy[k];
      if (nx >= 0 && ny >= 0 && nx < tw && ny < tw) t->bit_neighbours[i][k] = ny * tw + nx;
    }
  }

  // A quarter turn of the tag in tag coordinates, (x, y) -> (-y, x), moves grid cell (gx, gy)
  // to (tw - 1 - gy, gx). Reading bit i from the cell that r such turns carry it to gives the
  // code of the tag as if the quad had been given r corners later.
  for (int r = 0; r < 4; ++r) {
    t->rotated_cell[r].resize(t->nbits);
    for (int i = 0; i < t->nbits; ++i) {
      int gx = bit_cell[i] % tw;
      int gy = bit_cell[i] / tw;
      for (int k = 0; k < r; ++k) {
        const int nx = tw - 1 - gy;
        gy = gx;
        gx = nx;
      }
      const int cell = gy * tw + gx;
      if (cell_bit[cell] < 0) return bad("layout is not closed under rotation");
      t->rotated_cell[r][i] = cell;
    }
  }

  // Pigeonhole index: max_hamming + 1 disjoint chunks of near-equal length; a code within
  // max_hamming of a word matches it exactly on at least one chunk.
  t->max_hamming = max_hamming;
  t->chunks = max_hamming + 1;
  t->chunk_shift.resize(t->chunks);
  t->chunk_len.resize(t->chunks);
  int shift = 0;
  for (int j = 0; j < t->chunks; ++j) {
    const int len = t->nbits / t->chunks + (j < t->nbits % t->chunks ? 1 : 0);
    t->chunk_shift[j] = shift;
    t->chunk_len[j] = len;
    shift += len;
  }
  t->bucket_log2 = 1;
  while ((uint32_t{1} << t->bucket_log2) < t->ncodes && t->bucket_log2 < 24) ++t->bucket_log2;
  const uint32_t buckets = uint32_t{1} << t->bucket_log2;
  const uint64_t mask = t->nbits == 64 ? ~uint64_t{0} : (uint64_t{1} << t->nbits) - 1;
  // Counting sort: entries of one bucket in code order, so lookups are deterministic.
  t->offsets.assign(static_cast<std::size_t>(t->chunks) * buckets + 1, 0);
  for (int j = 0; j < t->chunks; ++j) {
    for (uint32_t c = 0; c < t->ncodes; ++c) {
      ++t->offsets[static_cast<std::size_t>(j) * buckets + t->bucketOf(j, t->codes[c] & mask) + 1];
    }
  }
  std::partial_sum(t->offsets.begin(), t->offsets.end(), t->offsets.begin());
  t->entries.assign(static_cast<std::size_t>(t->chunks) * t->ncodes, 0);
  std::vector<uint32_t> fill(t->offsets.begin(), t->offsets.end() - 1);
  for (int j = 0; j < t->chunks; ++j) {
    for (uint32_t c = 0; c < t->ncodes; ++c) {
      t->entries[fill[static_cast<std::size_t>(j) * buckets +
                      t->bucketOf(j, t->codes[c] & mask)]++] = c;
    }
  }
  return Status::Ok();
}

// Least-squares plane I = a x + b y + c over tag coordinates (AprilTag 3's graymodel).
class GrayModel {
 public:
  void add(double x, double y, double v) {
    sxx_ += x * x;
    sxy_ += x * y;
    sx_ += x;
    syy_ += y * y;
    sy_ += y;
    n_ += 1.0;
    sxv_ += x * v;
    syv_ += y * v;
    sv_ += v;
  }
  int count() const { return static_cast<int>(n_); }

  // Solves the normal equations (Cramer's rule on the symmetric 3x3); samples on one line or
  // fewer than 3 of them give the constant model (their mean) instead of a wild plane.
  void solve() {
    a_ = b_ = 0.0;
    c_ = n_ > 0 ? sv_ / n_ : 0.0;
    if (n_ < 3) return;
    const double m00 = sxx_, m01 = sxy_, m02 = sx_, m11 = syy_, m12 = sy_, m22 = n_;
    const double c00 = m11 * m22 - m12 * m12;
    const double c01 = m02 * m12 - m01 * m22;
    const double c02 = m01 * m12 - m02 * m11;
    const double det = m00 * c00 + m01 * c01 + m02 * c02;
    // The spread of x and y times n^2: what det is for well-spread samples.
    const double scale = (m00 + m11) * n_ * n_;
    if (!(std::fabs(det) > 1e-6 * scale)) return;
    const double c11 = m00 * m22 - m02 * m02;
    const double c12 = m01 * m02 - m00 * m12;
    const double c22 = m00 * m11 - m01 * m01;
    a_ = (c00 * sxv_ + c01 * syv_ + c02 * sv_) / det;
    b_ = (c01 * sxv_ + c11 * syv_ + c12 * sv_) / det;
    c_ = (c02 * sxv_ + c12 * syv_ + c22 * sv_) / det;
  }
  double at(double x, double y) const { return a_ * x + b_ * y + c_; }

 private:
  double sxx_ = 0, sxy_ = 0, sx_ = 0, syy_ = 0, sy_ = 0, n_ = 0, sxv_ = 0, syv_ = 0, sv_ = 0;
  double a_ = 0, b_ = 0, c_ = 0;
};

bool finitePoint(const Point2d& p) { return std::isfinite(p.x) && std::isfinite(p.y); }

double cross(const Point2d& o, const Point2d& a, const Point2d& b) {
  return (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
}

// Homography tag -> pixel through the 4 corners, or false for a quad that is not finite, not
// strictly convex or absurdly large. A clockwise (mirrored) quad is re-ordered first.
bool quadHomography(const Quad& in, Quad* quad, std::array<double, 9>* H) {
  *quad = in;
  for (const Point2d& p : quad->p) {
    if (!finitePoint(p) || std::fabs(p.x) > kMaxCornerCoordinate ||
        std::fabs(p.y) > kMaxCornerCoordinate) {
      return false;
    }
  }
  // Detection order is counter-clockwise on the screen, which with y down gives negative cross
  // products of consecutive edges; all of one sign and none near zero = strictly convex.
  double z[4];
  for (int k = 0; k < 4; ++k) {
    z[k] = cross(quad->p[k], quad->p[(k + 1) % 4], quad->p[(k + 2) % 4]);
  }
  const bool ccw = z[0] < -kMinCornerCross && z[1] < -kMinCornerCross && z[2] < -kMinCornerCross &&
                   z[3] < -kMinCornerCross;
  const bool cw = z[0] > kMinCornerCross && z[1] > kMinCornerCross && z[2] > kMinCornerCross &&
                  z[3] > kMinCornerCross;
  if (!ccw && !cw) return false;
  if (cw) std::swap(quad->p[1], quad->p[3]);

  // Closed-form square-to-quad mapping (the 4-point DLT solved analytically): the unit square
  // (u, v) with (0,0) -> tag (-1,-1) = p[3], (1,0) -> p[2], (1,1) -> p[1], (0,1) -> p[0].
  const Point2d& q0 = quad->p[3];
  const Point2d& q1 = quad->p[2];
  const Point2d& q2 = quad->p[1];
  const Point2d& q3 = quad->p[0];
  const double sx = q0.x - q1.x + q2.x - q3.x;
  const double sy = q0.y - q1.y + q2.y - q3.y;
  const double dx1 = q1.x - q2.x, dx2 = q3.x - q2.x;
  const double dy1 = q1.y - q2.y, dy2 = q3.y - q2.y;
  const double den = dx1 * dy2 - dx2 * dy1;
  if (!(std::fabs(den) > kMinCornerCross)) return false;
  const double g = (sx * dy2 - dx2 * sy) / den;
  const double h = (dx1 * sy - sx * dy1) / den;
  const double a = q1.x - q0.x + g * q1.x;
  const double b = q3.x - q0.x + h * q3.x;
  const double c = q0.x;
  const double d = q1.y - q0.y + g * q1.y;
  const double e = q3.y - q0.y + h * q3.y;
  const double f = q0.y;
  // Tag coordinates: u = (x + 1) / 2, v = (y + 1) / 2; then scale so that H[8] = 1.
  double m[9] = {a / 2,           b / 2, (a + b) / 2 + c, d / 2,          e / 2,
                 (d + e) / 2 + f, g / 2, h / 2,           (g + h) / 2 + 1};
  // w at the tag centre is positive for a convex quad; anything else is numerical garbage.
  if (!(m[8] > 0.0) || !std::isfinite(m[8])) return false;
  for (int i = 0; i < 9; ++i) {
    (*H)[i] = m[i] / m[8];
    if (!std::isfinite((*H)[i])) return false;
  }
  return true;
}

// Bilinear gray value at (x, y) (OpenCV pixel centres), or false outside [0, w-1] x [0, h-1].
inline bool sampleBilinear(const ImageView<const uint8_t>& img, double x, double y, double* v) {
  if (!(x >= 0.0 && y >= 0.0 && x <= img.width - 1 && y <= img.height - 1)) return false;
  int x0 = static_cast<int>(x);
  int y0 = static_cast<int>(y);
  if (x0 > img.width - 2) x0 = img.width - 2;
  if (y0 > img.height - 2) y0 = img.height - 2;
  const double fx = x - x0;
  const double fy = y - y0;
  const uint8_t* r0 = img.row(y0) + x0;
  const uint8_t* r1 = img.row(y0 + 1) + x0;
  const double top = r0[0] + fx * (r0[1] - r0[0]);
  const double bottom = r1[0] + fx * (r1[1] - r1[0]);
  *v = top + fy * (bottom - top);
  return true;
}

// 3x3 row-major product.
std::array<double, 9> mul3(const std::array<double, 9>& a, const std::array<double, 9>& b) {
  std::array<double, 9> r{};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      r[i * 3 + j] = a[i * 3] * b[j] + a[i * 3 + 1] * b[3 + j] + a[i * 3 + 2] * b[6 + j];
    }
  }
  return r;
}

// Data cells of the layouts with bits outside the border that may lie outside the image.
constexpr int kMaxErasures = 6;

// Words within d bits of a word of n bits.
double ballVolume(int n, int d) {
  double v = 0, term = 1;  // C(n, k)
  for (int k = 0; k <= d && k <= n; ++k) {
    v += term;
    term = term * (n - k) / (k + 1);
  }
  return v;
}

// The code nearest to `word` whose `unknown` bits (`erasures` of them, read as 0 in `word`) may
// be anything: the Hamming distance over the known bits, *hamming, minimised over every filling
// of the unknown ones (at most 2^kMaxErasures lookups). A match of d errors on the n - e known
// bits is as likely by chance as V(n - e, d) 2^e words of n bits (V: the Hamming ball); it is
// taken when that is at most V(n, max_hamming), the chance a word without erasures is given:
// tagStandard41h12 (41 bits, 2): up to kMaxErasures at d = 0, 4 at d = 1, none at 2. -1 when none
// qualifies, or when two codes tie.
int nearestWithErasures(const Decoder::FamilyTable& t, uint64_t word, uint64_t unknown, int erasures, int* hamming) {
  int best = -1, best_d = t.max_hamming + 1;
  bool tie = false;
  // Every subset of the unknown bits (the standard sub-mask walk).
  uint64_t fill = unknown;
  while (true) {
    int d = 0;
    const int idx = t.nearest(word | fill, &d);
    if (idx >= 0) {
      if (d < best_d) {
        best_d = d, best = idx, tie = false;
      } else if (d == best_d && idx != best) {
        tie = true;
      }
    }
    if (fill == 0) break;
    fill = (fill - 1) & unknown;
  }
  if (best < 0 || tie) return -1;
  if (ballVolume(t.nbits - erasures, best_d) * std::ldexp(1.0, erasures) > ballVolume(t.nbits, t.max_hamming)) return -1;
  *hamming = best_d;
  return best;
}

// Decodes one family; true and *det filled when the quad holds one of its tags.
bool decodeFamily(const Decoder::FamilyTable& t, const DecoderOptions& opt,
                  const ImageView<const uint8_t>& img, const Quad& quad,
                  const std::array<double, 9>& H, Detection* det) {
  const int n = static_cast<int>(t.sample_x.size());
  double values[kMaxSamples];
  bool inside[kMaxSamples];
  bool erased[kMaxGridCells] = {};
  int erasures = 0;
  GrayModel outer_model, inner_model;
  for (int s = 0; s < n; ++s) {
    const double tx = t.sample_x[s];
    const double ty = t.sample_y[s];
    const double w = H[6] * tx + H[7] * ty + H[8];
    inside[s] = false;
    if (w > kMinRelativeW) {
      const double px = (H[0] * tx + H[1] * ty + H[2]) / w;
      const double py = (H[3] * tx + H[4] * ty + H[5]) / w;
      inside[s] = sampleBilinear(img, px, py, &values[s]);
    }
    const bool outer = s < t.ring_count && t.ring_outer[s];
    // Only the ring outside the quad and, in the layouts with data outside the border, up to
    // kMaxErasures data cells may leave the image (a tag touching the frame edge); those cells
    // are erasures of the code word (below).
    if (!inside[s]) {
      if (outer) continue;
      if (s < t.ring_count || erasures == kMaxErasures) return false;
      erased[t.sample_cell[s]] = true;
      ++erasures;
      continue;
    }
    if (s < t.ring_count) (outer ? outer_model : inner_model).add(tx, ty, values[s]);
  }
  if (outer_model.count() == 0 || inner_model.count() == 0) return false;
  outer_model.solve();
  inner_model.solve();
  const GrayModel& white = t.reversed_border ? inner_model : outer_model;
  const GrayModel& black = t.reversed_border ? outer_model : inner_model;
  if (!(white.at(0, 0) - black.at(0, 0) >= opt.min_white_black_diff)) return false;

  // Everything relative to the local threshold, on the cell grid (zero where nothing sampled).
  double grid[kMaxGridCells] = {};
  int ring_samples = 0;
  int ring_errors = 0;
  for (int s = 0; s < n; ++s) {
    if (!inside[s]) continue;
    const double tx = t.sample_x[s];
    const double ty = t.sample_y[s];
    const double v = values[s] - 0.5 * (white.at(tx, ty) + black.at(tx, ty));
    grid[t.sample_cell[s]] = v;
    if (s < t.ring_count) {
      const bool should_be_white = (t.ring_outer[s] != 0) != t.reversed_border;
      ++ring_samples;
      ring_errors += (v > 0.0) != should_be_white;
    }
  }
  if (ring_errors > opt.max_border_error_fraction * ring_samples) return false;

  // Sharpening (AprilTag 3): the Laplacian over the cell grid, applied to the data bits only.
  double sharp[kMaxGridCells] = {};
  const double k = opt.decode_sharpening;
  for (int i = 0; i < t.nbits; ++i) {
    const int cell = t.sample_cell[t.ring_count + i];
    double lap = 4.0 * grid[cell];
    for (int nb : t.bit_neighbours[i]) {
      if (nb >= 0) lap -= grid[nb];
    }
    sharp[cell] = grid[cell] + k * lap;
  }

  // Decision margin: rotation-independent, AprilTag 3's averaged form.
  double white_score = 0, black_score = 0;
  double white_count = 1, black_count = 1;
  for (int i = 0; i < t.nbits; ++i) {
    if (erased[t.sample_cell[t.ring_count + i]]) continue;
    const double v = sharp[t.sample_cell[t.ring_count + i]];
    if (v > 0) {
      white_score += v;
      white_count += 1;
    } else {
      black_score -= v;
      black_count += 1;
    }
  }
  const double margin = std::min(white_score / white_count, black_score / black_count);
  if (!(margin >= opt.min_decision_margin)) return false;

  int best_idx = -1, best_rot = -1, best_d = t.max_hamming + 1;
  bool tie = false;
  for (int r = 0; r < 4; ++r) {
    uint64_t word = 0, unknown = 0;
    const std::vector<int>& cells = t.rotated_cell[r];
    for (int i = 0; i < t.nbits; ++i) {
      word = (word << 1) | (sharp[cells[i]] > 0.0 ? 1u : 0u);
      unknown = (unknown << 1) | (erased[cells[i]] ? 1u : 0u);
    }
    int d = 0;
    const int idx = erasures == 0 ? t.nearest(word, &d) : nearestWithErasures(t, word & ~unknown, unknown, erasures, &d);
    if (idx < 0) continue;
    if (d < best_d) {
      best_d = d;
      best_idx = idx;
      best_rot = r;
      tie = false;
    } else if (d == best_d) {
      tie = true;
    }
  }
  if (best_idx < 0 || tie) return false;

  // Reading bit i at the cell r quarter turns away means the tag's own coordinates t map to
  // the quad's as q = M^r t, M = [0 -1; 1 0]. So H_tag = H * M^r, and since M takes corner k's
  // tag coordinates to corner k-1's, the tag's corner k is the quad's corner k - r.
  std::array<double, 9> rot = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  const std::array<double, 9> m = {0, -1, 0, 1, 0, 0, 0, 0, 1};
  for (int i = 0; i < best_rot; ++i) rot = mul3(rot, m);
  det->family = t.name;
  det->id = best_idx;
  det->hamming = best_d;
  det->decision_margin = margin;
  det->H = mul3(H, rot);
  for (int c = 0; c < 4; ++c) det->p[c] = quad.p[(c - best_rot + 4) % 4];
  det->c = Point2d{H[2] / H[8], H[5] / H[8]};
  return true;
}

}  // namespace

// ---- Decoder -----------------------------------------------------------------------------------

int familyHammingLimit(const TagFamily& family, int max_hamming) {
  const apriltag_family_t* f = family.get();
  if (f == nullptr) return max_hamming;
  const int h = static_cast<int>(f->h);
  return std::max(0, std::min(max_hamming, (h - 1) / 2 - 1));
}

Decoder::Decoder(std::vector<TagFamily> families, DecoderOptions options)
    : families_(std::move(families)), options_(options) {
  const DecoderOptions& o = options_;
  if (o.max_hamming < 0 || o.max_hamming > kMaxHammingLimit) {
    status_ = Status::Error(StatusCode::kInvalidArgument, "max_hamming must be 0..3");
  } else if (!(o.decode_sharpening >= 0.0) || !std::isfinite(o.decode_sharpening)) {
    status_ = Status::Error(StatusCode::kInvalidArgument, "decode_sharpening must be finite, >= 0");
  } else if (!std::isfinite(o.min_decision_margin) || !std::isfinite(o.min_white_black_diff)) {
    status_ = Status::Error(StatusCode::kInvalidArgument, "margins must be finite");
  } else if (!(o.max_border_error_fraction >= 0.0 && o.max_border_error_fraction <= 1.0)) {
    status_ = Status::Error(StatusCode::kInvalidArgument, "max_border_error_fraction must be 0..1");
  } else if (families_.empty()) {
    status_ = Status::Error(StatusCode::kInvalidArgument, "no tag family");
  }
  if (!status_.ok()) return;
  tables_.resize(families_.size());
  for (std::size_t i = 0; i < families_.size(); ++i) {
    if (!families_[i].valid()) {
      status_ =
          Status::Error(StatusCode::kInvalidArgument, "family " + std::to_string(i) + " is empty");
    } else {
      status_ = buildTable(families_[i], familyHammingLimit(families_[i], o.max_hamming), &tables_[i]);
    }
    if (!status_.ok()) {
      tables_.clear();
      return;
    }
  }
}

Decoder::~Decoder() = default;
Decoder::Decoder(Decoder&&) noexcept = default;
Decoder& Decoder::operator=(Decoder&&) noexcept = default;

std::size_t Decoder::lookupBytes() const {
  std::size_t total = 0;
  for (const FamilyTable& t : tables_) total += t.bytes();
  return total;
}

bool Decoder::matchCode(std::size_t family_index, uint64_t word, int* id, int* hamming) const {
  if (!status_.ok() || family_index >= tables_.size() || id == nullptr || hamming == nullptr) {
    return false;
  }
  const FamilyTable& t = tables_[family_index];
  const uint64_t mask = t.nbits == 64 ? ~uint64_t{0} : (uint64_t{1} << t.nbits) - 1;
  int d = 0;
  const int idx = t.nearest(word & mask, &d);
  if (idx < 0) return false;
  *id = idx;
  *hamming = d;
  return true;
}

Status Decoder::decode(ImageView<const uint8_t> gray, const Quad& quad,
                       std::vector<Detection>* out) const {
  if (!status_.ok()) return status_;
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "null output");
  if (gray.data == nullptr || gray.width < 2 || gray.height < 2 || gray.stride < gray.width) {
    return Status::Error(StatusCode::kInvalidArgument, "decode needs a gray image of at least 2x2");
  }
  Quad q;
  std::array<double, 9> H{};
  if (!quadHomography(quad, &q, &H)) return Status::Ok();
  for (const FamilyTable& t : tables_) {
    Detection det;
    if (decodeFamily(t, options_, gray, q, H, &det)) out->push_back(std::move(det));
  }
  return Status::Ok();
}

// ---- De-duplication ----------------------------------------------------------------------------

namespace {

bool finiteCorners(const Detection& d) {
  for (const Point2d& p : d.p) {
    if (!finitePoint(p)) return false;
  }
  return true;
}

// Separating-axis test on the two corner polygons (convex, as every decoded quad is); touching
// counts as overlapping.
bool polygonsOverlap(const std::array<Point2d, 4>& a, const std::array<Point2d, 4>& b) {
  for (int pass = 0; pass < 2; ++pass) {
    const std::array<Point2d, 4>& poly = pass == 0 ? a : b;
    for (int k = 0; k < 4; ++k) {
      const Point2d& p0 = poly[k];
      const Point2d& p1 = poly[(k + 1) % 4];
      const double nx = p1.y - p0.y;
      const double ny = p0.x - p1.x;
      double amin = std::numeric_limits<double>::infinity(), amax = -amin;
      double bmin = amin, bmax = -amin;
      for (const Point2d& p : a) {
        const double s = nx * p.x + ny * p.y;
        amin = std::min(amin, s);
        amax = std::max(amax, s);
      }
      for (const Point2d& p : b) {
        const double s = nx * p.x + ny * p.y;
        bmin = std::min(bmin, s);
        bmax = std::max(bmax, s);
      }
      if (amax < bmin || bmax < amin) return false;
    }
  }
  return true;
}

// True when `q` lies inside the convex polygon p[0..3] (either winding).
bool insideConvex(const std::array<Point2d, 4>& p, const Point2d& q) {
  int sign = 0;
  for (int k = 0; k < 4; ++k) {
    const Point2d& a = p[k];
    const Point2d& b = p[(k + 1) % 4];
    const double c = (b.x - a.x) * (q.y - a.y) - (b.y - a.y) * (q.x - a.x);
    const int s = c > 0 ? 1 : (c < 0 ? -1 : 0);
    if (s == 0) continue;
    if (sign != 0 && s != sign) return false;
    sign = s;
  }
  return true;
}

}  // namespace

void deduplicate(std::vector<Detection>* detections, bool no_nesting) {
  if (detections == nullptr || detections->size() < 2) return;
  std::vector<Detection>& d = *detections;
  std::vector<std::size_t> order(d.size());
  std::iota(order.begin(), order.end(), 0);
  // Best first: lower hamming, then higher margin; stable, so ties keep the vector's order.
  // (NaN margins sort last among their hamming.)
  std::stable_sort(order.begin(), order.end(), [&](std::size_t i, std::size_t j) {
    if (d[i].hamming != d[j].hamming) return d[i].hamming < d[j].hamming;
    const double mi = std::isnan(d[i].decision_margin) ? -std::numeric_limits<double>::infinity()
                                                       : d[i].decision_margin;
    const double mj = std::isnan(d[j].decision_margin) ? -std::numeric_limits<double>::infinity()
                                                       : d[j].decision_margin;
    return mi > mj;
  });
  std::vector<char> keep(d.size(), 0);
  std::vector<std::size_t> kept;
  for (std::size_t i : order) {
    bool duplicate = false;
    if (finiteCorners(d[i])) {
      for (std::size_t j : kept) {
        if (!finiteCorners(d[j])) continue;
        const bool same_tag = d[j].id == d[i].id && d[j].family == d[i].family;
        if ((same_tag && polygonsOverlap(d[i].p, d[j].p)) || (no_nesting && insideConvex(d[j].p, d[i].c))) {
          duplicate = true;
          break;
        }
      }
    }
    if (!duplicate) {
      keep[i] = 1;
      kept.push_back(i);
    }
  }
  std::size_t w = 0;
  for (std::size_t i = 0; i < d.size(); ++i) {
    if (!keep[i]) continue;
    if (w != i) d[w] = std::move(d[i]);
    ++w;
  }
  d.resize(w);
}

}  // namespace ravven_tag
