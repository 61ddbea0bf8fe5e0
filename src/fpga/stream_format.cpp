// FPGA output format (thesis Table 7.1; docs/design.md "FPGA backend"): encoder and decoder of the
// pixel word and of the segment sub-stream. The specification is in
// include/ravven_tag/fpga/stream_format.h and docs/stream_format.md.
#include "ravven_tag/fpga/stream_format.h"

#include <algorithm>
#include <cstdio>
#include <string>

namespace ravven_tag {
namespace fpga {
namespace {

const char* fieldName(int f) {
  switch (f) {
    case 0: return "x0";
    case 1: return "y0";
    case 2: return "x1";
    case 3: return "y1";
    case 4: return "theta";
    case 5: return "count";
    case 6: return "overflow";
    default: return "control";
  }
}

const char* dirName(int d) {
  static constexpr const char* kNames[kNumDirections] = {"N", "NW", "W", "SW"};
  return (d >= 0 && d < kNumDirections) ? kNames[d] : "?";
}

// "0x1234 (f=2 x1, s=1 NW, payload 52)" or "0xFFFF (idle)".
std::string describeWord(uint16_t w) {
  char buf[96];
  if (w == kIdleWord) {
    std::snprintf(buf, sizeof(buf), "0xFFFF (idle)");
  } else {
    const int f = static_cast<int>(streamWordField(w));
    const int s = streamWordSub(w);
    if (f <= static_cast<int>(StreamField::kOverflow)) {
      std::snprintf(buf, sizeof(buf), "0x%04X (f=%d %s, s=%d %s, payload %u)", w, f, fieldName(f),
                    s, dirName(s), streamWordPayload(w));
    } else {
      std::snprintf(buf, sizeof(buf), "0x%04X (f=7, s=%d%s, payload %u)", w, s,
                    s == kCheckSubLo   ? " check 0"
                    : s == kCheckSubHi ? " check 1"
                    : s == kFormatSub  ? " format"
                                       : "",
                    streamWordPayload(w));
    }
  }
  return buf;
}

Status corrupt(std::size_t index, const std::string& what) {
  return Status::Error(StatusCode::kCorruptStream,
                       "segment stream word " + std::to_string(index) + ": " + what);
}

Status corruptList(const std::string& what) {
  return Status::Error(StatusCode::kCorruptStream, "segment stream: " + what);
}

uint32_t saturatingAdd(uint32_t a, uint32_t b) {
  const uint64_t s = static_cast<uint64_t>(a) + b;
  return s > kStreamCounterMax ? kStreamCounterMax : static_cast<uint32_t>(s);
}

// The one parser behind every decode entry point. WordAt(i) returns sub-stream word i < n; a
// template so that the pixel-word variant reads bits 23..8 in place without a copy. One member
// per part of the grammar (docs/stream_format.md section 3), in stream order; each advances `i`
// and the CRC over the words it takes.
template <typename WordAt>
class StreamParser {
 public:
  // only_dir >= 0: a direction list of layout 1 (records of that direction only, the other
  // end-record numbers 0, nothing checked after the check words); max_records per direction.
  StreamParser(const WordAt& word_at, std::size_t n, int width, int height,
               std::array<SegmentList, kNumDirections>* lists, int only_dir = -1,
               uint32_t max_records = kMaxStreamSegmentsPerDirection)
      : word_at_(word_at), n_(n), width_(width), height_(height), lists_(lists), only_dir_(only_dir),
        max_records_(max_records) {}

  Status run(DecodeReport* report) {
    for (SegmentList& l : *lists_) l.clear();
    if (width_ < 1 || height_ < 1 || width_ > kMaxImageWidth || height_ > kMaxImageHeight) {
      return Status::Error(StatusCode::kInvalidArgument,
                           "decodeSegmentStream: frame size " + std::to_string(width_) + "x" +
                               std::to_string(height_) + " outside 1..2048");
    }
    Status st = formatWord();
    if (!st.ok()) return st;
    st = records();
    if (!st.ok()) return st;
    st = endRecord();
    if (!st.ok()) return st;
    st = checkWords();
    if (!st.ok()) return st;
    st = semantics();
    if (!st.ok()) return st;
    const std::size_t list_words = i_;
    for (; only_dir_ < 0 && i_ < n_; ++i_) {
      const uint16_t w = word_at_(i_);
      if (w != kIdleWord) {
        return corrupt(i_, "word after the check words is not idle (0xFFFF): " + describeWord(w));
      }
    }
    for (int d = 0; d < kNumDirections; ++d) {
      (*lists_)[d].segment_overflow = numbers_[d][1];
      (*lists_)[d].dropped_pixels = numbers_[d][2];
    }
    if (report != nullptr) {
      report->list_words = list_words;
      report->idle_words = only_dir_ < 0 ? n_ - list_words : 0;
      report->format = format_;
    }
    return Status::Ok();
  }

