// Stage 5 `segmenter`: single-pass 4-connected connected-component analysis with a merger table
// and per-blob extrema, one line segment per blob (thesis 2.4, 4.3.4.3, Fig. 7.2).
//
// The pass mirrors the streaming hardware: pixels arrive in raster order, only the labels of the
// previous row are kept, equivalences go to a merger table, and a blob is emitted at the end of
// the first row that has none of its pixels. Unlike the thesis's hardware (Fig. 7.2), a merge
// combines all four feature registers with the same strict comparisons as a pixel update, so the
// result does not depend on the order in which the merges happen.
#include "ravven_tag/segmenter.h"

#include "ravven_tag/parallel.h"

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <string>
#include <utility>

namespace ravven_tag {
namespace {

// "First pixel in raster order wins": each comparison is strict, so for a point that ties on the
// primary coordinate the earlier one (smaller y for the x registers, smaller x for the y
// registers) is kept. Each is a strict total order on distinct pixels, so keeping the best of two
// registers is associative and commutative: merges may happen in any order.
inline bool betterMinX(int x, int y, const FeaturePoint& p) {
  return x < p.x || (x == p.x && y < p.y);
}
inline bool betterMaxX(int x, int y, const FeaturePoint& p) {
  return x > p.x || (x == p.x && y < p.y);
}
inline bool betterMinY(int x, int y, const FeaturePoint& p) {
  return y < p.y || (y == p.y && x < p.x);
}
inline bool betterMaxY(int x, int y, const FeaturePoint& p) {
  return y > p.y || (y == p.y && x < p.x);
}

// Diagonals: key x + y or x - y, ties to the first pixel in raster order (smaller y).
inline bool betterMinSum(int x, int y, const FeaturePoint& p) {
  return x + y < p.x + p.y || (x + y == p.x + p.y && y < p.y);
}
inline bool betterMaxSum(int x, int y, const FeaturePoint& p) {
  return x + y > p.x + p.y || (x + y == p.x + p.y && y < p.y);
}
inline bool betterMinDiff(int x, int y, const FeaturePoint& p) {
  return x - y < p.x - p.y || (x - y == p.x - p.y && y < p.y);
}
inline bool betterMaxDiff(int x, int y, const FeaturePoint& p) {
  return x - y > p.x - p.y || (x - y == p.x - p.y && y < p.y);
}

inline FeaturePoint makePoint(int x, int y, int16_t theta) {
  FeaturePoint p;
  p.x = static_cast<uint16_t>(x);
  p.y = static_cast<uint16_t>(y);
  p.theta_q13 = theta;
  return p;
}

inline void addPixel(BlobFeatures* f, int x, int y, int16_t theta) {
  if (betterMinX(x, y, f->min_x)) f->min_x = makePoint(x, y, theta);
  if (betterMaxX(x, y, f->max_x)) f->max_x = makePoint(x, y, theta);
  if (betterMinY(x, y, f->min_y)) f->min_y = makePoint(x, y, theta);
  if (betterMaxY(x, y, f->max_y)) f->max_y = makePoint(x, y, theta);
  if (betterMinSum(x, y, f->min_sum)) f->min_sum = makePoint(x, y, theta);
  if (betterMaxSum(x, y, f->max_sum)) f->max_sum = makePoint(x, y, theta);
  if (betterMinDiff(x, y, f->min_diff)) f->min_diff = makePoint(x, y, theta);
  if (betterMaxDiff(x, y, f->max_diff)) f->max_diff = makePoint(x, y, theta);
  ++f->pixel_count;
}

inline void mergeFeatures(BlobFeatures* into, const BlobFeatures& from) {
  if (betterMinX(from.min_x.x, from.min_x.y, into->min_x)) into->min_x = from.min_x;
  if (betterMaxX(from.max_x.x, from.max_x.y, into->max_x)) into->max_x = from.max_x;
  if (betterMinY(from.min_y.x, from.min_y.y, into->min_y)) into->min_y = from.min_y;
  if (betterMaxY(from.max_y.x, from.max_y.y, into->max_y)) into->max_y = from.max_y;
  if (betterMinSum(from.min_sum.x, from.min_sum.y, into->min_sum)) into->min_sum = from.min_sum;
  if (betterMaxSum(from.max_sum.x, from.max_sum.y, into->max_sum)) into->max_sum = from.max_sum;
  if (betterMinDiff(from.min_diff.x, from.min_diff.y, into->min_diff)) into->min_diff = from.min_diff;
  if (betterMaxDiff(from.max_diff.x, from.max_diff.y, into->max_diff)) into->max_diff = from.max_diff;
  into->pixel_count += from.pixel_count;
}

// Features of a run: a blob's registers are extrema over its pixels under strict total orders,
// so of a horizontal stretch only its first pixel (min x, x + y, x - y; min and max y, which tie
// to the smaller x) and its last (max x, x + y, x - y) can hold one. The stretch is the run from
// its first labelled pixel on (a pixel is refused only while the run has no label yet, so only
// before that). Its first pixel is added as it comes; this adds the last one, `end` - 1, and the
// count of those between: the same registers and count as pixel by pixel.
inline void closeStretch(BlobFeatures* f, int first, int end, int y, const int16_t* theta_row) {
  if (end - 1 <= first) return;
  addPixel(f, end - 1, y, theta_row[end - 1]);
  f->pixel_count += static_cast<uint32_t>(end - 2 - first);
}

inline int manhattan(const FeaturePoint& a, const FeaturePoint& b) {
  return std::abs(static_cast<int>(a.x) - static_cast<int>(b.x)) +
         std::abs(static_cast<int>(a.y) - static_cast<int>(b.y));
}

// Index of the first (lowest-address) nonzero byte of a word read with memcpy; 0 when the byte
// order is unknown (the caller then finishes byte by byte).
inline int firstNonzeroByte(uint64_t word) {
#if defined(__GNUC__) && defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
  return __builtin_ctzll(word) >> 3;
#elif defined(__GNUC__) && defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
  return __builtin_clzll(word) >> 3;
#else
  (void)word;
  return 0;
#endif
}

// A hint to fetch the cache line holding *p (no effect on results).
inline void prefetch(const void* p) {
#if defined(__GNUC__)
  __builtin_prefetch(p);
#else
  (void)p;
#endif
}

// The first x' >= x (or width) whose byte differs from `value`: 8 bytes at a time, then one by one.
inline int endOfValue(const uint8_t* row, int x, int width, uint8_t value) {
  const uint64_t pattern = 0x0101010101010101ull * value;
  while (x + 8 <= width) {
    uint64_t word;
    std::memcpy(&word, row + x, sizeof(word));
    word ^= pattern;
    if (word != 0) {
      x += firstNonzeroByte(word);
      break;
    }
    x += 8;
  }
  while (x < width && row[x] == value) ++x;
  return x;
}

template <typename T>
Status checkView(const ImageView<T>& v, const char* name) {
  if (v.empty()) {
    return Status::Error(StatusCode::kInvalidArgument, std::string(name) + " is empty");
  }
  if (v.stride < v.width) {
    return Status::Error(StatusCode::kInvalidArgument,
                         std::string(name) + " stride is smaller than its width");
  }
  if (v.width > kMaxImageWidth || v.height > kMaxImageHeight) {
    return Status::Error(StatusCode::kImageTooLarge, std::string(name) + " is larger than " +
                                                         std::to_string(kMaxImageWidth) + "x" +
                                                         std::to_string(kMaxImageHeight));
  }
  return Status::Ok();
}

}  // namespace

Status checkSegmenterOptions(const SegmenterOptions& options) {
  if (options.label_capacity < 1 || options.label_capacity > 65535) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "segmenter: label_capacity must be in 1 .. 65535");
  }
  if (options.segment_capacity < 0 || options.segment_capacity > 65535) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "segmenter: segment_capacity must be in 0 .. 65535");
  }
  if (options.min_pixels < 0) {
    return Status::Error(StatusCode::kInvalidArgument, "segmenter: min_pixels must be >= 0");
  }
  return Status::Ok();
}

