// FPGA output format: the 64-bit pixel word of thesis Table 7.1 and the segment sub-stream that
// rides in its 16-bit segment field (docs/design.md "FPGA backend"; thesis 4.3.4.3, 5.4.3, Table 7.1).
// docs/stream_format.md has the same specification as tables. The CPU model emits it
// (encodeFrame) and the FPGA front end decodes it (decodeFrame), so both sides share one grammar.
//
// ---- Pixel word (one per pixel, raster order, written by VDMA) --------------------------------
//   bits 63..56  gray            u8
//   bits 55..48  Kirsch N byte   u8  = min(255, response_N  >> kKirschByteShift)
//   bits 47..40  Kirsch NW byte  u8  = min(255, response_NW >> kKirschByteShift)
//   bits 39..32  Kirsch W byte   u8  = min(255, response_W  >> kKirschByteShift)
//   bits 31..24  Kirsch SW byte  u8  = min(255, response_SW >> kKirschByteShift)
//   bits 23..8   segment field   u16 (word i of the segment sub-stream, i = y * width + x)
//   bits  7..0   reserved        0 (decodeFrame rejects anything else: catches a shifted bus)
// The segment fields of frame N+1 carry the segment list of frame N (the results BRAM is read out
// during the next frame). Row padding of a VDMA stride is not part of the sub-stream.
//
// ---- Segment sub-stream: 16-bit words --------------------------------------------------------
//   bits 15..13 f (field code), bits 12..11 s (sub-field), bits 10..0 payload (11 bits)
//
//   f  s        payload                       meaning
//   0  d        x0      (0 .. width-1)        segment record word 0, direction d
//   1  d        y0      (0 .. height-1)       segment record word 1
//   2  d        x1                            segment record word 2
//   3  d        y1                            segment record word 3
//   4  d        theta11 (two's complement)    segment record word 4: thetaQ13ToTheta11(theta)
//   5  d        count, bits 10..0 then 21..11 end record: two words per direction
//   6  d        segment_overflow lo, hi, then end record: four words per direction
//               dropped_pixels lo, hi
//   7  0        crc bits 10..0                check word 0
//   7  1        crc bits 15..11 in bits 4..0, check word 1 (bits 10..5 must be 0)
//               bits 10..5 = 0
//   7  2        record format (1)             format word: the records carry features
//   7  3        0x7FF                         idle word 0xFFFF (everything after the list)
//   7  2 with a payload other than 1, and 7 3 with any other payload: never valid
//   d: 0 N, 1 NW, 2 W, 3 SW (Direction).
//
// Grammar (a word out of place is a kCorruptStream error; there is no resynchronization):
//   stream   := basic | extended
//   basic    := record* end check idle*
//   extended := format xrecord* end check idle*
//   record   := (0,d) (1,d) (2,d) (3,d) (4,d)        d never decreases from record to record;
//                                                    at most 2048 records per direction
//   format   := (7,2) payload 1                      1 word, 0xF001
//   xrecord  := record features                      23 words
//   features := for p = min_x, max_x, min_y, max_y, min_sum, max_sum, min_diff, max_diff:
//                 (0,d) p.x  (1,d) p.y                                       16 words
//               (6,d) pixel_count bits 10..0, (6,d) bits 21..11              2 words
//   end      := for d = 0,1,2,3: (5,d) (5,d) (6,d) (6,d) (6,d) (6,d)        24 words
//   check    := (7,0) (7,1)                                                   2 words
//   idle     := 0xFFFF
// The parse is unambiguous: the first word says which form follows (a format word, or f = 0 / 5
// for a basic list); the form fixes the length of every record, whose words must have the field
// codes of their position (a feature x word reuses f = 0, a y word f = 1: they are coordinates
// checked like x0 / y0); after a record only f = 0 (the next record) or f = 5 (the end record)
// may follow, and neither can start with f = 7; the check words (s = 0, 1) differ from an idle
// word (s = 3) and from the format word (s = 2) in the sub-field, and check word 1 is at least 7
// bit flips away from 0xFFFF (its six reserved zero bits).
// An empty list is still 26 words (end + check; 27 in the extended form): the hardware sends one
// on the first frame after a reset; an all-idle segment field is a corrupt stream ("missing end
// record").
//
// Why features: the back end (quads.cpp) splits an L-shaped blob at the one of its eight extrema
// (BlobFeatures) farthest from its line, so a list without them gives other quads on a few blobs
// than the CPU chain. It uses the points' coordinates only, never their theta, so the extended
// record carries the coordinates and pixel_count; decoded feature points have theta_q13 = 0.
//
// Numbers of the end record: each is a 22-bit unsigned value sent as two 11-bit words, low word
// first (one serializer for all of them). count is the number of records of direction d, 0 ..
// 2048 (2048 needs the 12th bit, hence two words). segment_overflow and dropped_pixels are the
// SegmentList counters, saturated at kStreamCounterMax (2^22 - 1; a 2048x2048 frame has 2^22
// pixels), segment_overflow also counting the segments that the encoder itself dropped.
// pixel_count of an extended record is sent the same way, saturated the same way.
//
// Check: CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor) over every
// word from the first word (the format word, or the first record word) to the last end-record
// word, each word fed high byte first (i.e. its 16 bits MSB first). Check value: "123456789" ->
// 0x29B1.
//
// Capacity: a frame has width * height segment fields. When the list does not fit, the encoder
// keeps the records in stream order and drops from the end (the last direction's last segments
// first, then the direction before it, ...), so that the 26 (27) words of end + check always fit;
// each dropped segment is added to its direction's segment_overflow. A frame with fewer than 26
// (27) pixels cannot carry any list (kCapacityExceeded). A direction with more than 2048 segments
// (a segmenter configured above the 11-bit results BRAM) keeps its first 2048, the rest go to
// segment_overflow. A 752x480 frame carries 72186 basic or 15692 extended records: the largest
// list the results BRAM can hold (4 x 2048) fits either way (188443 extended words).
//
// What round-trips: x0, y0, x1, y1, direction, the counters (saturated as above), the order of the
// segments; in the extended form also the eight feature points' x, y and pixel_count (saturated).
// theta at 11-bit resolution: decode(encode(s)).theta_q13 ==
// theta11ToThetaQ13(thetaQ13ToTheta11(s.theta_q13)), within half a code (pi/2048) plus half a Q13
// LSB of the original (+pi wraps to -pi). A basic list decodes with empty `features`.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "ravven_tag/fixed_point.h"
#include "ravven_tag/front_end.h"
#include "ravven_tag/image.h"
#include "ravven_tag/kirsch.h"
#include "ravven_tag/segmenter.h"
#include "ravven_tag/status.h"