 private:
  // Format word: present only in the extended form, and then first.
  Status formatWord() {
    if (n_ > 0 && streamWordField(word_at_(0)) == StreamField::kControl &&
        streamWordSub(word_at_(0)) == kFormatSub) {
      const uint16_t w = word_at_(0);
      if (streamWordPayload(w) != kFormatWithFeatures) {
        return corrupt(0, "unknown record format " + describeWord(w));
      }
      format_ = SegmentRecordFormat::kWithFeatures;
      crc_ = crc16CcittFalseUpdate(crc_, w);
      i_ = 1;
    }
    return Status::Ok();
  }

  // Segment records, until the first f = 5 word.
  Status records() {
    while (true) {
      if (i_ >= n_) {
        return corrupt(i_, "stream ended where a segment record or the end record was expected "
                           "(missing end record)");
      }
      const uint16_t first = word_at_(i_);
      const StreamField f = streamWordField(first);
      if (f == StreamField::kCount) return Status::Ok();
      if (f != StreamField::kX0) {
        std::string what = "expected f=0 (x0, start of a segment record) or f=5 (count, start of "
                           "the end record), got " + describeWord(first);
        if (f == StreamField::kControl) {
          what += " (missing end record)";
        } else if (f == StreamField::kOverflow) {
          what += " (the end record starts with f=5)";
        } else {
          what += " (wrong field order)";
        }
        return corrupt(i_, what);
      }
      const int d = streamWordSub(first);
      if (d < current_dir_) {
        return corrupt(i_, std::string("segment record of direction ") + dirName(d) +
                               " after direction " + dirName(current_dir_) +
                               " (directions out of order)");
      }
      if (only_dir_ >= 0 && d != only_dir_) {
        return corrupt(i_, std::string("segment record of direction ") + dirName(d) +
                               " in the list of direction " + dirName(only_dir_));
      }
      if (records_[d] >= max_records_) {
        return corrupt(i_, "more than " + std::to_string(max_records_) +
                               " segment records of direction " + dirName(d));
      }
      current_dir_ = d;
      LineSegment s;
      Status st = segmentRecord(d, &s);
      if (!st.ok()) return st;
      BlobFeatures features;
      if (format_ == SegmentRecordFormat::kWithFeatures) {
        st = featureWords(d, &features);
        if (!st.ok()) return st;
      }
      (*lists_)[d].segments.push_back(s);
      if (format_ == SegmentRecordFormat::kWithFeatures) (*lists_)[d].features.push_back(features);
      ++records_[d];
    }
  }

  // The five words of a segment record of direction d (f = 0..4).
  Status segmentRecord(int d, LineSegment* s) {
    uint16_t payload[kSegmentRecordWords];
    for (int k = 0; k < kSegmentRecordWords; ++k) {
      const std::size_t at = i_ + static_cast<std::size_t>(k);
      if (at >= n_) {
        return corrupt(at, "stream ended inside a segment record (missing end record)");
      }
      const uint16_t w = word_at_(at);
      if (static_cast<int>(streamWordField(w)) != k) {
        return corrupt(at, std::string("expected f=") + std::to_string(k) + " (" + fieldName(k) +
                               ") of a segment record, got " + describeWord(w) +
                               " (wrong field order)");
      }
      if (streamWordSub(w) != d) {
        return corrupt(at, std::string("direction changes inside a segment record: the record "
                                       "started with ") +
                               dirName(d) + ", got " + describeWord(w));
      }
      payload[k] = streamWordPayload(w);
      crc_ = crc16CcittFalseUpdate(crc_, w);
    }
    if (!have_coord_error_) {
      for (int k = 0; k < 4; ++k) {
        const int limit = (k % 2 == 0) ? width_ : height_;
        if (payload[k] >= limit) {
          have_coord_error_ = true;
          coord_error_ = "segment record at word " + std::to_string(i_) + " (direction " +
                         dirName(d) + "): " + fieldName(k) + " = " + std::to_string(payload[k]) +
                         " outside the frame " + std::to_string(width_) + "x" +
                         std::to_string(height_);
          break;
        }
      }
    }
    i_ += kSegmentRecordWords;
    s->x0 = payload[0];
    s->y0 = payload[1];
    s->x1 = payload[2];
    s->y1 = payload[3];
    s->theta_q13 = static_cast<int16_t>(theta11ToThetaQ13(signExtend11(payload[4])));
    s->direction = static_cast<Direction>(d);
    return Status::Ok();
  }

