// Test support for stage 5 `segmenter` (thesis 2.4, 4.3.4.3, Fig. 7.2): a deliberately simple,
// slow reference that labels the whole frame at once (breadth-first flood fill, 4-connected) and
// then takes the extrema of each component by scanning its pixels in raster order. It shares no
// code with src/segmenter.cpp; tests compare the streaming single-pass result against it exactly.
//
// The only streaming-specific part is the label-capacity model (droppedPixels): which pixels the
// hardware refuses because no label is free. It is computed with a full-frame labelling and a
// count of the labels the streaming pass would hold, and the components are then taken over the
// pixels that remain.
#pragma once

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <ostream>
#include <sstream>
#include <string>
#include <vector>

#include "ravven_tag/image.h"
#include "ravven_tag/segmenter.h"

namespace ravven_tag {

// gtest printers, so EXPECT_EQ on vectors of these shows coordinates.
inline void PrintTo(const FeaturePoint& p, std::ostream* os) {
  *os << "(" << p.x << "," << p.y << " th=" << p.theta_q13 << ")";
}
inline void PrintTo(const BlobFeatures& f, std::ostream* os) {
  *os << "{minX";
  PrintTo(f.min_x, os);
  *os << " maxX";
  PrintTo(f.max_x, os);
  *os << " minY";
  PrintTo(f.min_y, os);
  *os << " maxY";
  PrintTo(f.max_y, os);
  *os << " minS";
  PrintTo(f.min_sum, os);
  *os << " maxS";
  PrintTo(f.max_sum, os);
  *os << " minD";
  PrintTo(f.min_diff, os);
  *os << " maxD";
  PrintTo(f.max_diff, os);
  *os << " n=" << f.pixel_count << "}";
}
inline void PrintTo(const LineSegment& s, std::ostream* os) {
  *os << "{(" << s.x0 << "," << s.y0 << ")-(" << s.x1 << "," << s.y1 << ") th=" << s.theta_q13
      << " dir=" << static_cast<int>(s.direction) << "}";
}

namespace oracle {

template <typename T>
std::string printed(const T& v) {
  std::ostringstream os;
  PrintTo(v, &os);
  return os.str();
}

// Pixels the streaming segmenter drops for lack of a free label (1 = dropped), and their count.
// The streaming pass holds, at any point of row y, the roots that had a pixel in row y - 1 plus
// every label created so far in row y (merged aliases are only freed at the end of the row). A
// pixel needs a new label when neither its left nor its upper neighbour is a kept foreground
// pixel.
inline std::vector<uint8_t> droppedPixels(ImageView<const uint8_t> bw, int label_capacity,
                                          uint32_t* count) {
  const int w = bw.width;
  const int h = bw.height;
  std::vector<uint8_t> dropped(static_cast<std::size_t>(w) * h, 0);
  std::vector<int> label(static_cast<std::size_t>(w) * h, -1);
  std::vector<int> parent;
  auto find = [&parent](int a) {
    while (parent[a] != a) a = parent[a];
    return a;
  };
  *count = 0;
  int live_at_row_start = 0;
  for (int y = 0; y < h; ++y) {
    int created = 0;
    for (int x = 0; x < w; ++x) {
      const uint8_t v = bw.at(x, y);
      if (v == 0) continue;
      // Neighbours connect only when they carry the same value.
      const int left = x > 0 && bw.at(x - 1, y) == v ? label[y * w + x - 1] : -1;
      const int up = y > 0 && bw.at(x, y - 1) == v ? label[(y - 1) * w + x] : -1;
      int l = -1;
      if (left < 0 && up < 0) {
        if (live_at_row_start + created >= label_capacity) {
          dropped[y * w + x] = 1;
          ++*count;
          continue;
        }
        l = static_cast<int>(parent.size());
        parent.push_back(l);
        ++created;
      } else if (left >= 0 && up >= 0) {
        l = find(left);
        const int other = find(up);
        if (other != l) parent[other] = l;
      } else {
        l = find(left >= 0 ? left : up);
      }
      label[y * w + x] = l;
    }
    std::vector<int> roots;
    for (int x = 0; x < w; ++x) {
      if (label[y * w + x] >= 0) roots.push_back(find(label[y * w + x]));
    }
    std::sort(roots.begin(), roots.end());
    live_at_row_start = static_cast<int>(std::unique(roots.begin(), roots.end()) - roots.begin());
  }
  return dropped;
}

// Features of every 4-connected component (of equal nonzero values) of the foreground pixels (bw != 0 and not in `drop`,
// which may be empty), sorted by (row of the max_y point, raster index of the first pixel).
inline std::vector<BlobFeatures> components(ImageView<const uint8_t> bw,
                                            ImageView<const int16_t> theta,
                                            const std::vector<uint8_t>& drop) {
  const int w = bw.width;
  const int h = bw.height;
  auto fg = [&](int x, int y) {
    return bw.at(x, y) != 0 && (drop.empty() || drop[static_cast<std::size_t>(y) * w + x] == 0);
  };
  // Pass 1: flood fill.
  std::vector<int> comp(static_cast<std::size_t>(w) * h, -1);
  int n = 0;
  std::vector<int> queue;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (!fg(x, y) || comp[y * w + x] >= 0) continue;
      queue.assign(1, y * w + x);
      comp[y * w + x] = n;
      for (std::size_t q = 0; q < queue.size(); ++q) {
        const int px = queue[q] % w;
        const int py = queue[q] / w;
        const int nx[4] = {px - 1, px + 1, px, px};
        const int ny[4] = {py, py, py - 1, py + 1};
        for (int k = 0; k < 4; ++k) {
          if (nx[k] < 0 || ny[k] < 0 || nx[k] >= w || ny[k] >= h) continue;
          if (!fg(nx[k], ny[k]) || comp[ny[k] * w + nx[k]] >= 0) continue;
          if (bw.at(nx[k], ny[k]) != bw.at(px, py)) continue;  // connect equal values only
          comp[ny[k] * w + nx[k]] = n;
          queue.push_back(ny[k] * w + nx[k]);
        }
      }
      ++n;
    }
  }
  // Pass 2: extrema. Scanning in raster order, a strictly better coordinate replaces the point,
  // so of the points that tie the first one met is kept: min_x/max_x get the smallest y, min_y is
  // the first pixel and max_y the first pixel of the last row.
  std::vector<BlobFeatures> f(n);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const int c = comp[y * w + x];
      if (c < 0) continue;
      FeaturePoint p;
      p.x = static_cast<uint16_t>(x);
      p.y = static_cast<uint16_t>(y);
      p.theta_q13 = theta.at(x, y);
      BlobFeatures& b = f[c];
      if (b.pixel_count == 0) {
        b.min_x = b.max_x = b.min_y = b.max_y = p;
        b.min_sum = b.max_sum = b.min_diff = b.max_diff = p;
      } else {
        if (x < b.min_x.x) b.min_x = p;
        if (x > b.max_x.x) b.max_x = p;
        if (y > b.max_y.y) b.max_y = p;
        // Diagonals, also strict: the first pixel met on a tie.
        if (x + y < b.min_sum.x + b.min_sum.y) b.min_sum = p;
        if (x + y > b.max_sum.x + b.max_sum.y) b.max_sum = p;
        if (x - y < b.min_diff.x - b.min_diff.y) b.min_diff = p;
        if (x - y > b.max_diff.x - b.max_diff.y) b.max_diff = p;
      }
      ++b.pixel_count;
    }
  }
  std::stable_sort(f.begin(), f.end(), [w](const BlobFeatures& a, const BlobFeatures& b) {
    if (a.max_y.y != b.max_y.y) return a.max_y.y < b.max_y.y;
    return a.min_y.y * w + a.min_y.x < b.min_y.y * w + b.min_y.x;
  });
  return f;
}