LineSegment segmentFromFeatures(const BlobFeatures& f, Direction d) {
  const FeaturePoint* pairs[6][2] = {{&f.min_x, &f.max_x}, {&f.min_x, &f.min_y},
                                     {&f.min_x, &f.max_y}, {&f.max_x, &f.min_y},
                                     {&f.max_x, &f.max_y}, {&f.min_y, &f.max_y}};
  int best = 0;
  int best_len = manhattan(*pairs[0][0], *pairs[0][1]);
  for (int i = 1; i < 6; ++i) {
    const int len = manhattan(*pairs[i][0], *pairs[i][1]);
    if (len > best_len) {  // strict: the first of equally long pairs wins
      best = i;
      best_len = len;
    }
  }
  LineSegment s;
  s.x0 = pairs[best][0]->x;
  s.y0 = pairs[best][0]->y;
  s.x1 = pairs[best][1]->x;
  s.y1 = pairs[best][1]->y;
  s.theta_q13 = f.max_x.theta_q13;
  s.direction = d;
  return s;
}

int32_t Segmenter::findRoot(int32_t label) {
  // Path halving. Chains are short: every non-root label is freed at the end of the row in which
  // it was merged, so a chain only holds merges of the current row.
  while (parent_[label] != label) {
    const int32_t grand = parent_[parent_[label]];
    parent_[label] = grand;
    label = grand;
  }
  return label;
}

