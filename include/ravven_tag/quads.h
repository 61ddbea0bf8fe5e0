// Stage 6 `quads`: segment orientation (the thesis's winding rule), segment connection and loop
// search (Olson 2011), corners from line intersections, then sub-pixel refinement of every edge
// on the gray image (docs/design.md "Back end").
//
// Input is what the front end (CPU model or FPGA) hands over: per Kirsch direction a list of
// segments with the theta at the blob's max-x point, and the gray image. Steps:
//  1. Filter: a segment must be long enough, and the gray image must show the same contrast
//     across it at three points along it (a quarter, half and three quarters of the way).
//     Why: a blob that joins edges across the tag interior (thesis Fig. 5.46) gives a long
//     "segment" whose two sides are not consistently dark and bright; the check removes these.
//  2. Orient: swap the endpoints so that, walking from start to end, the dark side is on the left.
//     The outer edge of a tag's black border then runs counter-clockwise on the screen. Why the
//     gray image and not theta (the thesis's rule, used when no gray image is given): theta is
//     taken at the blob's max-x point, which for an edge of a tag is at a corner, where the
//     gradient turns; measured on the built-in scene, theta disagrees with the edge's normal by
//     more than 35 degrees for most segments.
//  3. Merge collinear pieces: an edge split between two Kirsch directions or broken by noise
//     becomes one segment when the pieces are nearly collinear, the same way round, and close.
//  4. Connect: each segment to the others that turn left by min_turn_deg..180-min_turn_deg and whose lines meet
//     near its end and near their start, either segment allowed to run on past the corner (a
//     grid over segment bounding boxes, not all pairs); depth-4 search for closed loops.
//  5. Corners: intersections of consecutive segment lines; reject non-convex, tiny or
//     degenerate quads; duplicates (the same loop found from another start) are removed.
//  6. Cut before refining (refinement is most of this stage's time): slivers and near-triangles,
//     loops whose sides do not show the border's contrast at their unrefined position,
//     completions whose segments cover under half their sides, quads of one flat tone inside
//     (min_interior_range_fraction); candidates with the same corners are refined once.
//  7. Refine: for each edge, sample the gray image along the normal at points spread along the
//     edge (the peak searched no farther across than a sixth of the neighbouring sides, so a
//     small tag's data cells stay out of reach), locate the edge at the centre of the rise around
//     the strongest gradient (the centroid of the rise above half its peak, followed up to a
//     border cell: sub-pixel on a sharp edge, the middle of the exposure on a smeared one), fit
//     a line through them (total least squares, once more without the points far off the first
//     fit) and intersect neighbouring lines again.
//  Step 1 also splits a long segment that fails the contrast test into the stretches along which
//  the contrast holds (a tag edge that the blob continues past), and a blob that bends at a corner
//  into its two legs (the corner from its eight extrema, or, for a flat corner between the same
//  extrema as both legs, from the edge located across its line in the gray image); step 4 lets a
//  segment run on past a corner by up to max_overshoot_fraction of its length.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <vector>

#include "ravven_tag/detection.h"
#include "ravven_tag/image.h"
#include "ravven_tag/kirsch.h"
#include "ravven_tag/segmenter.h"
#include "ravven_tag/status.h"