// What Segmenter::run must return for these inputs.
inline SegmentList segment(ImageView<const uint8_t> bw, ImageView<const int16_t> theta, Direction d,
                           const SegmenterOptions& options) {
  SegmentList out;
  const std::vector<uint8_t> drop = droppedPixels(bw, options.label_capacity, &out.dropped_pixels);
  for (const BlobFeatures& f : components(bw, theta, drop)) {
    if (static_cast<int64_t>(f.pixel_count) < options.min_pixels) continue;
    if (static_cast<int>(out.segments.size()) >= options.segment_capacity) {
      ++out.segment_overflow;
      continue;
    }
    out.features.push_back(f);
    out.segments.push_back(segmentFromFeatures(f, d));
  }
  return out;
}

// Empty when equal, else a description of the first difference.
inline std::string difference(const SegmentList& got, const SegmentList& want) {
  std::ostringstream os;
  if (got.dropped_pixels != want.dropped_pixels) {
    os << "dropped_pixels " << got.dropped_pixels << " != " << want.dropped_pixels << "; ";
  }
  if (got.segment_overflow != want.segment_overflow) {
    os << "segment_overflow " << got.segment_overflow << " != " << want.segment_overflow << "; ";
  }
  if (got.segments.size() != want.segments.size() || got.features.size() != want.features.size()) {
    os << "sizes got " << got.segments.size() << "/" << got.features.size() << " want "
       << want.segments.size() << "/" << want.features.size() << "; ";
  }
  const std::size_t n = std::min(got.features.size(), want.features.size());
  for (std::size_t i = 0; i < n; ++i) {
    if (!(got.features[i] == want.features[i]) ||
        (i < got.segments.size() && i < want.segments.size() &&
         !(got.segments[i] == want.segments[i]))) {
      os << "first difference at index " << i << ": got " << printed(got.features[i]) << " "
         << (i < got.segments.size() ? printed(got.segments[i]) : std::string("-")) << " want "
         << printed(want.features[i]) << " "
         << (i < want.segments.size() ? printed(want.segments[i]) : std::string("-"));
      break;
    }
  }
  if (os.str().empty() && got.features.size() != want.features.size()) {
    os << "first difference at index " << n;
  }
  return os.str();
}

}  // namespace oracle
}  // namespace ravven_tag