  // Extended form: eight (x, y) pairs, f = 0 / 1 as x0 / y0, then pixel_count lo, hi with f = 6.
  Status featureWords(int d, BlobFeatures* features) {
    uint16_t fp[kFeatureWords];
    for (int k = 0; k < kFeatureWords; ++k) {
      const std::size_t at = i_ + static_cast<std::size_t>(k);
      const int expected_f = k < 2 * kNumFeaturePoints ? k % 2
                                                       : static_cast<int>(StreamField::kOverflow);
      if (at >= n_) {
        return corrupt(at, "stream ended inside the features of a segment record (missing end "
                           "record)");
      }
      const uint16_t w = word_at_(at);
      if (static_cast<int>(streamWordField(w)) != expected_f || streamWordSub(w) != d) {
        return corrupt(at, "feature word " + std::to_string(k) + " of a segment record: "
                           "expected f=" + std::to_string(expected_f) + ", s=" +
                               std::to_string(d) + " (" + dirName(d) + "), got " +
                               describeWord(w) + " (wrong field order)");
      }
      fp[k] = streamWordPayload(w);
      crc_ = crc16CcittFalseUpdate(crc_, w);
    }
    for (int p = 0; p < kNumFeaturePoints; ++p) {
      FeaturePoint& q = features->*kFeaturePointOrder[p];
      q.x = fp[2 * p];
      q.y = fp[2 * p + 1];
      if (!have_coord_error_ && (q.x >= width_ || q.y >= height_)) {
        have_coord_error_ = true;
        coord_error_ = "segment record at word " + std::to_string(i_ - kSegmentRecordWords) +
                       " (direction " + dirName(d) + "): feature point " + std::to_string(p) +
                       " (" + std::to_string(q.x) + ", " + std::to_string(q.y) +
                       ") outside the frame " + std::to_string(width_) + "x" +
                       std::to_string(height_);
      }
    }
    features->pixel_count =
        fp[2 * kNumFeaturePoints] |
        (static_cast<uint32_t>(fp[2 * kNumFeaturePoints + 1]) << kStreamPayloadBits);
    i_ += kFeatureWords;
    return Status::Ok();
  }

  // End record: per direction two count words (f=5) and four overflow words (f=6).
  Status endRecord() {
    for (int d = 0; d < kNumDirections; ++d) {
      for (int k = 0; k < kEndWordsPerDirection; ++k) {
        const int expected_f = k < 2 ? static_cast<int>(StreamField::kCount)
                                     : static_cast<int>(StreamField::kOverflow);
        if (i_ >= n_) return corrupt(i_, "stream ended inside the end record");
        const uint16_t w = word_at_(i_);
        if (static_cast<int>(streamWordField(w)) != expected_f || streamWordSub(w) != d) {
          return corrupt(i_, "end record word " + std::to_string(d * kEndWordsPerDirection + k) +
                                 ": expected f=" + std::to_string(expected_f) + " (" +
                                 fieldName(expected_f) + "), s=" + std::to_string(d) + " (" +
                                 dirName(d) + "), got " + describeWord(w));
        }
        // Word k: value k / 2, low half for even k.
        const uint32_t part = streamWordPayload(w);
        numbers_[d][k / 2] |= (k % 2 == 0) ? part : (part << kStreamPayloadBits);
        crc_ = crc16CcittFalseUpdate(crc_, w);
        ++i_;
      }
    }
    return Status::Ok();
  }

  // The two check words (the CRC over everything before them).
  Status checkWords() {
    if (i_ >= n_) return corrupt(i_, "stream ended before check word 0");
    const uint16_t c0 = word_at_(i_);
    if (streamWordField(c0) != StreamField::kControl || streamWordSub(c0) != kCheckSubLo) {
      return corrupt(i_, "expected check word 0 (f=7, s=0), got " + describeWord(c0));
    }
    ++i_;
    if (i_ >= n_) return corrupt(i_, "stream ended before check word 1");
    const uint16_t c1 = word_at_(i_);
    if (streamWordField(c1) != StreamField::kControl || streamWordSub(c1) != kCheckSubHi ||
        (streamWordPayload(c1) & ~kCheckHiPayloadMask) != 0) {
      return corrupt(i_, "expected check word 1 (f=7, s=1, payload bits 10..5 zero), got " +
                             describeWord(c1));
    }
    ++i_;
    const uint16_t crc_rx = static_cast<uint16_t>(
        streamWordPayload(c0) | (static_cast<uint32_t>(streamWordPayload(c1)) << kStreamPayloadBits));
    if (crc_rx != crc_) {
      char buf[96];
      std::snprintf(buf, sizeof(buf),
                    "CRC mismatch: check words say 0x%04X, the %zu words give 0x%04X", crc_rx,
                    i_ - kCheckWords, crc_);
      return corruptList(buf);
    }
    return Status::Ok();
  }