namespace ravven_tag {
namespace fpga {

// ---- Pixel word --------------------------------------------------------------------------------
constexpr int kPixelGrayShift = 56;
constexpr int kPixelKirschShiftN = 48;  // direction d sits at 48 - 8 d (N, NW, W, SW)
constexpr int kPixelSegmentShift = 8;
constexpr uint64_t kPixelReservedMask = 0xFF;

constexpr int pixelKirschShift(int direction) { return kPixelKirschShiftN - 8 * direction; }

struct PixelWordFields {
  uint8_t gray = 0;
  std::array<uint8_t, kNumDirections> kirsch{};  // indexed by Direction: N, NW, W, SW
  uint16_t segment = 0;                          // the segment-stream word of this pixel
  uint8_t reserved = 0;                          // byte 0, 0 on the wire
  constexpr bool operator==(const PixelWordFields& o) const {
    return gray == o.gray && kirsch[0] == o.kirsch[0] && kirsch[1] == o.kirsch[1] &&
           kirsch[2] == o.kirsch[2] && kirsch[3] == o.kirsch[3] && segment == o.segment &&
           reserved == o.reserved;
  }
};

constexpr uint64_t packPixelWord(const PixelWordFields& f) {
  uint64_t w = static_cast<uint64_t>(f.gray) << kPixelGrayShift;
  for (int d = 0; d < kNumDirections; ++d) {
    w |= static_cast<uint64_t>(f.kirsch[d]) << pixelKirschShift(d);
  }
  w |= static_cast<uint64_t>(f.segment) << kPixelSegmentShift;
  w |= f.reserved;
  return w;
}

// The wire form: reserved byte 0.
constexpr uint64_t packPixelWord(uint8_t gray, uint8_t k_n, uint8_t k_nw, uint8_t k_w, uint8_t k_sw,
                                 uint16_t segment) {
  PixelWordFields f;
  f.gray = gray;
  f.kirsch[0] = k_n;
  f.kirsch[1] = k_nw;
  f.kirsch[2] = k_w;
  f.kirsch[3] = k_sw;
  f.segment = segment;
  return packPixelWord(f);
}

// Keeps the reserved byte, so packPixelWord(unpackPixelWord(w)) == w for every w.
constexpr PixelWordFields unpackPixelWord(uint64_t w) {
  PixelWordFields f;
  f.gray = static_cast<uint8_t>(w >> kPixelGrayShift);
  for (int d = 0; d < kNumDirections; ++d) {
    f.kirsch[d] = static_cast<uint8_t>(w >> pixelKirschShift(d));
  }
  f.segment = static_cast<uint16_t>(w >> kPixelSegmentShift);
  f.reserved = static_cast<uint8_t>(w & kPixelReservedMask);
  return f;
}

constexpr uint16_t pixelWordSegmentField(uint64_t w) {
  return static_cast<uint16_t>(w >> kPixelSegmentShift);
}

// Kirsch response (0 .. kKirschMax) -> the byte of the pixel word; larger inputs clamp to 255.
constexpr uint8_t kirschByte(uint16_t response) {
  return static_cast<uint8_t>(
      (response >> kKirschByteShift) > 255 ? 255 : (response >> kKirschByteShift));
}

// ---- Segment sub-stream words ------------------------------------------------------------------
enum class StreamField : uint8_t {
  kX0 = 0,
  kY0 = 1,
  kX1 = 2,
  kY1 = 3,
  kTheta = 4,
  kCount = 5,     // end record: count lo, hi
  kOverflow = 6,  // end record: segment_overflow lo, hi, dropped_pixels lo, hi
  kControl = 7,   // check words (s = 0, 1) and the idle word (s = 3)
};

constexpr int kStreamFieldShift = 13;
constexpr int kStreamSubShift = 11;
constexpr uint16_t kStreamPayloadMask = 0x7FF;
constexpr int kStreamPayloadBits = 11;
static_assert(kStreamPayloadBits == kCoordBits && kStreamPayloadBits == kTheta11Bits,
              "coordinates and theta fill the 11-bit payload");

constexpr uint16_t kIdleWord = 0xFFFF;
constexpr int kCheckSubLo = 0;
constexpr int kCheckSubHi = 1;
constexpr int kFormatSub = 2;
constexpr int kIdleSub = 3;
constexpr uint16_t kCheckHiPayloadMask = 0x1F;  // crc bits 15..11; payload bits 10..5 are 0

constexpr int kSegmentRecordWords = 5;
constexpr int kEndWordsPerDirection = 6;
constexpr int kEndRecordWords = kEndWordsPerDirection * kNumDirections;  // 24
constexpr int kCheckWords = 2;
constexpr int kListOverheadWords = kEndRecordWords + kCheckWords;  // 26: the empty list
constexpr int kMaxStreamSegmentsPerDirection = kSegmentCapacity;  // 2048: 11-bit results BRAM
constexpr uint32_t kStreamCounterMax = (1u << (2 * kStreamPayloadBits)) - 1u;  // 4194303
constexpr std::size_t kMaxListWords =
    static_cast<std::size_t>(kNumDirections) * kMaxStreamSegmentsPerDirection *
        kSegmentRecordWords +
    kListOverheadWords;  // 40986

// ---- Record formats ------------------------------------------------------------------------------
enum class SegmentRecordFormat : uint8_t {
  kBasic = 0,         // endpoints + theta (the thesis's five words)
  kWithFeatures = 1,  // + the eight BlobFeatures points (x, y) and pixel_count; format word first
};
constexpr int kNumFeaturePoints = 8;
constexpr int kFeatureWords = 2 * kNumFeaturePoints + 2;                      // 18
constexpr int kExtendedRecordWords = kSegmentRecordWords + kFeatureWords;     // 23
constexpr uint16_t kFormatWithFeatures = 1;  // payload of the format word
constexpr std::size_t kMaxExtendedListWords =
    static_cast<std::size_t>(kNumDirections) * kMaxStreamSegmentsPerDirection *
        kExtendedRecordWords +
    kListOverheadWords + 1;  // 188443

constexpr int recordWords(SegmentRecordFormat f) {
  return f == SegmentRecordFormat::kWithFeatures ? kExtendedRecordWords : kSegmentRecordWords;
}
// End + check, plus the format word of the extended form.
constexpr int listOverheadWords(SegmentRecordFormat f) {
  return f == SegmentRecordFormat::kWithFeatures ? kListOverheadWords + 1 : kListOverheadWords;
}
// Records of one format that a frame of width x height can carry at most.
constexpr std::size_t frameRecordCapacity(int width, int height, SegmentRecordFormat f) {
  const std::size_t n = static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
  const std::size_t overhead = static_cast<std::size_t>(listOverheadWords(f));
  return n < overhead ? 0 : (n - overhead) / static_cast<std::size_t>(recordWords(f));
}

// The eight points of a BlobFeatures in stream order: f.*kFeaturePointOrder[p].
constexpr FeaturePoint BlobFeatures::*kFeaturePointOrder[kNumFeaturePoints] = {
    &BlobFeatures::min_x,   &BlobFeatures::max_x,   &BlobFeatures::min_y,
    &BlobFeatures::max_y,   &BlobFeatures::min_sum, &BlobFeatures::max_sum,
    &BlobFeatures::min_diff, &BlobFeatures::max_diff};

constexpr uint16_t makeStreamWord(StreamField f, int sub, uint32_t payload) {
  return static_cast<uint16_t>((static_cast<uint32_t>(f) << kStreamFieldShift) |
                               ((static_cast<uint32_t>(sub) & 3u) << kStreamSubShift) |
                               (payload & kStreamPayloadMask));
}
constexpr StreamField streamWordField(uint16_t w) {
  return static_cast<StreamField>(w >> kStreamFieldShift);
}
constexpr int streamWordSub(uint16_t w) { return (w >> kStreamSubShift) & 3; }
constexpr uint16_t streamWordPayload(uint16_t w) { return w & kStreamPayloadMask; }
// 11-bit two's complement payload -> -1024 .. 1023.
constexpr int32_t signExtend11(uint16_t payload) {
  return static_cast<int32_t>((payload & kStreamPayloadMask) ^ 0x400u) - 0x400;
}

// CRC-16/CCITT-FALSE, one 16-bit word (MSB first) at a time. Start with kCrcInit.
constexpr uint16_t kCrcInit = 0xFFFF;
constexpr uint16_t kCrcPoly = 0x1021;
constexpr uint16_t crc16CcittFalseUpdate(uint16_t crc, uint16_t word) {
  uint32_t c = crc ^ word;
  for (int i = 0; i < 16; ++i) c = (c & 0x8000u) ? ((c << 1) ^ kCrcPoly) : (c << 1);
  return static_cast<uint16_t>(c);
}
uint16_t crc16CcittFalse(const uint16_t* words, std::size_t n);

// ---- Encoder -----------------------------------------------------------------------------------
struct EncodeReport {
  std::size_t list_words = 0;  // records + end + check
  std::array<uint32_t, kNumDirections> segments_written{};
  // Dropped by the encoder (frame capacity or more than 2048 in a direction); already added to
  // that direction's segment_overflow in the stream.
  std::array<uint32_t, kNumDirections> segments_dropped{};
};

// Encodes lists[d] (d = Direction) into at most `capacity_words` words, written to *out (replaced;
// no idle padding). Every segment of lists[d] must have direction d and coordinates < 2048
// (kInvalidArgument otherwise); theta_q13 may be any value (it is reduced to 11 bits). With
// kWithFeatures every list must have one BlobFeatures per segment, coordinates < 2048.
// capacity_words < listOverheadWords(format): kCapacityExceeded. `report` may be null.
Status encodeSegmentStream(const std::array<SegmentList, kNumDirections>& lists,
                           std::size_t capacity_words, std::vector<uint16_t>* out,
                           EncodeReport* report = nullptr,
                           SegmentRecordFormat format = SegmentRecordFormat::kBasic);

// Builds the width * height pixel words of frame N: gray and Kirsch bytes of frame_n (gray and the
// four kirsch planes, which must have one size, 1 .. 2048 per side), the segment fields carrying
// the list of frame N-1 (coordinates must lie inside this frame), padded with idle words.
// *words is resized to width * height (raster order, dense).
Status encodeFrame(const FrontEndFrame& frame_n,
                   const std::array<SegmentList, kNumDirections>& segments_of_previous_frame,
                   std::vector<uint64_t>* words, EncodeReport* report = nullptr,
                   SegmentRecordFormat format = SegmentRecordFormat::kBasic);

// ---- Decoder -----------------------------------------------------------------------------------
struct DecodeReport {
  std::size_t list_words = 0;  // from the first word to check word 1
  std::size_t idle_words = 0;  // idle words after the list
  SegmentRecordFormat format = SegmentRecordFormat::kBasic;  // as the stream said
};

// Parses n sub-stream words (the list and, optionally, the idle words after it; every word after
// the check words must be idle). width, height (1 .. 2048) bound the coordinates. Either form is
// accepted (the stream says which). On success *lists holds the segments, their features (an
// extended list; point theta 0) or none (a basic list) and the counters; on error *lists is cleared and the
// status is kCorruptStream with the word index and what was wrong. The order of the checks is:
// structure (headers, lengths), CRC, counts, coordinates, trailing idle words, so that a transport
// error reads as a CRC mismatch and a count or coordinate error with a good CRC points at the
// encoder or a wrong frame size. `words` may be null only when n == 0.
Status decodeSegmentStream(const uint16_t* words, std::size_t n, int width, int height,
                           std::array<SegmentList, kNumDirections>* lists,
                           DecodeReport* report = nullptr);

// The same over n pixel words, taking each one's bits 23..8.
Status decodeSegmentStreamFromPixels(const uint64_t* pixel_words, std::size_t n, int width,
                                     int height, std::array<SegmentList, kNumDirections>* lists,
                                     DecodeReport* report = nullptr);

struct DecodedFrame {
  Image<uint8_t> gray;
  std::array<Image<uint8_t>, kNumDirections> kirsch;  // the bytes of the word (response >> 4)
  std::array<SegmentList, kNumDirections> segments;   // the list of the previous frame (layout 0)
  DecodeReport stream;
  std::vector<uint16_t> segment_fields;  // scratch: the frame's sub-stream, reused frame to frame
  // false: `segments` is the previous frame's list (layout 0, in the segment fields); true: this
  // frame's own (layout 1, after the pixel words).
  bool list_of_this_frame = false;
};

// Unpacks a frame of pixel words. `words` is width x height with a stride in words (a VDMA frame
// buffer with padded lines); the sub-stream runs over the width * height pixels in raster order.
// Errors: kInvalidArgument (null data, size outside 1 .. 2048, stride < width), kCorruptStream
// (a nonzero reserved byte, or the segment stream as decodeSegmentStream). The buffers of *out are
// reused; on error its contents are unspecified but valid.
Status decodeFrame(ImageView<const uint64_t> words, DecodedFrame* out);
// Dense buffer of width * height words.
Status decodeFrame(const uint64_t* words, int width, int height, DecodedFrame* out);

// ---- List layout 1: the lists after the pixel words (docs/stream_format.md section 11) ---------
// The device writes each segment record to DDR as the segment closes, into the buffer of the same
// frame: after the STRIDE_BYTES * HEIGHT bytes of pixel words (whose segment fields are then all
// idle), one region per direction, LIST_DIRECTION_BYTES apart (register_map.h). Region d holds an
// extended list (format word, records, end record, check words) of direction d alone: its end
// record gives the other three directions zeros. Words are 16 bits little-endian, word k at byte
// 2 k of the region (four to a 64-bit beat, word 4 j in bits 15..0 of beat j). What follows the
// check words is not part of the list (earlier frames' words; the hardware does not clear it).
// The list of frame N is complete when frame N is published: no frame of delay, and the records
// a direction can carry are bounded by the region (SEGMENT_CAPACITY), not by an on-chip buffer.
enum class ListLayout : uint8_t {
  kInFields = 0,     // the segment fields of frame N+1 carry frame N's list (sections 1-10)
  kAfterPixels = 1,  // frame N's lists follow frame N's pixel words (section 11)
};
constexpr uint32_t kMaxListCapacity = 65535;  // records a direction region may be sized for
// Words of a direction list with n records (extended form).
constexpr std::size_t directionListWords(std::size_t records) {
  return static_cast<std::size_t>(kExtendedRecordWords) * records + kListOverheadWords + 1;
}
// Bytes of a direction region sized for `capacity` records: the largest list, rounded up to 8.
constexpr std::size_t directionRegionBytes(uint32_t capacity) {
  return (2 * directionListWords(capacity) + 7) / 8 * 8;
}

// The extended list of direction d alone (segments of `list` must have direction d), at most
// `capacity` records (1 .. kMaxListCapacity; the rest counted into segment_overflow as in
// section 6). *out is replaced.
Status encodeDirectionList(const SegmentList& list, int d, uint32_t capacity, std::vector<uint16_t>* out,
                           EncodeReport* report = nullptr);

// Parses the direction list at the start of `words` (n readable words; the list may be shorter,
// what follows it is ignored): every check of decodeSegmentStream, and records of direction d only,
// at most `capacity`, the other directions' end-record numbers 0. On error *list is cleared.
Status decodeDirectionList(const uint16_t* words, std::size_t n, int d, uint32_t capacity, int width,
                           int height, SegmentList* list, DecodeReport* report = nullptr);

// The pixel words of a layout 1 frame: gray and Kirsch bytes of frame_n, every segment field idle.
Status encodePixelWords(const FrontEndFrame& frame_n, std::vector<uint64_t>* words);

// A layout 1 frame: the pixel words as decodeFrame (every segment field must be idle), and the
// four direction regions at `lists` (region d at lists + d * region_words, region_words 16-bit
// words each) with `capacity` records at most. out->segments is then this frame's list
// (out->list_of_this_frame).
Status decodeFrameAfterPixels(ImageView<const uint64_t> words, const uint16_t* lists,
                              std::size_t region_words, uint32_t capacity, DecodedFrame* out);

}  // namespace fpga
}  // namespace ravven_tag