namespace ravven_tag {

// Which quads stage 6 looks for: those whose inside is the dark side of their edges (the outer
// edge of a classic layout's black border: tag36h11, tag36h10, tag25h9, tag16h5), those whose
// inside is the light side (the inner edge of the dark ring of tagStandard41h12, tagStandard52h13,
// tagCircle21h7, tagCircle49h12, tagCustom48h12: libapriltag's reversed_border), or both. The
// Detector sets it from its families.
enum class QuadPolarity { kDarkInside, kLightInside, kBoth };

struct QuadOptions {
  // Shortest segment used, in pixels (|dx| + |dy|). Default 4. Lower finds smaller tags and
  // costs more time; tags smaller than ~4x this on a side are missed.
  int min_segment_length = 4;
  // Largest angle between a segment's normal and its theta, degrees, when orienting by theta
  // (no gray image). Default 35.
  double max_theta_misalignment_deg = 35.0;
  // Smallest contrast across a segment, gray levels, when orienting on the gray image. Default 8.
  double min_contrast = 8.0;
  // Largest gap between the end of one segment and the start of the next, as a fraction of the
  // shorter one's length, and at least min_gap_px. Defaults 0.5 and 6 px.
  double max_gap_fraction = 0.5;
  double min_gap_px = 6.0;
  // How far a segment may run on past a corner of the quad, as a fraction of its length (the
  // quad's side keeps the rest). Default 0.75: the top edges of a row of tags printed on one
  // baseline, or a tag's edge and the box edge it is printed against, come as one segment, and
  // the tag's own side is then only a part of it. 0.5 finds fewer tags on the peer photos.
  double max_overshoot_fraction = 0.75;
  // Smallest turn between consecutive sides, degrees (the largest interior angle is 180 minus
  // this). Default 12: a tag seen from 80-85 degrees off its normal within a metre, long and
  // thin with its near end wider, has interior angles of 160-168 degrees (the bench's 0.3-1 m,
  // 75-85 degree cell: 8 of 15 tags found with 15, 11 with 12; 12 costs 1% more candidates on
  // clutter and finds the same tags everywhere else); AprilTag 3 allows 170.
  double min_turn_deg = 12.0;
  // Collinear merge: pieces within this angle (degrees) and gap (px) become one segment.
  double merge_angle_deg = 12.0;
  double merge_gap_px = 6.0;
  // Smallest quad area accepted, pixels^2. Default 64 (an 8x8 tag).
  double min_area_px2 = 64.0;
  // Sub-pixel refinement of the edges on the gray image. Default on.
  bool refine_edges = true;
  // Half-width of the search across each edge during refinement, pixels. Default 3.
  double refine_search_px = 3.0;
  // Close chains of three sides with a fourth through the open ends, kept only when refinement
  // finds that edge on the gray image. Default on (small tags often give no segment on one side).
  bool complete_three_sides = true;
  // Before refinement, a quad whose interior is one flat tone is dropped: the gray range over a
  // 6x6 grid across its middle 60% must reach this fraction of the contrast across its edges.
  // Inside a tag of the classic layout (tag36h11, tag36h10, tag25h9, tag16h5: every data cell
  // inside the black border, which the grid samples at least once per cell) the data cells give
  // both tones; a block of black data cells, which closes a loop of its own, is black inside.
  // Those are most of the quads of a frame with many tags, and refinement is most of this
  // stage's time. 0 = off; the Detector turns it off for other layouts (tagStandard*, tagCircle*).
  // Default 0.25.
  double min_interior_range_fraction = 0.25;
  // The tag's side in cells along the edge the quads follow (the family's width_at_border: 8
  // for tag36h11; the Detector sets it from its families, the largest of them). When > 0,
  // refinement checks after its first pass that the cell rings on both sides of that edge are
  // there: at 8 points along each side, half a cell (0.5 / border_cells of the side) inside and
  // outside, the inside must be darker (lighter for a light inside) by min_contrast / 2. A side
  // where 2 or more of the 8 are not drops the quad before the second pass (counted in
  // no_border). On a tag of any layout both rings are one tone (the border and the margin or
  // ring around it); the quads that grids, tiled floors and text make from pieces of several
  // edges cross other tones there: on line grids three quarters of the quads that refine.
  // 0 = off. Default 0.
  int border_cells = 0;
  // Polarity of the quads looked for (QuadPolarity). Default kDarkInside; each polarity is its own
  // loop search over the same oriented segments (the segments turned round for kLightInside).
  QuadPolarity polarity = QuadPolarity::kDarkInside;
  // Most quads returned per frame (the rest are counted as dropped). Default 1024.
  int max_quads = 1024;
  // Threads for the orientation, the connection, the loop search and the refinement (and the
  // Detector's pose stage), 1 .. kMaxThreads (parallel.h); the result does not depend on it.
  // Default 1.
  int threads = 1;
};

struct QuadCounters {
  uint32_t segments_in = 0;
  uint32_t segments_used = 0;   // after the length / theta filter
  uint32_t segments_merged = 0; // after the collinear merge
  uint32_t loops = 0;           // closed loops found
  uint32_t completed = 0;       // three-side chains closed (before refinement confirmed them)
  uint32_t quads = 0;           // accepted
  uint32_t rejected = 0;        // non-convex, tiny, degenerate or duplicate
  uint32_t no_contrast = 0;     // dropped before refinement: a side without the border's contrast
  uint32_t flat_interior = 0;   // dropped before refinement: one tone inside (min_interior_range_fraction)
  uint32_t no_border = 0;       // dropped in refinement: no border ring (border_cells)
  uint32_t duplicates = 0;      // candidates with another's corners (groupTolerance), refined only if it failed
  uint32_t dropped = 0;         // beyond max_quads
  uint32_t inside_tag = 0;      // candidate groups not refined: inside (or, completions, covered by) a quad the visitor read as a tag
};

// Ok when every option is inside its range (lengths, gaps, areas >= 0, search > 0, overshoot in
// [0.5, 1)).
Status checkQuadOptions(const QuadOptions& options);

// Oriented segment (step 2), in double precision: the dark side is on the left of start -> end.
struct OrientedSegment {
  Point2d start, end;
  double theta = 0;  // radians, dark -> bright
};

// Steps 1-3 alone (exposed for tests and the stage viewer). `gray` may be empty: then theta
// orients.
void orientSegments(const std::array<SegmentList, kNumDirections>& segments, ImageView<const uint8_t> gray,
                    const QuadOptions& options, std::vector<OrientedSegment>* out, QuadCounters* counters);

// What findQuads hands its output to as it goes (the detector decodes there), a batch at a time
// (the quads one wave of refinement output, see findQuads).
// `prepare` (may be empty): called with each batch, in output order, before any of it is
// visited, so that the visitor's work on the batch can be done at once on the stage's threads.
// `visit`: called for every quad of the batch in turn, with its index in it. Returns true when
// the quad holds a tag whose interior cannot hold another (the classic layouts: tag36h11,
// tag25h9, tag16h5).
// Both are called on findQuads' calling thread.
struct QuadVisitor {
  std::function<void(const std::vector<Quad>& batch)> prepare;
  std::function<bool(const Quad& quad, int index)> visit;
};

// Reentrant: all scratch memory is local or in `out`.
// With a visitor (and refine_edges), candidates run in two waves: first the groups that lie
// inside no larger candidate, then the rest, less those inside a quad the visitor read as a tag
// (its data cells and the inner edge of its border make many smaller loops: on the flight bag's
// floor of tags, skipping them saves 37% of the refinement instructions). The first wave's
// loops go before its three-side completions, and a completion that a tag read from a loop
// covers is not refined either (the tag again, with a corner elsewhere: a third of a busy
// frame's refinements, all dropped as near-copies before). Tags of a classic layout do not
// nest and are a margin apart, so what is skipped could only have been that tag or a piece of
// it. Without a visitor every group is refined, as before.
Status findQuads(const std::array<SegmentList, kNumDirections>& segments, ImageView<const uint8_t> gray,
                 const QuadOptions& options, std::vector<Quad>* out, QuadCounters* counters,
                 const QuadVisitor* visit = nullptr);

// Step 6 alone: refines the four edges of `quad` on `gray`; returns false (quad unchanged) when
// an edge cannot be found.
// first_edge (0..3): the edge refined first (edge i runs from p[i] to p[i+1]); the result does
// not depend on it, only how soon a quad whose edge is missing fails.
bool refineQuad(ImageView<const uint8_t> gray, double search_px, Quad* quad, int first_edge = 0);

}  // namespace ravven_tag
