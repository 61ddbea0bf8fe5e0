// Stage 5 `segmenter`: single-pass 4-connected connected-component analysis with a merger table
// and per-blob extrema, one line segment per blob (thesis 2.4, 4.3.4.3, 5.4.3, Figs. 5.44, 7.2).
//
// Connectivity: 4-connected between pixels of the same nonzero value. With 0/1 planes this is the
// thesis's segmenter; binarize may write 1 and 2 for the two polarities of an edge, which keeps the
// outer and inner edge of a thin black border apart (see BinarizeOptions::split_polarity).
//
// One raster pass, one row of labels. Every blob keeps four feature registers: the points with
// minimum x, maximum x, minimum y and maximum y, each with the theta there. Ties are broken by
// raster order: the first pixel met in the scan wins (so min_x / max_x take the smallest y, and
// min_y / max_y the smallest x). The segment of a blob is the longest of the six lines between its
// four points by |dx| + |dy| (eq. 4.5), the first in the order
// (minX,maxX) (minX,minY) (minX,maxY) (maxX,minY) (maxX,maxY) (minY,maxY) on a tie; its theta is the
// theta at the max_x point.
//
// The thesis's hardware segmenter never produced correct segments (5.5.1; its merge code drops
// features, Fig. 7.2). Ours merges the four feature registers of two blobs by the same rule as a
// pixel update, which is associative, so the result equals a two-pass labelling followed by the
// extrema (test/test_segmenter.cpp checks this against such an oracle).
//
// Output order: blobs in the order they finish in the scan, i.e. by the row of their max_y point,
// then by their first pixel (the min_y point) in raster order.
//
// Capacity, as the hardware: at most options.label_capacity labels open at once (labels are
// recycled at the end of each row once no pixel refers to them) and at most
// options.segment_capacity segments per direction per frame. A pixel that would start a new blob
// while no label is free is treated as background and counted in `dropped_pixels`; finished blobs
// past the segment capacity are counted in `segment_overflow`. Output is always well-formed.
#pragma once

#include <cstdint>
#include <vector>

#include "ravven_tag/fixed_point.h"
#include "ravven_tag/image.h"
#include "ravven_tag/kirsch.h"
#include "ravven_tag/status.h"

namespace ravven_tag {

struct FeaturePoint {
  uint16_t x = 0;
  uint16_t y = 0;
  int16_t theta_q13 = 0;
  bool operator==(const FeaturePoint& o) const {
    return x == o.x && y == o.y && theta_q13 == o.theta_q13;
  }
};

struct BlobFeatures {
  FeaturePoint min_x, max_x, min_y, max_y;
  // Our addition: the extrema along the diagonals, min / max of x + y and of x - y (four more
  // registers of adders and comparators, same tie-break). The segment still comes from the four
  // thesis points; the back end uses these to split a blob that bends at a corner which no axis
  // extremum reaches (quads.h).
  FeaturePoint min_sum, max_sum, min_diff, max_diff;
  uint32_t pixel_count = 0;
  bool operator==(const BlobFeatures& o) const {
    return min_x == o.min_x && max_x == o.max_x && min_y == o.min_y && max_y == o.max_y &&
           min_sum == o.min_sum && max_sum == o.max_sum && min_diff == o.min_diff &&
           max_diff == o.max_diff && pixel_count == o.pixel_count;
  }
};

struct LineSegment {
  uint16_t x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // endpoints (pixel coordinates)
  int16_t theta_q13 = 0;                    // theta at the blob's max_x point
  Direction direction = Direction::kN;      // Kirsch direction of the binary plane
  bool operator==(const LineSegment& o) const {
    return x0 == o.x0 && y0 == o.y0 && x1 == o.x1 && y1 == o.y1 && theta_q13 == o.theta_q13 &&
           direction == o.direction;
  }
};

// The default SegmenterOptions::segment_capacity, what a direction's list region of the FPGA
// (list layout 1, docs/stream_format.md section 11) holds by default.
constexpr int kDefaultSegmentCapacity = 4096;

// Longest of the six lines between the four extrema (see above).
LineSegment segmentFromFeatures(const BlobFeatures& f, Direction d);

struct SegmenterOptions {
  // Open labels at once, 1 .. 65535. Default 2048 (the thesis's 11-bit BRAM addresses).
  int label_capacity = kLabelCapacity;
  // Segments kept per direction per frame, 0 .. 65535. Default kDefaultSegmentCapacity (4096):
  // the FPGA's lists live in DDR (list layout 1), sized for it; fine textures overflow 2048. The
  // thesis's results BRAM (and list layout 0, the list in the pixel words' segment fields) holds
  // kSegmentCapacity (2048), the most an emulated device of layout 0 keeps.
  int segment_capacity = kDefaultSegmentCapacity;
  // Blobs with fewer pixels are dropped before they take a segment slot (not counted as
  // overflow). 1 keeps all (the thesis). Default 5: a 4-connected blob of n pixels spans at
  // most n - 1 pixels (|dx| + |dy|), so a blob of under 5 can give no segment of the `quads`
  // stage's default min_segment_length (4), and dropping it here loses nothing downstream. Over
  // dense clutter (a checkerboard floor, grids, fine texture) most blobs are such dots and
  // corners, and they took the segment slots that the tags in the lowest rows needed.
  int min_pixels = 5;
};

// Ok when every option is inside its documented range (Segmenter::run checks it too).
Status checkSegmenterOptions(const SegmenterOptions& options);

struct SegmentList {
  std::vector<LineSegment> segments;
  std::vector<BlobFeatures> features;  // parallel to segments
  uint32_t dropped_pixels = 0;         // pixels refused for lack of a free label
  uint32_t segment_overflow = 0;       // finished blobs past segment_capacity
  void clear() {
    segments.clear();
    features.clear();
    dropped_pixels = 0;
    segment_overflow = 0;
  }
};

// Holds the scratch memory of the pass (row of labels, merger table, feature registers), reused
// from frame to frame. Not thread-safe: use one Segmenter per thread. No global state.
class Segmenter {
 public:
  // bw: 0 = background, any other value = foreground, connected to 4-neighbours of the same
  // value. theta_q13: per-pixel angle, same size.
  // `out` is cleared first.
  Status run(ImageView<const uint8_t> bw, ImageView<const int16_t> theta_q13, Direction direction,
             const SegmenterOptions& options, SegmentList* out);

