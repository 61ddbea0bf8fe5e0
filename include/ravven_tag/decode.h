// Stage 7 `decode`: reads the payload of candidate quads against libapriltag's code books, and
// de-duplicates the detections (thesis 2.5; Olson 2011 "AprilTag"; Wang & Olson 2016 /
// Krogius et al. 2019 "AprilTag 2/3").
//
// For one quad and one family:
//  1. Homography H from tag coordinates to pixels through the quad's 4 corners (closed-form
//     square-to-quad solution, double). Quads that are not finite, not strictly convex, or larger
//     than 1e6 px are rejected. Either winding is accepted (a clockwise quad is mirrored back
//     to counter-clockwise first); the output always follows detection.h.
//  2. Black / white model fitted on the border (AprilTag 3's "graymodel"): the cells of the
//     ring just inside the outer edge of the border and of the ring just outside it are sampled
//     at their centres (bilinear, through H), and each ring gets its own least-squares plane
//     I = a*x + b*y + c over tag coordinates, so a lighting gradient across the tag is followed.
//     Which ring is dark depends on the family (reversed_border). Outer-ring samples outside the
//     image are skipped; every other sample must lie inside the image or the quad is dropped.
//  3. Checks before reading bits (both cheap, both false-positive filters):
//      - contrast: white model minus black model at the tag centre >= min_white_black_diff
//        (AprilTag 3's qtp.min_white_black_diff, default 5), so a uniform quad never decodes;
//      - border consistency (an addition to AprilTag 3): at most max_border_error_fraction of
//        the ring samples may fall on the wrong side of the threshold; on random texture about
//        half of them do, so this removes almost every false quad before the code book is asked
//        (test_decode: 10000 random quads on smoothed noise gave 1 false tag36h11 without it, 0
//        with it), while corners jittered by up to 2 px on the demo scene decode exactly as
//        often with it as without.
//  4. Each data bit is sampled (bilinear) at its cell centre, minus the threshold there (the
//     midpoint of the two planes). The values sit on the total_width x total_width cell grid
//     (border cells filled with their own samples), and are sharpened as AprilTag 3 does:
//     v += decode_sharpening * (4 v - sum of the 4 neighbours), which undoes part of the blur
//     between neighbouring cells. Bit = value > 0 (white = 1, as libapriltag draws them).
//  5. The code is read in 4 rotations of the cell grid and looked up with a Hamming tolerance.
//     The lowest Hamming distance wins; a tie between two different (id, rotation) answers is
//     ambiguous and gives no detection (it only happens when max_hamming >= h / 2).
//  6. Decision margin, exactly AprilTag 3's: min(mean of v over the white bits, mean of -v over
//     the black bits), each mean with one extra count in its denominator (so an all-white code
//     scores 0). It is the *averaged* variant, not the minimum over bits, so its numbers compare
//     directly with apriltag_detection_t::decision_margin.
// Differences from AprilTag 3, which explain margins within about +-12 % of libapriltag's on the
// same quads (test_decode): border samples are bilinear (AprilTag 3 takes the nearest pixel), and
// the border cells enter the sharpening with their own samples (AprilTag 3 uses 0 there).
//
// Output corners are the input corners, cyclically shifted so that p[0] is the upright tag's
// (-1, +1) corner; H is rotated to match, c = H * (0, 0, 1).
//
// Families: every family libapriltag 3.3 ships, including those whose data bits lie outside the
// border ("standard", "circle" and "custom" layouts, reversed_border = true): tag16h5, tag25h9,
// tag36h10, tag36h11, tagCircle21h7, tagCircle49h12, tagCustom48h12, tagStandard41h12,
// tagStandard52h13. For the reversed layouts the quad is the inner edge of the dark ring (the
// `quads` stage must find quads whose inside is lighter). Their data bits outside the quad reach
// 1.6 tag units from the centre (tagStandard41h12), so a tag near the frame's edge can have some
// beyond it: up to 6 such cells are decoded as erasures (any value), a match with d errors on the
// known bits taken when it is no likelier by chance than a match within max_hamming of a whole
// word (V(n - e, d) 2^e <= V(n, max_hamming), V the Hamming ball: 41 bits, max_hamming 2: 6
// erasures at d = 0, 4 at d = 1).
//
// Hamming lookup: a multi-index ("pigeonhole") table per family, built once in the Decoder's
// constructor and immutable afterwards. The code is cut into max_hamming + 1 disjoint chunks of
// bits; a code within max_hamming of the read word agrees with it on at least one whole chunk,
// so each chunk value indexes (through a hash) the codes that contain it, and the few candidates
// found are checked with a popcount. The answer is exact (the nearest code within max_hamming).
// Memory (lookupBytes(), with the sampling layout) is about 4 * ncodes * (max_hamming + 1) bytes
// for the entries plus up to twice that for the bucket offsets: 23 KB for tag36h11 at
// max_hamming 2, 29 KB at 3; 2.1 MB for tagCircle49h12 (65535 codes) at 3; built in well under
// 1 ms for tag36h11, under 20 ms for the big families. No neighbour table of ncodes * C(nbits, <=
// max_hamming) words (391 k entries for tag36h11 at 2, 4.6 M at 3, 80 M for tagCircle49h12 at 2) is
// ever built, so max_hamming 3 needs nothing lazy: it costs one more chunk per family.
//
// Threading: TagFamily and Decoder are movable, not copyable; Decoder::decode is const and
// touches no shared mutable state, so one Decoder may decode from many threads at once.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "ravven_tag/detection.h"
#include "ravven_tag/image.h"
#include "ravven_tag/status.h"