  // Semantics, now that the words are known to be those that were sent: the counts, then the
  // first coordinate outside the frame (with a bad CRC it would only be a symptom).
  Status semantics() {
    for (int d = 0; d < kNumDirections; ++d) {
      const uint32_t count = numbers_[d][0];
      if (count > max_records_) {
        return corruptList(std::string("direction ") + dirName(d) + ": count " +
                           std::to_string(count) + " exceeds " + std::to_string(max_records_));
      }
      if (only_dir_ >= 0 && d != only_dir_ && (numbers_[d][1] != 0 || numbers_[d][2] != 0)) {
        return corruptList(std::string("direction ") + dirName(d) +
                           ": nonzero counters in the list of direction " + dirName(only_dir_));
      }
      if (count != records_[d]) {
        return corruptList(std::string("direction ") + dirName(d) +
                           ": count mismatch: end record says " + std::to_string(count) +
                           " segments, the stream carries " + std::to_string(records_[d]));
      }
    }
    if (have_coord_error_) return corruptList(coord_error_);
    return Status::Ok();
  }

  const WordAt& word_at_;
  const std::size_t n_;
  const int width_, height_;
  std::array<SegmentList, kNumDirections>* lists_;
  const int only_dir_;
  const uint32_t max_records_;
  uint16_t crc_ = kCrcInit;
  std::size_t i_ = 0;
  int current_dir_ = 0;
  SegmentRecordFormat format_ = SegmentRecordFormat::kBasic;
  std::array<uint32_t, kNumDirections> records_{};
  std::array<std::array<uint32_t, 3>, kNumDirections> numbers_{};  // count, overflow, dropped
  // The first semantic error (coordinate outside the frame), reported only once structure and
  // CRC are known good.
  bool have_coord_error_ = false;
  std::string coord_error_;
};

template <typename WordAt>
Status parseStream(const WordAt& word_at, std::size_t n, int width, int height,
                   std::array<SegmentList, kNumDirections>* lists, DecodeReport* report) {
  return StreamParser<WordAt>(word_at, n, width, height, lists).run(report);
}

// On error the parser may have filled part of the lists; leave them empty instead.
template <typename WordAt>
Status parseAndClearOnError(const WordAt& word_at, std::size_t n, int width, int height,
                            std::array<SegmentList, kNumDirections>* lists, DecodeReport* report) {
  Status st = parseStream(word_at, n, width, height, lists, report);
  if (!st.ok()) {
    for (SegmentList& l : *lists) l.clear();
  }
  return st;
}

}  // namespace

uint16_t crc16CcittFalse(const uint16_t* words, std::size_t n) {
  uint16_t crc = kCrcInit;
  for (std::size_t i = 0; i < n; ++i) crc = crc16CcittFalseUpdate(crc, words[i]);
  return crc;
}

namespace {

// encodeSegmentStream with at most max_per_direction records a direction.
Status encodeStream(const std::array<SegmentList, kNumDirections>& lists, std::size_t capacity_words,
                    std::vector<uint16_t>* out, EncodeReport* report, SegmentRecordFormat format,
                    uint32_t max_per_direction);

}  // namespace

Status encodeSegmentStream(const std::array<SegmentList, kNumDirections>& lists,
                           std::size_t capacity_words, std::vector<uint16_t>* out,
                           EncodeReport* report, SegmentRecordFormat format) {
  return encodeStream(lists, capacity_words, out, report, format, kMaxStreamSegmentsPerDirection);
}

namespace {

Status encodeStream(const std::array<SegmentList, kNumDirections>& lists, std::size_t capacity_words,
                    std::vector<uint16_t>* out, EncodeReport* report, SegmentRecordFormat format,
                    uint32_t max_per_direction) {
  if (out == nullptr) {
    return Status::Error(StatusCode::kInvalidArgument, "encodeSegmentStream: null output");
  }
  out->clear();
  const bool with_features = format == SegmentRecordFormat::kWithFeatures;
  if (format != SegmentRecordFormat::kBasic && !with_features) {
    return Status::Error(StatusCode::kInvalidArgument, "encodeSegmentStream: unknown format");
  }
  const std::size_t overhead = static_cast<std::size_t>(listOverheadWords(format));
  if (capacity_words < overhead) {
    return Status::Error(StatusCode::kCapacityExceeded,
                         "encodeSegmentStream: capacity of " + std::to_string(capacity_words) +
                             " words is below the " + std::to_string(overhead) +
                             " words of an empty list (end record + check)");
  }
  for (int d = 0; d < kNumDirections; ++d) {
    const std::vector<LineSegment>& segs = lists[d].segments;
    for (std::size_t j = 0; j < segs.size(); ++j) {
      const LineSegment& s = segs[j];
      if (static_cast<int>(s.direction) != d) {
        return Status::Error(StatusCode::kInvalidArgument,
                             std::string("encodeSegmentStream: segment ") + std::to_string(j) +
                                 " of the " + dirName(d) + " list has direction " +
                                 dirName(static_cast<int>(s.direction)));
      }
      if (s.x0 >= (1u << kCoordBits) || s.y0 >= (1u << kCoordBits) ||
          s.x1 >= (1u << kCoordBits) || s.y1 >= (1u << kCoordBits)) {
        return Status::Error(StatusCode::kInvalidArgument,
                             std::string("encodeSegmentStream: segment ") + std::to_string(j) +
                                 " of direction " + dirName(d) +
                                 " has a coordinate >= 2048 (11-bit stream)");
      }
    }
    if (with_features) {
      if (lists[d].features.size() != segs.size()) {
        return Status::Error(StatusCode::kInvalidArgument,
                             std::string("encodeSegmentStream: the ") + dirName(d) + " list has " +
                                 std::to_string(lists[d].features.size()) + " features for " +
                                 std::to_string(segs.size()) +
                                 " segments (the extended form needs one per segment)");
      }
      for (std::size_t j = 0; j < segs.size(); ++j) {
        for (const auto member : kFeaturePointOrder) {
          const FeaturePoint& q = lists[d].features[j].*member;
          if (q.x >= (1u << kCoordBits) || q.y >= (1u << kCoordBits)) {
            return Status::Error(StatusCode::kInvalidArgument,
                                 std::string("encodeSegmentStream: features of segment ") +
                                     std::to_string(j) + " of direction " + dirName(d) +
                                     " have a coordinate >= 2048 (11-bit stream)");
          }
        }
      }
    }
  }

  // Records kept, in stream order: the first `budget` of the (capped) lists. Dropping from the end
  // is what a BRAM reader does when it stops early, and keeps the earlier directions whole.
  const std::size_t record_words = static_cast<std::size_t>(recordWords(format));
  std::size_t budget = (capacity_words - overhead) / record_words;
  std::array<uint32_t, kNumDirections> written{};
  std::array<uint32_t, kNumDirections> dropped{};
  std::size_t total = 0;
  for (int d = 0; d < kNumDirections; ++d) {
    const std::size_t available = lists[d].segments.size();
    const std::size_t capped = std::min(available, static_cast<std::size_t>(max_per_direction));
    const std::size_t kept = std::min(capped, budget);
    budget -= kept;
    written[d] = static_cast<uint32_t>(kept);
    const std::size_t lost = available - kept;
    dropped[d] = lost > 0xFFFFFFFFu ? 0xFFFFFFFFu : static_cast<uint32_t>(lost);
    total += kept;
  }

  out->reserve(total * record_words + overhead);
  if (with_features) {
    out->push_back(makeStreamWord(StreamField::kControl, kFormatSub, kFormatWithFeatures));
  }
  for (int d = 0; d < kNumDirections; ++d) {
    for (uint32_t j = 0; j < written[d]; ++j) {
      const LineSegment& s = lists[d].segments[j];
      out->push_back(makeStreamWord(StreamField::kX0, d, s.x0));
      out->push_back(makeStreamWord(StreamField::kY0, d, s.y0));
      out->push_back(makeStreamWord(StreamField::kX1, d, s.x1));
      out->push_back(makeStreamWord(StreamField::kY1, d, s.y1));
      // Two's complement in 11 bits: masking the int keeps the low bits (makeStreamWord masks).
      out->push_back(makeStreamWord(StreamField::kTheta, d,
                                    static_cast<uint32_t>(thetaQ13ToTheta11(s.theta_q13))));
      if (!with_features) continue;
      const BlobFeatures& f = lists[d].features[j];
      for (const auto member : kFeaturePointOrder) {
        out->push_back(makeStreamWord(StreamField::kX0, d, (f.*member).x));
        out->push_back(makeStreamWord(StreamField::kY0, d, (f.*member).y));
      }
      const uint32_t pixels = std::min(f.pixel_count, kStreamCounterMax);
      out->push_back(makeStreamWord(StreamField::kOverflow, d, pixels));
      out->push_back(makeStreamWord(StreamField::kOverflow, d, pixels >> kStreamPayloadBits));
    }
  }
  for (int d = 0; d < kNumDirections; ++d) {
    const uint32_t values[3] = {written[d], saturatingAdd(lists[d].segment_overflow, dropped[d]),
                                std::min(lists[d].dropped_pixels, kStreamCounterMax)};
    for (int k = 0; k < kEndWordsPerDirection; ++k) {
      const StreamField f = k < 2 ? StreamField::kCount : StreamField::kOverflow;
      const uint32_t v = values[k / 2];
      out->push_back(makeStreamWord(f, d, (k % 2 == 0) ? v : (v >> kStreamPayloadBits)));
    }
  }
  const uint16_t crc = crc16CcittFalse(out->data(), out->size());
  out->push_back(makeStreamWord(StreamField::kControl, kCheckSubLo, crc));
  out->push_back(makeStreamWord(StreamField::kControl, kCheckSubHi, crc >> kStreamPayloadBits));

  if (report != nullptr) {
    report->list_words = out->size();
    report->segments_written = written;
    report->segments_dropped = dropped;
  }
  return Status::Ok();
}

}  // namespace

namespace {

// The frame's words, segment field i = stream[i] (idle past its end); sizes checked by the caller.
void packPixels(const FrontEndFrame& frame_n, const std::vector<uint16_t>& stream,
                std::vector<uint64_t>* words) {
  const int width = frame_n.gray.width();
  const int height = frame_n.gray.height();
  words->resize(static_cast<std::size_t>(width) * static_cast<std::size_t>(height));
  uint64_t* w = words->data();
  std::size_t i = 0;
  for (int y = 0; y < height; ++y) {
    const uint8_t* g = &frame_n.gray.at(0, y);
    const uint16_t* k0 = &frame_n.kirsch[0].at(0, y);
    const uint16_t* k1 = &frame_n.kirsch[1].at(0, y);
    const uint16_t* k2 = &frame_n.kirsch[2].at(0, y);
    const uint16_t* k3 = &frame_n.kirsch[3].at(0, y);
    for (int x = 0; x < width; ++x, ++i) {
      const uint16_t seg = i < stream.size() ? stream[i] : kIdleWord;
      w[i] = packPixelWord(g[x], kirschByte(k0[x]), kirschByte(k1[x]), kirschByte(k2[x]),
                           kirschByte(k3[x]), seg);
    }
  }
}

}  // namespace

Status encodeFrame(const FrontEndFrame& frame_n,
                   const std::array<SegmentList, kNumDirections>& segments_of_previous_frame,
                   std::vector<uint64_t>* words, EncodeReport* report,
                   SegmentRecordFormat format) {
  if (words == nullptr) {
    return Status::Error(StatusCode::kInvalidArgument, "encodeFrame: null output");
  }
  const int width = frame_n.gray.width();
  const int height = frame_n.gray.height();
  if (width < 1 || height < 1) {
    return Status::Error(StatusCode::kInvalidArgument, "encodeFrame: empty gray image");
  }
  if (width > kMaxImageWidth || height > kMaxImageHeight) {
    return Status::Error(StatusCode::kImageTooLarge,
                         "encodeFrame: " + std::to_string(width) + "x" + std::to_string(height) +
                             " exceeds 2048x2048 (11-bit stream coordinates)");
  }
  for (int d = 0; d < kNumDirections; ++d) {
    if (frame_n.kirsch[d].width() != width || frame_n.kirsch[d].height() != height) {
      return Status::Error(StatusCode::kInvalidArgument,
                           std::string("encodeFrame: Kirsch ") + dirName(d) + " plane is " +
                               std::to_string(frame_n.kirsch[d].width()) + "x" +
                               std::to_string(frame_n.kirsch[d].height()) + ", gray is " +
                               std::to_string(width) + "x" + std::to_string(height));
    }
    // The list must decode against this frame's size (the camera does not change size between
    // two frames), so reject here what decodeFrame would call corrupt.
    for (const LineSegment& s : segments_of_previous_frame[d].segments) {
      if (s.x0 >= width || s.x1 >= width || s.y0 >= height || s.y1 >= height) {
        return Status::Error(StatusCode::kInvalidArgument,
                             std::string("encodeFrame: a segment of direction ") + dirName(d) +
                                 " lies outside the " + std::to_string(width) + "x" +
                                 std::to_string(height) + " frame");
      }
    }
    if (format != SegmentRecordFormat::kWithFeatures) continue;
    for (const BlobFeatures& f : segments_of_previous_frame[d].features) {
      for (const auto member : kFeaturePointOrder) {
        if ((f.*member).x >= width || (f.*member).y >= height) {
          return Status::Error(StatusCode::kInvalidArgument,
                               std::string("encodeFrame: a feature point of direction ") +
                                   dirName(d) + " lies outside the " + std::to_string(width) +
                                   "x" + std::to_string(height) + " frame");
        }
      }
    }
  }
  const std::size_t n = static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
  std::vector<uint16_t> stream;
  Status st = encodeSegmentStream(segments_of_previous_frame, n, &stream, report, format);
  if (!st.ok()) return st;

  packPixels(frame_n, stream, words);
  return Status::Ok();
}

Status decodeSegmentStream(const uint16_t* words, std::size_t n, int width, int height,
                           std::array<SegmentList, kNumDirections>* lists, DecodeReport* report) {
  if (lists == nullptr) {
    return Status::Error(StatusCode::kInvalidArgument, "decodeSegmentStream: null output");
  }
  if (words == nullptr && n != 0) {
    for (SegmentList& l : *lists) l.clear();
    return Status::Error(StatusCode::kInvalidArgument, "decodeSegmentStream: null words");
  }
  return parseAndClearOnError([words](std::size_t i) { return words[i]; }, n, width, height,
                              lists, report);
}

Status decodeSegmentStreamFromPixels(const uint64_t* pixel_words, std::size_t n, int width,
                                     int height, std::array<SegmentList, kNumDirections>* lists,
                                     DecodeReport* report) {
  if (lists == nullptr) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "decodeSegmentStreamFromPixels: null output");
  }
  if (pixel_words == nullptr && n != 0) {
    for (SegmentList& l : *lists) l.clear();
    return Status::Error(StatusCode::kInvalidArgument, "decodeSegmentStreamFromPixels: null words");
  }
  return parseAndClearOnError(
      [pixel_words](std::size_t i) { return pixelWordSegmentField(pixel_words[i]); }, n, width,
      height, lists, report);
}