 private:
  // One foreground run of a row: [begin, end) of one value, and (once the row is done) the root
  // label of its pixels.
  struct Run {
    int32_t begin = 0, end = 0;
    int32_t label = -1;
    uint8_t value = 0;
  };

  int32_t findRoot(int32_t label);
  int32_t unite(int32_t a, int32_t b);  // a, b distinct roots; returns the surviving root
  int32_t newLabel(int x, int y, int16_t theta, uint32_t* next_order);  // free_ not empty
  // The row's runs (cur_runs_) pixel by pixel through the labels of the row above; the only
  // way when a pixel may find no free label. Returns whether one did not.
  bool labelRowByPixels(int y, const uint8_t* bw_row, const uint8_t* bw_above, const int16_t* theta_row,
                        bool above_dropped, uint32_t* next_order, bool* merged, SegmentList* out);
  // The same through the runs of the row above (prev_runs_); needs a free label for every run
  // and no refused pixel in the row above.
  void labelRowByRuns(int y, const int16_t* theta_row, uint32_t* next_order, bool* merged);
  void finishBlob(int32_t root, Direction direction, const SegmenterOptions& options,
                  SegmentList* out);

  // Labels of the previous and the current row, -1 = none, for the pixel-by-pixel labelling;
  // valid only where bw != 0 (a row labelled by runs keeps them in its runs).
  std::vector<int32_t> row_labels_;
  std::vector<int32_t> cur_labels_;
  std::vector<Run> prev_runs_, cur_runs_;  // the runs of the previous and the current row
  // The merger table and feature registers, label_capacity entries each (apart: the end of each
  // row walks every open label's parent and seen flag, not its registers).
  std::vector<BlobFeatures> features_;
  std::vector<int32_t> parent_;  // union-find; a root is its own parent
  std::vector<uint32_t> order_;  // creation sequence number; the root of a merge is the older label
  std::vector<uint8_t> seen_;    // root only: the blob has a pixel in the current row
  std::vector<int32_t> free_;       // free label stack
  std::vector<int32_t> open_;       // allocated labels, in creation order
};

// Stage 5 on a frame: direction plane d through (*segmenters)[d] (one Segmenter per direction,
// each keeping its buffers), on up to `threads` threads, the directions drawn one at a time as
// threads come free (their edge counts differ). The lists do not depend on `threads`. Returns
// the first direction's error, if any.
Status segmentDirections(std::array<Segmenter, kNumDirections>* segmenters,
                         const std::array<ImageView<const uint8_t>, kNumDirections>& bw,
                         ImageView<const int16_t> theta_q13, const SegmenterOptions& options, int threads,
                         std::array<SegmentList, kNumDirections>* out);

}  // namespace ravven_tag