int32_t Segmenter::unite(int32_t a, int32_t b) {
  // The older label survives, so a root always holds the blob's first pixel in raster order and
  // open_ (kept in creation order) stays sorted by first pixel.
  if (order_[b] < order_[a]) std::swap(a, b);
  mergeFeatures(&features_[a], features_[b]);
  parent_[b] = a;
  seen_[a] = 1;
  return a;
}

int32_t Segmenter::newLabel(int x, int y, int16_t theta, uint32_t* next_order) {
  const int32_t label = free_.back();
  free_.pop_back();
  BlobFeatures& f = features_[label];
  const FeaturePoint p = makePoint(x, y, theta);
  f.min_x = f.max_x = f.min_y = f.max_y = p;
  f.min_sum = f.max_sum = f.min_diff = f.max_diff = p;
  f.pixel_count = 1;
  parent_[label] = label;
  order_[label] = (*next_order)++;
  open_.push_back(label);
  return label;
}

bool Segmenter::labelRowByPixels(int y, const uint8_t* bw_row, const uint8_t* bw_above, const int16_t* theta_row,
                                 bool above_dropped, uint32_t* next_order, bool* merged, SegmentList* out) {
  // The row above's labels pixel by pixel: from its runs, unless a pixel of it was refused (then
  // it was labelled pixel by pixel too, and row_labels_ holds them).
  if (!above_dropped)
    for (const Run& run : prev_runs_)
      for (int i = run.begin; i < run.end; ++i) row_labels_[static_cast<std::size_t>(i)] = run.label;
  const int32_t* above = row_labels_.data();
  int32_t* cur = cur_labels_.data();
  bool dropped = false;
  for (const Run& run : cur_runs_) {
    // `left` is the (root) label of the pixel to the left, -1 at the start of the run or after a
    // refused pixel. `last_up` is the last above label already merged into `left`, so a run
    // lying under one blob looks it up once.
    int32_t left = -1;
    int32_t last_up = -1;
    int stretch_start = -1;
    for (int x = run.begin; x < run.end; ++x) {
      int32_t label = left;
      if (bw_above != nullptr && bw_above[x] == run.value) {
        const int32_t up = above[x];
        if (up >= 0 && up != last_up) {
          last_up = up;
          const int32_t up_root = findRoot(up);
          if (label < 0) {
            label = up_root;
          } else if (up_root != label) {
            label = unite(label, up_root);
            *merged = true;
          }
        }
      }
      if (label < 0) {
        if (free_.empty()) {  // no free label: the pixel is treated as background
          ++out->dropped_pixels;
          dropped = true;
          cur[x] = -1;
          left = -1;
          last_up = -1;
          continue;
        }
        label = newLabel(x, y, theta_row[x], next_order);
        stretch_start = x;
      } else if (stretch_start < 0) {
        addPixel(&features_[label], x, y, theta_row[x]);
        stretch_start = x;
      }
      seen_[label] = 1;
      cur[x] = label;
      left = label;
    }
    // `left` is the stretch's root: every merge in the run kept the survivor in it.
    if (stretch_start >= 0) closeStretch(&features_[left], stretch_start, run.end, y, theta_row);
  }
  // Merges of this row may have left aliases in the row buffer; rewrite it to roots so that no
  // pixel refers to a non-root label and all of those can be freed at the end of the row.
  if (*merged) {
    for (const Run& run : cur_runs_)
      for (int i = run.begin; i < run.end; ++i)
        if (cur[i] >= 0) cur[i] = findRoot(cur[i]);
  }
  return dropped;
}