namespace {

// The gray and Kirsch bytes of a frame of pixel words, and its segment fields into
// out->segment_fields.
Status unpackPixels(ImageView<const uint64_t> words, DecodedFrame* out) {
  const int width = words.width;
  const int height = words.height;
  if (words.data == nullptr || width < 1 || height < 1 || width > kMaxImageWidth ||
      height > kMaxImageHeight || words.stride < width) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "decodeFrame: need non-null words, 1..2048 per side and stride >= width "
                         "(got " + std::to_string(width) + "x" + std::to_string(height) +
                             ", stride " + std::to_string(words.stride) + ")");
  }
  out->gray.resize(width, height);
  for (Image<uint8_t>& k : out->kirsch) k.resize(width, height);
  const std::size_t n = static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
  out->segment_fields.resize(n);
  std::size_t i = 0;
  for (int y = 0; y < height; ++y) {
    const uint64_t* row = words.row(y);
    uint8_t* g = &out->gray.at(0, y);
    uint8_t* k0 = &out->kirsch[0].at(0, y);
    uint8_t* k1 = &out->kirsch[1].at(0, y);
    uint8_t* k2 = &out->kirsch[2].at(0, y);
    uint8_t* k3 = &out->kirsch[3].at(0, y);
    for (int x = 0; x < width; ++x, ++i) {
      const uint64_t w = row[x];
      if ((w & kPixelReservedMask) != 0) {
        char buf[128];
        std::snprintf(buf, sizeof(buf),
                      "decodeFrame: pixel (%d, %d) has reserved byte 0x%02X (must be 0)", x, y,
                      static_cast<unsigned>(w & kPixelReservedMask));
        return Status::Error(StatusCode::kCorruptStream, buf);
      }
      g[x] = static_cast<uint8_t>(w >> kPixelGrayShift);
      k0[x] = static_cast<uint8_t>(w >> pixelKirschShift(0));
      k1[x] = static_cast<uint8_t>(w >> pixelKirschShift(1));
      k2[x] = static_cast<uint8_t>(w >> pixelKirschShift(2));
      k3[x] = static_cast<uint8_t>(w >> pixelKirschShift(3));
      out->segment_fields[i] = pixelWordSegmentField(w);
    }
  }
  return Status::Ok();
}

}  // namespace