// libapriltag's family struct (apriltag/apriltag.h), forward-declared to keep its C headers out.
struct apriltag_family;
typedef struct apriltag_family apriltag_family_t;

namespace ravven_tag {

// Owns one libapriltag family, created by name with libapriltag's own constructor
// (tag36h11_create ...), so no code book is ever retyped here.
class TagFamily {
 public:
  // Creates `name`. Unknown name -> kInvalidArgument whose message lists knownNames().
  static Status create(const std::string& name, TagFamily* out);
  // The names create() accepts.
  static std::vector<std::string> knownNames();

  TagFamily() = default;  // empty (valid() == false)
  ~TagFamily();
  TagFamily(TagFamily&& other) noexcept;
  TagFamily& operator=(TagFamily&& other) noexcept;
  TagFamily(const TagFamily&) = delete;
  TagFamily& operator=(const TagFamily&) = delete;

  bool valid() const { return family_ != nullptr; }
  const apriltag_family_t* get() const { return family_; }
  const std::string& name() const { return name_; }

 private:
  void reset();

  apriltag_family_t* family_ = nullptr;
  void (*destroy_)(apriltag_family_t*) = nullptr;
  std::string name_;
};

struct DecoderOptions {
  // Bits the Hamming lookup may correct, 0..3. 2 is AprilTag 3's default; 3 is cheap here (see
  // the top of this file) but raises false positives, and for tag16h5 (h = 5) it is ambiguous.
  // Each family corrects at most familyHammingLimit() of it.
  int max_hamming = 2;
  // AprilTag 3's decode_sharpening (default 0.25): weight of the Laplacian added to the bit
  // values, 0 = off. Helps small, blurred tags; raise to ~0.5 for very soft images.
  double decode_sharpening = 0.25;
  // Detections with a decision margin below this are dropped. 0 keeps everything that decodes,
  // as AprilTag 3's detector does; 20..40 (8-bit images) trades recall for fewer false positives.
  double min_decision_margin = 0.0;
  // White model minus black model at the tag centre must reach this many gray levels
  // (AprilTag 3's qtp.min_white_black_diff, default 5).
  double min_white_black_diff = 5.0;
  // Largest fraction of border-ring samples allowed on the wrong side of the threshold, 0..1
  // (1 = off, AprilTag 3's behaviour). 0.25 keeps real tags with corners off by a fraction of a
  // cell, and rejects random texture, where about half are wrong.
  double max_border_error_fraction = 0.25;
};

// The bits decode corrects in `family`: max_hamming, but at most one less than the (h - 1) / 2
// that the family's minimum distance h can correct at all. At that limit a random word reads as
// a code too often: tag16h5 (h = 5, 30 codes) at 2 takes one word of texture in four (30 codes x
// 4 rotations x 137 words within 2 bits of each / 2^16), AprilTag 3 found 253 false tags on the
// synthetic tag16h5 frames so, and at 1 one in thirty. The other families (h >= 7) keep 2.
int familyHammingLimit(const TagFamily& family, int max_hamming);

class Decoder {
 public:
  // Takes ownership of the families. Invalid options or an empty / invalid family make status()
  // an error; decode() then returns that error.
  explicit Decoder(std::vector<TagFamily> families, DecoderOptions options = DecoderOptions());
  ~Decoder();
  Decoder(Decoder&&) noexcept;
  Decoder& operator=(Decoder&&) noexcept;
  Decoder(const Decoder&) = delete;
  Decoder& operator=(const Decoder&) = delete;

  const Status& status() const { return status_; }
  const DecoderOptions& options() const { return options_; }
  const std::vector<TagFamily>& families() const { return families_; }
  // Bytes held by the Hamming lookup tables of all families.
  std::size_t lookupBytes() const;

  // Decodes `quad` (corners in detection.h's order and pixel convention) in `gray` and appends
  // one detection per family that decodes (0 or more). A quad that cannot be a tag (degenerate,
  // outside the image, no contrast, no code within max_hamming) is not an error: nothing is
  // appended and Ok is returned. Errors: null `out`, empty or too small (< 2x2) image, or a
  // Decoder whose status() is an error.
  Status decode(ImageView<const uint8_t> gray, const Quad& quad,
                std::vector<Detection>* out) const;

  // The Hamming lookup alone (no rotation): the code of families()[family_index] nearest to
  // `word` (its low nbits bits, MSB = bit 0 of libapriltag's bit_x / bit_y order) if it lies
  // within max_hamming and no other code is as near. False when none, ambiguous, or bad index.
  bool matchCode(std::size_t family_index, uint64_t word, int* id, int* hamming) const;

  struct FamilyTable;  // per-family layout and lookup (decode.cpp)

 private:
  std::vector<TagFamily> families_;
  DecoderOptions options_;
  Status status_;
  std::vector<FamilyTable> tables_;
};

// Removes detections that repeat one tag: two detections of the same family and id whose corner
// polygons overlap (or touch) keep the better one: lower hamming, then higher decision margin,
// then the earlier one in the vector. Survivors keep their relative order. Deterministic:
// candidates are taken best first, and one is kept when it overlaps no kept detection of its
// family and id. Detections with non-finite corners never overlap anything.
// `no_nesting` (the classic layouts, whose tags neither nest nor overlap in the world): a
// detection whose centre lies inside a better one's corners is dropped too, whatever its id: a
// code read in a piece of a tag (a few data cells, the border's inner edge). tag16h5 (h = 5) at
// max_hamming 2 reads such pieces as other ids.
void deduplicate(std::vector<Detection>* detections, bool no_nesting = false);

}  // namespace ravven_tag