void Segmenter::labelRowByRuns(int y, const int16_t* theta_row, uint32_t* next_order, bool* merged) {
  // A run touches the runs of the row above that overlap it in x and have its value (4-connected),
  // met in x order as the pixel-by-pixel pass meets them: the first pixel takes the label of the
  // run above it, or a new one, and every other run above is merged in. Every pixel of a run of
  // the row above holds that run's root (no pixel of it was refused).
  const Run* prev = prev_runs_.data();
  const std::size_t np = prev_runs_.size();
  std::size_t j = 0;
  for (Run& run : cur_runs_) {
    while (j < np && prev[j].end <= run.begin) ++j;
    int32_t label = -1, last_up = -1;
    for (std::size_t k = j; k < np && prev[k].begin < run.end; ++k) {
      if (prev[k].value != run.value || prev[k].label == last_up) continue;
      if (label < 0 && prev[k].begin > run.begin)  // the first pixel has nothing above it
        label = newLabel(run.begin, y, theta_row[run.begin], next_order);
      last_up = prev[k].label;
      const int32_t up_root = findRoot(last_up);
      if (label < 0) {
        label = up_root;
        addPixel(&features_[label], run.begin, y, theta_row[run.begin]);
      } else if (up_root != label) {
        label = unite(label, up_root);
        *merged = true;
      }
    }
    if (label < 0) label = newLabel(run.begin, y, theta_row[run.begin], next_order);
    closeStretch(&features_[label], run.begin, run.end, y, theta_row);
    seen_[label] = 1;
    run.label = label;
  }
  if (*merged)
    for (Run& run : cur_runs_) run.label = findRoot(run.label);
}

void Segmenter::finishBlob(int32_t root, Direction direction, const SegmenterOptions& options,
                           SegmentList* out) {
  const BlobFeatures& f = features_[root];
  if (f.pixel_count < static_cast<uint32_t>(options.min_pixels)) return;
  if (out->segments.size() >= static_cast<std::size_t>(options.segment_capacity)) {
    ++out->segment_overflow;
    return;
  }
  out->features.push_back(f);
  out->segments.push_back(segmentFromFeatures(f, direction));
}