Status decodeFrame(ImageView<const uint64_t> words, DecodedFrame* out) {
  if (out == nullptr) {
    return Status::Error(StatusCode::kInvalidArgument, "decodeFrame: null output");
  }
  out->list_of_this_frame = false;
  const Status st = unpackPixels(words, out);
  if (!st.ok()) return st;
  return decodeSegmentStream(out->segment_fields.data(), out->segment_fields.size(), words.width,
                             words.height, &out->segments, &out->stream);
}

Status decodeFrame(const uint64_t* words, int width, int height, DecodedFrame* out) {
  return decodeFrame(ImageView<const uint64_t>(words, width, height, width), out);
}

// ---- List layout 1 -------------------------------------------------------------------------------

Status encodeDirectionList(const SegmentList& list, int d, uint32_t capacity, std::vector<uint16_t>* out,
                           EncodeReport* report) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "encodeDirectionList: null output");
  out->clear();
  if (d < 0 || d >= kNumDirections || capacity < 1 || capacity > kMaxListCapacity) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "encodeDirectionList: direction " + std::to_string(d) + ", capacity " +
                             std::to_string(capacity) + " (0..3, 1.." + std::to_string(kMaxListCapacity) + ")");
  }
  std::array<SegmentList, kNumDirections> lists;
  lists[d] = list;
  return encodeStream(lists, directionListWords(capacity), out, report,
                      SegmentRecordFormat::kWithFeatures, capacity);
}

Status decodeDirectionList(const uint16_t* words, std::size_t n, int d, uint32_t capacity, int width,
                           int height, SegmentList* list, DecodeReport* report) {
  if (list == nullptr) return Status::Error(StatusCode::kInvalidArgument, "decodeDirectionList: null output");
  list->clear();
  if ((words == nullptr && n != 0) || d < 0 || d >= kNumDirections || capacity < 1 ||
      capacity > kMaxListCapacity) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "decodeDirectionList: null words, direction " + std::to_string(d) +
                             " or capacity " + std::to_string(capacity) + " out of range");
  }
  std::array<SegmentList, kNumDirections> lists;
  const auto at = [words](std::size_t i) { return words[i]; };
  Status st = StreamParser<decltype(at)>(at, n, width, height, &lists, d, capacity).run(report);
  if (!st.ok()) {
    return Status::Error(st.code, std::string("list of direction ") + dirName(d) + ": " + st.message);
  }
  *list = std::move(lists[d]);
  return Status::Ok();
}

Status encodePixelWords(const FrontEndFrame& frame_n, std::vector<uint64_t>* words) {
  if (words == nullptr) return Status::Error(StatusCode::kInvalidArgument, "encodePixelWords: null output");
  const int width = frame_n.gray.width();
  const int height = frame_n.gray.height();
  if (width < 1 || height < 1 || width > kMaxImageWidth || height > kMaxImageHeight) {
    return Status::Error(StatusCode::kInvalidArgument, "encodePixelWords: gray image of " +
                                                           std::to_string(width) + "x" +
                                                           std::to_string(height) + " (1..2048 a side)");
  }
  for (int d = 0; d < kNumDirections; ++d) {
    if (frame_n.kirsch[d].width() != width || frame_n.kirsch[d].height() != height) {
      return Status::Error(StatusCode::kInvalidArgument,
                           std::string("encodePixelWords: Kirsch ") + dirName(d) + " plane size differs from gray");
    }
  }
  packPixels(frame_n, std::vector<uint16_t>(), words);
  return Status::Ok();
}