Status Segmenter::run(ImageView<const uint8_t> bw, ImageView<const int16_t> theta_q13,
                      Direction direction, const SegmenterOptions& options, SegmentList* out) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "segmenter: out is null");
  out->clear();
  Status st = checkView(bw, "segmenter: bw");
  if (!st.ok()) return st;
  st = checkView(theta_q13, "segmenter: theta");
  if (!st.ok()) return st;
  if (bw.width != theta_q13.width || bw.height != theta_q13.height) {
    return Status::Error(StatusCode::kInvalidArgument, "segmenter: bw and theta sizes differ");
  }
  if (static_cast<int>(direction) >= kNumDirections) {
    return Status::Error(StatusCode::kInvalidArgument, "segmenter: bad direction");
  }
  st = checkSegmenterOptions(options);
  if (!st.ok()) return st;

  const int width = bw.width;
  const int height = bw.height;
  const int capacity = options.label_capacity;
  // resize() keeps the allocations of earlier calls; nothing below allocates per pixel.
  row_labels_.resize(width);
  cur_labels_.resize(width);
  prev_runs_.reserve(static_cast<std::size_t>(width) / 2 + 1);
  cur_runs_.reserve(static_cast<std::size_t>(width) / 2 + 1);
  prev_runs_.clear();
  features_.resize(capacity);
  parent_.resize(capacity);
  order_.resize(capacity);
  seen_.assign(capacity, 0);
  open_.reserve(capacity);
  open_.clear();
  free_.resize(capacity);
  // Stack of free labels; popping from the back hands out 0, 1, 2, ... first.
  for (int i = 0; i < capacity; ++i) free_[i] = capacity - 1 - i;
  const std::size_t reserve = static_cast<std::size_t>(std::min(options.segment_capacity, 4096));
  out->segments.reserve(reserve);
  out->features.reserve(reserve);

  uint32_t next_order = 0;
  bool above_dropped = false;  // a pixel of the previous row found no free label
  for (int y = 0; y < height; ++y) {
    const uint8_t* bw_row = bw.row(y);
    const uint8_t* bw_above = y > 0 ? bw.row(y - 1) : nullptr;
    const int16_t* theta_row = theta_q13.row(y);
    const int16_t* theta_next = y + 1 < height ? theta_q13.row(y + 1) : nullptr;

    // The row's foreground runs: stretches of one nonzero value (pixels connect only when their
    // values are equal: 1 and 2 are the two polarities of an edge when binarize splits them).
    cur_runs_.clear();
    int x = 0;
    while (x < width) {
      // Skip background 32, then 8 pixels at a time. A background pixel does nothing: its label is
      // never read (readers check bw first) and blobs finish at the end of the row, not per pixel.
      while (x + 32 <= width) {
        uint64_t w4[4];
        std::memcpy(w4, bw_row + x, sizeof(w4));
        if ((w4[0] | w4[1] | w4[2] | w4[3]) != 0) break;
        x += 32;
      }
      x = endOfValue(bw_row, x, width, 0);
      if (x >= width) break;
      Run run;
      run.begin = x;
      run.value = bw_row[x];
      x = run.end = endOfValue(bw_row, x + 1, width, run.value);
      cur_runs_.push_back(run);
      // theta is read at the ends of each run, and its plane has left the cache by now (it
      // comes from the gradient stage, three planes of writes ago): ask for the line of this
      // row, where the run is labelled below, and of the next one, where an edge goes on.
      prefetch(theta_row + run.begin);
      if (theta_next != nullptr) prefetch(theta_next + run.begin);
    }

    // By runs when no pixel can be refused (a free label for every run, none refused above),
    // else pixel by pixel: the same labels, merges and registers either way.
    bool merged = false;
    bool dropped = false;
    if (!above_dropped && free_.size() >= cur_runs_.size()) {
      labelRowByRuns(y, theta_row, &next_order, &merged);
    } else {
      dropped = labelRowByPixels(y, bw_row, bw_above, theta_row, above_dropped, &next_order, &merged, out);
      if (!dropped)
        for (Run& run : cur_runs_) run.label = cur_labels_[static_cast<std::size_t>(run.begin)];
    }
    above_dropped = dropped;

    // End of row: free merged aliases, emit and free roots without a pixel in this row. open_ is
    // in creation order, which for roots is the order of their first pixels, so the blobs that
    // finish here come out sorted by first pixel; compaction keeps that order.
    std::size_t kept = 0;
    for (std::size_t i = 0; i < open_.size(); ++i) {
      const int32_t label = open_[i];
      if (parent_[label] != label) {
        free_.push_back(label);
      } else if (seen_[label]) {
        seen_[label] = 0;
        open_[kept++] = label;
      } else {
        finishBlob(label, direction, options, out);
        free_.push_back(label);
      }
    }
    open_.resize(kept);
    row_labels_.swap(cur_labels_);
    prev_runs_.swap(cur_runs_);
  }

  // End of frame: every open root finishes on the last row, in first-pixel order.
  for (const int32_t label : open_) finishBlob(label, direction, options, out);
  open_.clear();
  return Status::Ok();
}

Status segmentDirections(std::array<Segmenter, kNumDirections>* segmenters,
                         const std::array<ImageView<const uint8_t>, kNumDirections>& bw,
                         ImageView<const int16_t> theta_q13, const SegmenterOptions& options, int threads,
                         std::array<SegmentList, kNumDirections>* out) {
  if (segmenters == nullptr || out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "segmenter: null argument");
  std::array<Status, kNumDirections> st;
  forChunks(kNumDirections, threads, kNumDirections, [&](int d_begin, int d_end) {
    for (int d = d_begin; d < d_end; ++d)
      st[d] = (*segmenters)[d].run(bw[d], theta_q13, static_cast<Direction>(d), options, &(*out)[d]);
  });
  for (const Status& s : st)
    if (!s.ok()) return s;
  return Status::Ok();
}

}  // namespace ravven_tag