Status decodeFrameAfterPixels(ImageView<const uint64_t> words, const uint16_t* lists,
                              std::size_t region_words, uint32_t capacity, DecodedFrame* out) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "decodeFrameAfterPixels: null output");
  out->list_of_this_frame = true;
  for (SegmentList& l : out->segments) l.clear();
  if (lists == nullptr || region_words < directionListWords(0)) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "decodeFrameAfterPixels: no list regions, or regions below an empty list");
  }
  Status st = unpackPixels(words, out);
  if (!st.ok()) return st;
  for (std::size_t i = 0; i < out->segment_fields.size(); ++i) {
    if (out->segment_fields[i] != kIdleWord) {
      char buf[160];
      std::snprintf(buf, sizeof(buf),
                    "decodeFrame: pixel (%zu, %zu) has segment field 0x%04X: the lists follow the "
                    "pixel words (layout 1), every field must be idle",
                    i % static_cast<std::size_t>(words.width), i / static_cast<std::size_t>(words.width),
                    out->segment_fields[i]);
      return Status::Error(StatusCode::kCorruptStream, buf);
    }
  }
  DecodeReport total;
  total.format = SegmentRecordFormat::kWithFeatures;
  for (int d = 0; d < kNumDirections; ++d) {
    DecodeReport r;
    st = decodeDirectionList(lists + static_cast<std::size_t>(d) * region_words, region_words, d,
                             capacity, words.width, words.height, &out->segments[d], &r);
    if (!st.ok()) {
      for (SegmentList& l : out->segments) l.clear();
      return st;
    }
    total.list_words += r.list_words;
    if (r.format != SegmentRecordFormat::kWithFeatures) total.format = r.format;
  }
  out->stream = total;
  return Status::Ok();
}

}  // namespace fpga
}  // namespace ravven_tag
