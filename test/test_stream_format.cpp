// Tests of the FPGA output format (thesis Table 7.1; docs/design.md "FPGA backend"): the pixel word,
// the segment sub-stream (round trips, every single-bit error, truncation, swaps, garbage,
// capacity) and whole frames. Every input is built here; no other stage is run.
#include "ravven_tag/fpga/stream_format.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <ostream>
#include <random>
#include <string>
#include <vector>

namespace ravven_tag {
// Readable failures for vectors of segments.
void PrintTo(const LineSegment& s, std::ostream* os) {
  *os << "{(" << s.x0 << "," << s.y0 << ")-(" << s.x1 << "," << s.y1 << ") th=" << s.theta_q13
      << " d=" << static_cast<int>(s.direction) << "}";
}
}  // namespace ravven_tag

namespace ravven_tag {
namespace fpga {
namespace {

using Lists = std::array<SegmentList, kNumDirections>;

#ifdef RAVVEN_SANITIZED
constexpr int kScale = 1;  // sanitizer builds run ~10x slower: fewer random samples
#else
constexpr int kScale = 4;
#endif

LineSegment randomSegment(std::mt19937_64& rng, int width, int height, int d) {
  std::uniform_int_distribution<int> ux(0, width - 1), uy(0, height - 1);
  std::uniform_int_distribution<int> ut(-kQ13Pi, kQ13Pi);
  LineSegment s;
  s.x0 = static_cast<uint16_t>(ux(rng));
  s.y0 = static_cast<uint16_t>(uy(rng));
  s.x1 = static_cast<uint16_t>(ux(rng));
  s.y1 = static_cast<uint16_t>(uy(rng));
  s.theta_q13 = static_cast<int16_t>(ut(rng));
  s.direction = static_cast<Direction>(d);
  return s;
}

Lists randomLists(std::mt19937_64& rng, int width, int height,
                  const std::array<int, kNumDirections>& counts) {
  Lists lists;
  for (int d = 0; d < kNumDirections; ++d) {
    for (int j = 0; j < counts[d]; ++j) {
      lists[d].segments.push_back(randomSegment(rng, width, height, d));
      lists[d].features.push_back(BlobFeatures());  // not carried: must come back empty
    }
  }
  return lists;
}

int32_t quantizedTheta(int32_t theta_q13) {
  return theta11ToThetaQ13(thetaQ13ToTheta11(theta_q13));
}

// What decode(encode(in)) must give, from the encoder's report of what it wrote and dropped.
Lists expectedDecode(const Lists& in, const EncodeReport& rep) {
  Lists out;
  for (int d = 0; d < kNumDirections; ++d) {
    for (uint32_t j = 0; j < rep.segments_written[d]; ++j) {
      LineSegment s = in[d].segments[j];
      s.theta_q13 = static_cast<int16_t>(quantizedTheta(s.theta_q13));
      out[d].segments.push_back(s);
    }
    const uint64_t ovf = static_cast<uint64_t>(in[d].segment_overflow) + rep.segments_dropped[d];
    out[d].segment_overflow = static_cast<uint32_t>(std::min<uint64_t>(ovf, kStreamCounterMax));
    out[d].dropped_pixels = std::min(in[d].dropped_pixels, kStreamCounterMax);
  }
  return out;
}

void expectListsEqual(const Lists& expected, const Lists& got) {
  for (int d = 0; d < kNumDirections; ++d) {
    SCOPED_TRACE("direction " + std::to_string(d));
    EXPECT_EQ(expected[d].segments, got[d].segments);
    EXPECT_TRUE(got[d].features.empty());
    EXPECT_EQ(expected[d].segment_overflow, got[d].segment_overflow);
    EXPECT_EQ(expected[d].dropped_pixels, got[d].dropped_pixels);
  }
}

// Replaces the two check words with the CRC of the words before them (for hand-made streams).
void recomputeCrc(std::vector<uint16_t>* list) {
  ASSERT_GE(list->size(), 2u);
  const uint16_t crc = crc16CcittFalse(list->data(), list->size() - 2);
  (*list)[list->size() - 2] = makeStreamWord(StreamField::kControl, kCheckSubLo, crc);
  (*list)[list->size() - 1] = makeStreamWord(StreamField::kControl, kCheckSubHi, crc >> 11);
}

Status decodeWords(const std::vector<uint16_t>& w, int width, int height, Lists* lists) {
  return decodeSegmentStream(w.data(), w.size(), width, height, lists);
}

void expectCorrupt(const std::vector<uint16_t>& w, int width, int height, const std::string& ctx) {
  Lists lists;
  const Status st = decodeWords(w, width, height, &lists);
  EXPECT_EQ(st.code, StatusCode::kCorruptStream) << ctx << ": " << st.toString();
  for (const SegmentList& l : lists) EXPECT_TRUE(l.segments.empty()) << ctx;
}

void expectCorruptWith(const std::vector<uint16_t>& w, int width, int height,
                       const std::string& needle) {
  Lists lists;
  const Status st = decodeWords(w, width, height, &lists);
  EXPECT_EQ(st.code, StatusCode::kCorruptStream) << st.toString();
  EXPECT_NE(st.message.find(needle), std::string::npos)
      << "message \"" << st.message << "\" lacks \"" << needle << "\"";
}

// ---- Pixel word --------------------------------------------------------------------------------

static_assert(packPixelWord(0xAB, 0, 0, 0, 0, 0) == 0xAB00000000000000ull, "gray in byte 7");
static_assert(packPixelWord(0, 0xCD, 0, 0, 0, 0) == 0x00CD000000000000ull, "N in byte 6");
static_assert(packPixelWord(0, 0, 0xCD, 0, 0, 0) == 0x0000CD0000000000ull, "NW in byte 5");
static_assert(packPixelWord(0, 0, 0, 0xCD, 0, 0) == 0x000000CD00000000ull, "W in byte 4");
static_assert(packPixelWord(0, 0, 0, 0, 0xCD, 0) == 0x00000000CD000000ull, "SW in byte 3");
static_assert(packPixelWord(0, 0, 0, 0, 0, 0xBEEF) == 0x0000000000BEEF00ull, "segment bytes 2..1");
static_assert(unpackPixelWord(0x0102030405060708ull).reserved == 0x08, "reserved kept");
static_assert(kirschByte(kKirschMax) == 239 && kirschByte(0xFFFF) == 255 && kirschByte(15) == 0,
              "Kirsch byte");
static_assert(kListOverheadWords == 26 && kMaxListWords == 40986, "list sizes");
static_assert(makeStreamWord(StreamField::kControl, kIdleSub, 0x7FF) == kIdleWord, "idle");

TEST(PixelWord, FieldExtremes) {
  EXPECT_EQ(packPixelWord(255, 255, 255, 255, 255, 0xFFFF), 0xFFFFFFFFFFFFFF00ull);
  EXPECT_EQ(packPixelWord(0, 0, 0, 0, 0, 0), 0u);
  const PixelWordFields all = unpackPixelWord(~0ull);
  EXPECT_EQ(all.gray, 255);
  for (int d = 0; d < kNumDirections; ++d) EXPECT_EQ(all.kirsch[d], 255);
  EXPECT_EQ(all.segment, 0xFFFF);
  EXPECT_EQ(all.reserved, 0xFF);
  // One field at its maximum, the rest zero: exactly its bits are set.
  PixelWordFields f;
  f.gray = 255;
  EXPECT_EQ(packPixelWord(f), 0xFF00000000000000ull);
  for (int d = 0; d < kNumDirections; ++d) {
    PixelWordFields k;
    k.kirsch[d] = 255;
    EXPECT_EQ(packPixelWord(k), 0xFFull << (48 - 8 * d));
    EXPECT_EQ(unpackPixelWord(packPixelWord(k)), k);
  }
  PixelWordFields s;
  s.segment = 0xFFFF;
  EXPECT_EQ(packPixelWord(s), 0xFFFF00ull);
  EXPECT_EQ(pixelWordSegmentField(0x123456789ABCDEF0ull), 0xBCDE);
}

TEST(PixelWord, PackUnpackIdentityRandom) {
  std::mt19937_64 rng(1);
  for (int i = 0; i < 200000; ++i) {
    const uint64_t w = rng();
    ASSERT_EQ(packPixelWord(unpackPixelWord(w)), w);
    PixelWordFields f;
    f.gray = static_cast<uint8_t>(rng());
    for (int d = 0; d < kNumDirections; ++d) f.kirsch[d] = static_cast<uint8_t>(rng());
    f.segment = static_cast<uint16_t>(rng());
    f.reserved = static_cast<uint8_t>(rng());
    ASSERT_EQ(unpackPixelWord(packPixelWord(f)), f);
    const uint64_t wire = packPixelWord(f.gray, f.kirsch[0], f.kirsch[1], f.kirsch[2], f.kirsch[3],
                                        f.segment);
    ASSERT_EQ(wire & 0xFF, 0u);
    ASSERT_EQ(wire | f.reserved, packPixelWord(f));
  }
}

// ---- Stream words, CRC, theta -----------------------------------------------------------------

TEST(StreamWord, HeaderHelpers) {
  for (int f = 0; f < 8; ++f) {
    for (int s = 0; s < 4; ++s) {
      for (uint32_t p : {0u, 1u, 0x400u, 0x7FFu}) {
        const uint16_t w = makeStreamWord(static_cast<StreamField>(f), s, p);
        EXPECT_EQ(static_cast<int>(streamWordField(w)), f);
        EXPECT_EQ(streamWordSub(w), s);
        EXPECT_EQ(streamWordPayload(w), p);
        EXPECT_EQ(static_cast<uint32_t>(w),
                  (static_cast<uint32_t>(f) << 13) | (static_cast<uint32_t>(s) << 11) | p);
      }
    }
  }
  EXPECT_EQ(signExtend11(0x7FF), -1);
  EXPECT_EQ(signExtend11(0x400), -1024);
  EXPECT_EQ(signExtend11(0x3FF), 1023);
  EXPECT_EQ(signExtend11(0), 0);
}

// Byte-wise CRC-16/CCITT-FALSE, the textbook form, as the reference.
uint16_t crcBytes(const std::vector<uint8_t>& bytes) {
  uint16_t crc = 0xFFFF;
  for (uint8_t b : bytes) {
    crc ^= static_cast<uint16_t>(b) << 8;
    for (int i = 0; i < 8; ++i) crc = (crc & 0x8000) ? (crc << 1) ^ 0x1021 : (crc << 1);
  }
  return crc;
}

TEST(StreamWord, CrcIsCcittFalseHighByteFirst) {
  const std::string check = "123456789";
  EXPECT_EQ(crcBytes(std::vector<uint8_t>(check.begin(), check.end())), 0x29B1);
  std::mt19937_64 rng(2);
  for (int t = 0; t < 200; ++t) {
    std::vector<uint16_t> words(rng() % 100);
    std::vector<uint8_t> bytes;
    for (uint16_t& w : words) {
      w = static_cast<uint16_t>(rng());
      bytes.push_back(static_cast<uint8_t>(w >> 8));
      bytes.push_back(static_cast<uint8_t>(w));
    }
    ASSERT_EQ(crc16CcittFalse(words.data(), words.size()), crcBytes(bytes));
  }
  EXPECT_EQ(crc16CcittFalse(nullptr, 0), 0xFFFF);
}

TEST(Theta11, ExhaustiveRoundTripWithinHalfACode) {
  // Half a code is pi/2048 rad = kQ13Pi / 2048 Q13 units; the bin centre is rounded back to Q13,
  // which adds at most half an LSB.
  const double tolerance_q13 = kQ13Pi / 2048.0 + 0.5;
  double worst = 0.0;
  for (int32_t t = -kQ13Pi; t <= kQ13Pi; ++t) {
    const int32_t code = thetaQ13ToTheta11(t);
    ASSERT_GE(code, -1024) << t;
    ASSERT_LE(code, 1023) << t;
    int32_t err = theta11ToThetaQ13(code) - t;
    // +pi and -pi are one direction: +pi comes back as -pi.
    if (err > kQ13Pi) err -= 2 * kQ13Pi;
    if (err < -kQ13Pi) err += 2 * kQ13Pi;
    worst = std::max(worst, std::abs(static_cast<double>(err)));
    ASSERT_LE(std::abs(err), tolerance_q13) << "theta_q13 " << t << " code " << code;
    // The stream's sign extension gives the code back from its 11 payload bits.
    ASSERT_EQ(signExtend11(static_cast<uint16_t>(code & 0x7FF)), code);
  }
  EXPECT_LE(worst / kQ13One, 3.14159265358979323846 / 2048 + 0.5 / kQ13One);
  EXPECT_EQ(thetaQ13ToTheta11(kQ13Pi), -1024);
  EXPECT_EQ(thetaQ13ToTheta11(-kQ13Pi), -1024);
  EXPECT_EQ(thetaQ13ToTheta11(0), 0);
}

// ---- Segment stream round trips ---------------------------------------------------------------

void roundTrip(const Lists& in, int width, int height, std::size_t capacity,
               const std::string& ctx) {
  SCOPED_TRACE(ctx);
  std::vector<uint16_t> words;
  EncodeReport rep;
  Status st = encodeSegmentStream(in, capacity, &words, &rep);
  ASSERT_TRUE(st.ok()) << st.toString();
  ASSERT_LE(words.size(), capacity);
  ASSERT_EQ(words.size(), rep.list_words);
  Lists got;
  DecodeReport drep;
  st = decodeSegmentStream(words.data(), words.size(), width, height, &got, &drep);
  ASSERT_TRUE(st.ok()) << st.toString();
  EXPECT_EQ(drep.list_words, words.size());
  EXPECT_EQ(drep.idle_words, 0u);
  expectListsEqual(expectedDecode(in, rep), got);
  // The same list followed by idle words, as in a frame.
  words.resize(words.size() + 37, kIdleWord);
  st = decodeSegmentStream(words.data(), words.size(), width, height, &got, &drep);
  ASSERT_TRUE(st.ok()) << st.toString();
  EXPECT_EQ(drep.idle_words, 37u);
  expectListsEqual(expectedDecode(in, rep), got);
}

TEST(SegmentStream, EmptyList) {
  Lists in;
  std::vector<uint16_t> words;
  ASSERT_TRUE(encodeSegmentStream(in, 1000, &words).ok());
  EXPECT_EQ(words.size(), 26u);
  roundTrip(in, 8, 8, 1000, "empty");
  roundTrip(in, 1, 1, 26, "empty, exact capacity");
}

TEST(SegmentStream, OneSegmentExactWords) {
  Lists in;
  LineSegment s;
  s.x0 = 1;
  s.y0 = 2;
  s.x1 = 2047;
  s.y1 = 2046;
  s.theta_q13 = -kQ13HalfPi;
  s.direction = Direction::kW;
  in[2].segments.push_back(s);
  in[2].segment_overflow = 5;
  in[1].dropped_pixels = 4096;
  std::vector<uint16_t> w;
  ASSERT_TRUE(encodeSegmentStream(in, 31, &w).ok());
  ASSERT_EQ(w.size(), 31u);
  const int d = 2;
  EXPECT_EQ(w[0], (0 << 13) | (d << 11) | 1);
  EXPECT_EQ(w[1], (1 << 13) | (d << 11) | 2);
  EXPECT_EQ(w[2], (2 << 13) | (d << 11) | 2047);
  EXPECT_EQ(w[3], (3 << 13) | (d << 11) | 2046);
  EXPECT_EQ(w[4], (4 << 13) | (d << 11) | ((-512) & 0x7FF));  // -pi/2 = -512 codes
  // End record of NW: count 0, overflow 0, dropped_pixels 4096 = 0 + 2 << 11.
  const int e = 5 + 6 * 1;
  EXPECT_EQ(w[e + 0], (5 << 13) | (1 << 11));
  EXPECT_EQ(w[e + 1], (5 << 13) | (1 << 11));
  EXPECT_EQ(w[e + 4], (6 << 13) | (1 << 11) | 0);
  EXPECT_EQ(w[e + 5], (6 << 13) | (1 << 11) | 2);
  // End record of W: count 1, overflow 5.
  EXPECT_EQ(w[5 + 12 + 0], (5 << 13) | (2 << 11) | 1);
  EXPECT_EQ(w[5 + 12 + 2], (6 << 13) | (2 << 11) | 5);
  const uint16_t crc = crc16CcittFalse(w.data(), 29);
  EXPECT_EQ(w[29], (7 << 13) | (0 << 11) | (crc & 0x7FF));
  EXPECT_EQ(w[30], (7 << 13) | (1 << 11) | (crc >> 11));
  // The whole example of docs/stream_format.md section 9, word for word (a golden vector for RTL).
  const std::vector<uint16_t> golden = {
      0x1001, 0x3002, 0x57FF, 0x77FE, 0x9600, 0xA000, 0xA000, 0xC000, 0xC000, 0xC000, 0xC000,
      0xA800, 0xA800, 0xC800, 0xC800, 0xC800, 0xC802, 0xB001, 0xB000, 0xD005, 0xD000, 0xD000,
      0xD000, 0xB800, 0xB800, 0xD800, 0xD800, 0xD800, 0xD800, 0xE671, 0xE802};
  EXPECT_EQ(w, golden);
  roundTrip(in, 2048, 2048, 31, "one segment");
}

TEST(SegmentStream, FullDirections) {
  std::mt19937_64 rng(3);
  for (int d = 0; d < kNumDirections; ++d) {
    std::array<int, kNumDirections> counts{};
    counts[d] = 2048;
    roundTrip(randomLists(rng, 2048, 2048, counts), 2048, 2048, 1 << 20,
              "2048 in direction " + std::to_string(d));
  }
  const Lists all = randomLists(rng, 2048, 2048, {2048, 2048, 2048, 2048});
  roundTrip(all, 2048, 2048, kMaxListWords, "2048 in every direction, exact capacity");
  std::vector<uint16_t> w;
  ASSERT_TRUE(encodeSegmentStream(all, kMaxListWords, &w).ok());
  EXPECT_EQ(w.size(), kMaxListWords);
}

TEST(SegmentStream, RandomListsAndCounters) {
  std::mt19937_64 rng(4);
  std::uniform_int_distribution<int> side(1, 2047);
  for (int t = 0; t < 100 * kScale; ++t) {
    const int width = side(rng), height = side(rng);
    std::array<int, kNumDirections> counts{};
    for (int& c : counts) {
      const int kind = static_cast<int>(rng() % 4);
      c = kind == 0 ? 0 : kind == 1 ? static_cast<int>(rng() % 3) : static_cast<int>(rng() % 600);
    }
    if (t % 25 == 0) counts[rng() % 4] = 2048;
    Lists in = randomLists(rng, width, height, counts);
    for (SegmentList& l : in) {
      // Small, boundary and huge (saturating) counters.
      const uint32_t picks[] = {0u, 1u, 2047u, 2048u, kStreamCounterMax, kStreamCounterMax + 1,
                                0xFFFFFFFFu, static_cast<uint32_t>(rng())};
      l.segment_overflow = picks[rng() % 8];
      l.dropped_pixels = picks[rng() % 8];
    }
    roundTrip(in, width, height, 1 << 20,
              "trial " + std::to_string(t) + " " + std::to_string(width) + "x" +
                  std::to_string(height));
  }
}

TEST(SegmentStream, ThetaFullRangeAtElevenBits) {
  // Every theta code boundary region: sweep the Q13 range in one list.
  Lists in;
  for (int32_t t = -kQ13Pi; t <= kQ13Pi; t += 7) {
    LineSegment s;
    s.theta_q13 = static_cast<int16_t>(t);
    s.direction = static_cast<Direction>((t + kQ13Pi) * 4 / (2 * kQ13Pi + 1));
    in[static_cast<int>(s.direction)].segments.push_back(s);
  }
  for (const SegmentList& l : in) ASSERT_LE(l.segments.size(), 2048u);
  roundTrip(in, 1, 1, 1 << 20, "theta sweep");
}

// ---- Capacity and invalid input ---------------------------------------------------------------

TEST(SegmentStream, CapacityDropsFromTheEnd) {
  std::mt19937_64 rng(5);
  Lists in = randomLists(rng, 100, 100, {10, 10, 10, 10});
  in[1].segment_overflow = 3;
  const std::size_t capacity = 26 + 5 * 15 + 4;  // room for 15 records and 4 spare words
  std::vector<uint16_t> w;
  EncodeReport rep;
  ASSERT_TRUE(encodeSegmentStream(in, capacity, &w, &rep).ok());
  EXPECT_EQ(w.size(), 26u + 75u);
  EXPECT_EQ(rep.segments_written, (std::array<uint32_t, 4>{10, 5, 0, 0}));
  EXPECT_EQ(rep.segments_dropped, (std::array<uint32_t, 4>{0, 5, 10, 10}));
  Lists got;
  ASSERT_TRUE(decodeWords(w, 100, 100, &got).ok());
  EXPECT_EQ(got[1].segment_overflow, 8u);
  EXPECT_EQ(got[2].segment_overflow, 10u);
  EXPECT_EQ(got[0].segments.size(), 10u);
  EXPECT_EQ(got[1].segments.size(), 5u);
  roundTrip(in, 100, 100, capacity, "capacity 15 records");
  roundTrip(in, 100, 100, 26, "capacity 0 records");
  for (std::size_t c = 26; c < 26 + 5 * 41; c += 3) roundTrip(in, 100, 100, c, "capacity sweep");
}

TEST(SegmentStream, MoreThan2048InADirectionGoToOverflow) {
  std::mt19937_64 rng(6);
  Lists in = randomLists(rng, 640, 480, {0, 0, 2100, 1});
  in[2].segment_overflow = 7;
  std::vector<uint16_t> w;
  EncodeReport rep;
  ASSERT_TRUE(encodeSegmentStream(in, 1 << 20, &w, &rep).ok());
  EXPECT_EQ(rep.segments_written[2], 2048u);
  EXPECT_EQ(rep.segments_dropped[2], 52u);
  EXPECT_EQ(rep.segments_written[3], 1u);
  Lists got;
  ASSERT_TRUE(decodeWords(w, 640, 480, &got).ok());
  EXPECT_EQ(got[2].segments.size(), 2048u);
  EXPECT_EQ(got[2].segment_overflow, 59u);
  roundTrip(in, 640, 480, 1 << 20, "2100 in W");
}

TEST(SegmentStream, TooSmallCapacityAndInvalidSegments) {
  Lists in;
  std::vector<uint16_t> w;
  EXPECT_EQ(encodeSegmentStream(in, 25, &w).code, StatusCode::kCapacityExceeded);
  EXPECT_EQ(encodeSegmentStream(in, 4, &w).code, StatusCode::kCapacityExceeded);
  EXPECT_EQ(encodeSegmentStream(in, 0, &w).code, StatusCode::kCapacityExceeded);
  EXPECT_EQ(encodeSegmentStream(in, 100, nullptr).code, StatusCode::kInvalidArgument);
  LineSegment s;
  s.direction = Direction::kNW;
  s.x1 = 2048;
  in[1].segments.push_back(s);
  EXPECT_EQ(encodeSegmentStream(in, 100, &w).code, StatusCode::kInvalidArgument);
  in[1].segments[0].x1 = 2047;
  in[1].segments[0].y0 = 4000;
  EXPECT_EQ(encodeSegmentStream(in, 100, &w).code, StatusCode::kInvalidArgument);
  in[1].segments[0].y0 = 0;
  ASSERT_TRUE(encodeSegmentStream(in, 100, &w).ok());
  in[1].segments[0].direction = Direction::kSW;  // in the NW list
  EXPECT_EQ(encodeSegmentStream(in, 100, &w).code, StatusCode::kInvalidArgument);
}

// ---- Error detection
// -----------------------------------------------------------------------------

std::vector<uint16_t> smallStream(Lists* in_out = nullptr) {
  std::mt19937_64 rng(7);
  Lists in = randomLists(rng, 752, 480, {6, 4, 0, 10});  // 20 segments, one empty direction
  in[0].segment_overflow = 3;
  in[3].dropped_pixels = 100000;
  std::vector<uint16_t> w;
  EXPECT_TRUE(encodeSegmentStream(in, 1 << 20, &w).ok());
  if (in_out != nullptr) *in_out = in;
  return w;
}

std::vector<uint16_t> bigStream() {
  std::mt19937_64 rng(8);
  const Lists in = randomLists(rng, 2048, 2048, {2048, 2048, 2048, 2048});
  std::vector<uint16_t> w;
  EXPECT_TRUE(encodeSegmentStream(in, 1 << 20, &w).ok());
  return w;
}

TEST(SegmentStreamErrors, EverySingleBitFlipOfASmallList) {
  std::vector<uint16_t> w = smallStream();
  ASSERT_EQ(w.size(), 20u * 5 + 26);
  Lists lists;
  ASSERT_TRUE(decodeWords(w, 752, 480, &lists).ok());
  const std::size_t list_words = w.size();
  w.resize(list_words + 20, kIdleWord);  // with idle words after it, as in a frame
  for (std::size_t i = 0; i < w.size(); ++i) {
    for (int b = 0; b < 16; ++b) {
      std::vector<uint16_t> bad = w;
      bad[i] ^= static_cast<uint16_t>(1u << b);
      expectCorrupt(bad, 752, 480, "flip word " + std::to_string(i) + " bit " + std::to_string(b));
      if (i < list_words) {
        bad.resize(list_words);  // and without the idle words
        expectCorrupt(bad, 752, 480, "bare list, flip word " + std::to_string(i));
      }
    }
  }
}

TEST(SegmentStreamErrors, SampledSingleBitFlipsOfABigList) {
  const std::vector<uint16_t> w = bigStream();
  ASSERT_EQ(w.size(), kMaxListWords);
  std::mt19937_64 rng(9);
  std::vector<uint16_t> bad = w;
  for (int t = 0; t < 250 * kScale; ++t) {
    const std::size_t i = rng() % w.size();
    const int b = static_cast<int>(rng() % 16);
    bad[i] ^= static_cast<uint16_t>(1u << b);
    expectCorrupt(bad, 2048, 2048, "flip word " + std::to_string(i) + " bit " + std::to_string(b));
    bad[i] = w[i];
  }
  // The words nearest the ends and the end record, exhaustively.
  for (std::size_t i = w.size() - 40; i < w.size(); ++i) {
    for (int b = 0; b < 16; ++b) {
      bad[i] ^= static_cast<uint16_t>(1u << b);
      expectCorrupt(bad, 2048, 2048, "flip word " + std::to_string(i));
      bad[i] = w[i];
    }
  }
}

TEST(SegmentStreamErrors, TruncationAnywhere) {
  const std::vector<uint16_t> w = smallStream();
  for (std::size_t cut = 0; cut < w.size(); ++cut) {
    expectCorrupt(std::vector<uint16_t>(w.begin(), w.begin() + cut), 752, 480,
                  "cut at " + std::to_string(cut));
    // A cut list padded with idle words (a stream that stopped early in a frame).
    std::vector<uint16_t> padded(w.begin(), w.begin() + cut);
    padded.resize(w.size() + 10, kIdleWord);
    expectCorrupt(padded, 752, 480, "cut and padded at " + std::to_string(cut));
  }
  const std::vector<uint16_t> big = bigStream();
  std::mt19937_64 rng(10);
  for (int t = 0; t < 25 * kScale; ++t) {
    const std::size_t cut = rng() % big.size();
    expectCorrupt(std::vector<uint16_t>(big.begin(), big.begin() + cut), 2048, 2048,
                  "big cut at " + std::to_string(cut));
  }
}

TEST(SegmentStreamErrors, SwappedDeletedAndInsertedWords) {
  const std::vector<uint16_t> w = smallStream();
  for (std::size_t i = 0; i < w.size(); ++i) {
    for (std::size_t j = i + 1; j < w.size(); ++j) {
      if (w[i] == w[j]) continue;
      std::vector<uint16_t> bad = w;
      std::swap(bad[i], bad[j]);
      expectCorrupt(bad, 752, 480, "swap " + std::to_string(i) + " " + std::to_string(j));
    }
    std::vector<uint16_t> deleted = w;
    deleted.erase(deleted.begin() + i);
    expectCorrupt(deleted, 752, 480, "delete " + std::to_string(i));
    for (uint16_t extra : {w[i], static_cast<uint16_t>(0), kIdleWord}) {
      std::vector<uint16_t> inserted = w;
      inserted.insert(inserted.begin() + i, extra);
      expectCorrupt(inserted, 752, 480, "insert at " + std::to_string(i));
    }
  }
}

TEST(SegmentStreamErrors, GarbageWords) {
  const std::vector<uint16_t> w = smallStream();
  std::mt19937_64 rng(11);
  for (int t = 0; t < 5000 * kScale; ++t) {
    std::vector<uint16_t> bad = w;
    const std::size_t i = rng() % w.size();
    const uint16_t g = static_cast<uint16_t>(rng());
    if (g == w[i]) continue;
    bad[i] = g;
    expectCorrupt(bad, 752, 480, "garbage at " + std::to_string(i));
  }
}

TEST(SegmentStreamErrors, PreciseMessages) {
  const std::vector<uint16_t> w = smallStream();
  const std::size_t records_end = 20 * 5;

  {  // Missing end record: the records, then check words that are right for them.
    std::vector<uint16_t> bad(w.begin(), w.begin() + records_end);
    bad.resize(bad.size() + 2);
    recomputeCrc(&bad);
    expectCorruptWith(bad, 752, 480, "missing end record");
    bad.resize(records_end);
    bad.resize(200, kIdleWord);
    expectCorruptWith(bad, 752, 480, "missing end record");
    expectCorruptWith(std::vector<uint16_t>(50, kIdleWord), 752, 480, "missing end record");
    expectCorruptWith(std::vector<uint16_t>(), 752, 480, "missing end record");
  }
  {  // Wrong field order.
    std::vector<uint16_t> bad = w;
    std::swap(bad[5], bad[6]);  // the first word of a record
    recomputeCrc(&bad);
    expectCorruptWith(bad, 752, 480, "wrong field order");
    bad = w;
    std::swap(bad[7], bad[8]);  // inside a record
    recomputeCrc(&bad);
    expectCorruptWith(bad, 752, 480, "wrong field order");
  }
  {  // Direction changing inside a record.
    std::vector<uint16_t> bad = w;
    bad[7] ^= 1u << 11;
    recomputeCrc(&bad);
    expectCorruptWith(bad, 752, 480, "direction changes inside a segment record");
  }
  {  // Directions out of order: the first NW record moved before the N records.
    std::vector<uint16_t> bad(w.begin() + 30, w.begin() + 35);
    ASSERT_EQ(streamWordSub(bad[0]), 1);
    bad.insert(bad.end(), w.begin(), w.begin() + 30);
    bad.insert(bad.end(), w.begin() + 35, w.end());
    recomputeCrc(&bad);
    expectCorruptWith(bad, 752, 480, "directions out of order");
  }
  {  // Count mismatch with a good CRC: the N count word says 7, not 6.
    std::vector<uint16_t> bad = w;
    ASSERT_EQ(bad[records_end], makeStreamWord(StreamField::kCount, 0, 6));
    bad[records_end] = makeStreamWord(StreamField::kCount, 0, 7);
    recomputeCrc(&bad);
    expectCorruptWith(bad, 752, 480, "count mismatch");
    // A count above 2048 (hi word 1, lo word 1 = 2049).
    bad[records_end] = makeStreamWord(StreamField::kCount, 0, 1);
    bad[records_end + 1] = makeStreamWord(StreamField::kCount, 0, 1);
    recomputeCrc(&bad);
    expectCorruptWith(bad, 752, 480, "exceeds 2048");
  }
  {  // CRC mismatch.
    std::vector<uint16_t> bad = w;
    bad[2] ^= 1;
    expectCorruptWith(bad, 752, 480, "CRC mismatch");
    bad = w;
    bad[w.size() - 2] ^= 4;
    expectCorruptWith(bad, 752, 480, "CRC mismatch");
  }
  {  // Check word 1 with a reserved bit set, and a check word that is missing.
    std::vector<uint16_t> bad = w;
    bad.back() |= 1u << 10;
    expectCorruptWith(bad, 752, 480, "check word 1");
    bad = w;
    bad.pop_back();
    expectCorruptWith(bad, 752, 480, "check word 1");
  }
  {  // Coordinates outside the frame the caller says it is (the list is fine for 752x480).
    Lists in;
    smallStream(&in);
    int max_x = 0, max_y = 0;
    for (const SegmentList& l : in) {
      for (const LineSegment& s : l.segments) {
        max_x = std::max({max_x, static_cast<int>(s.x0), static_cast<int>(s.x1)});
        max_y = std::max({max_y, static_cast<int>(s.y0), static_cast<int>(s.y1)});
      }
    }
    Lists got;
    EXPECT_TRUE(decodeWords(w, max_x + 1, max_y + 1, &got).ok());
    expectCorruptWith(w, max_x, 480, "outside the frame");
    expectCorruptWith(w, 752, max_y, "outside the frame");
  }
  {  // Non-idle words after the list.
    std::vector<uint16_t> bad = w;
    bad.push_back(kIdleWord);
    bad.push_back(0x0000);
    expectCorruptWith(bad, 752, 480, "not idle");
  }
  {  // 2049 records of one direction.
    std::vector<uint16_t> bad;
    for (int j = 0; j < 2049; ++j) {
      for (int k = 0; k < 5; ++k) bad.push_back(makeStreamWord(static_cast<StreamField>(k), 0, 0));
    }
    bad.resize(bad.size() + 26, 0);
    expectCorruptWith(bad, 752, 480, "more than 2048");
  }
}

TEST(SegmentStreamErrors, BadArguments) {
  const std::vector<uint16_t> w = smallStream();
  Lists lists;
  EXPECT_EQ(decodeSegmentStream(nullptr, 5, 752, 480, &lists).code, StatusCode::kInvalidArgument);
  EXPECT_EQ(decodeSegmentStream(w.data(), w.size(), 752, 480, nullptr).code,
            StatusCode::kInvalidArgument);
  EXPECT_EQ(decodeSegmentStream(w.data(), w.size(), 0, 480, &lists).code,
            StatusCode::kInvalidArgument);
  EXPECT_EQ(decodeSegmentStream(w.data(), w.size(), 752, 2049, &lists).code,
            StatusCode::kInvalidArgument);
  EXPECT_EQ(decodeSegmentStream(nullptr, 0, 752, 480, &lists).code, StatusCode::kCorruptStream);
}

TEST(SegmentStreamErrors, RandomGarbageBuffersNeverCrash) {
  std::mt19937_64 rng(12);
  for (int t = 0; t < 1000 * kScale; ++t) {
    // Exactly sized heap buffers, so that ASan sees any read past the end.
    const std::size_t n = rng() % 3000;
    std::vector<uint16_t> buf(n);
    for (uint16_t& v : buf) v = static_cast<uint16_t>(rng());
    Lists lists;
    const Status st = decodeWords(buf, 1 + static_cast<int>(rng() % 2048),
                                  1 + static_cast<int>(rng() % 2048), &lists);
    ASSERT_EQ(st.code, StatusCode::kCorruptStream) << st.toString();
  }
  // Plausible garbage: a real stream with random payloads and the odd random word. It may decode
  // by chance (1 in 65536 per buffer: the CRC); then the result must still be well formed.
  const std::vector<uint16_t> w = smallStream();
  for (int t = 0; t < 2000 * kScale; ++t) {
    std::vector<uint16_t> buf(w.begin(), w.begin() + static_cast<long>(rng() % (w.size() + 1)));
    for (uint16_t& v : buf) {
      if (rng() % 4 == 0) v = static_cast<uint16_t>((v & 0xF800) | (rng() & 0x7FF));
      if (rng() % 64 == 0) v = static_cast<uint16_t>(rng());
    }
    const int width = 1 + static_cast<int>(rng() % 2048),
              height = 1 + static_cast<int>(rng() % 2048);
    Lists lists;
    const Status st = decodeWords(buf, width, height, &lists);
    if (st.ok()) {
      for (const SegmentList& l : lists) {
        ASSERT_LE(l.segments.size(), 2048u);
        for (const LineSegment& s : l.segments) {
          ASSERT_LT(s.x0, width);
          ASSERT_LT(s.x1, width);
          ASSERT_LT(s.y0, height);
          ASSERT_LT(s.y1, height);
        }
      }
    } else {
      ASSERT_EQ(st.code, StatusCode::kCorruptStream);
    }
  }
  // Pixel-word variant over garbage.
  for (int t = 0; t < 200 * kScale; ++t) {
    std::vector<uint64_t> px(rng() % 2000);
    for (uint64_t& v : px) v = rng();
    Lists lists;
    EXPECT_EQ(decodeSegmentStreamFromPixels(px.data(), px.size(), 752, 480, &lists).code,
              StatusCode::kCorruptStream);
  }
}

// ---- Whole frames ------------------------------------------------------------------------------

FrontEndFrame randomFrame(std::mt19937_64& rng, int width, int height) {
  FrontEndFrame f;
  f.gray.resize(width, height);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) f.gray.at(x, y) = static_cast<uint8_t>(rng());
  }
  for (Image<uint16_t>& k : f.kirsch) {
    k.resize(width, height);
    for (int y = 0; y < height; ++y) {
      for (int x = 0; x < width; ++x) {
        // Mostly in range, sometimes past kKirschMax to exercise the clamp.
        k.at(x, y) = static_cast<uint16_t>(rng() % 8 == 0 ? rng() : rng() % (kKirschMax + 1));
      }
    }
  }
  return f;
}

void frameRoundTrip(int width, int height, const std::array<int, kNumDirections>& counts,
                    uint64_t seed) {
  SCOPED_TRACE(std::to_string(width) + "x" + std::to_string(height));
  std::mt19937_64 rng(seed);
  const FrontEndFrame frame = randomFrame(rng, width, height);
  Lists prev = randomLists(rng, width, height, counts);
  prev[0].dropped_pixels = 12;
  prev[3].segment_overflow = 1;
  std::vector<uint64_t> words;
  EncodeReport rep;
  Status st = encodeFrame(frame, prev, &words, &rep);
  ASSERT_TRUE(st.ok()) << st.toString();
  ASSERT_EQ(words.size(), static_cast<std::size_t>(width) * height);

  // Every word: the planes in their bytes, reserved 0, idle after the list.
  std::vector<uint16_t> stream;
  ASSERT_TRUE(encodeSegmentStream(prev, words.size(), &stream).ok());
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * width + x;
      const PixelWordFields f = unpackPixelWord(words[i]);
      ASSERT_EQ(f.gray, frame.gray.at(x, y));
      for (int d = 0; d < kNumDirections; ++d) {
        ASSERT_EQ(f.kirsch[d], std::min(255, frame.kirsch[d].at(x, y) >> 4));
      }
      ASSERT_EQ(f.segment, i < stream.size() ? stream[i] : kIdleWord);
      ASSERT_EQ(f.reserved, 0);
    }
  }

  DecodedFrame out;
  st = decodeFrame(words.data(), width, height, &out);
  ASSERT_TRUE(st.ok()) << st.toString();
  ASSERT_EQ(out.gray.width(), width);
  ASSERT_EQ(out.gray.height(), height);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      ASSERT_EQ(out.gray.at(x, y), frame.gray.at(x, y));
      for (int d = 0; d < kNumDirections; ++d) {
        ASSERT_EQ(out.kirsch[d].at(x, y), kirschByte(frame.kirsch[d].at(x, y)));
      }
    }
  }
  expectListsEqual(expectedDecode(prev, rep), out.segments);
  EXPECT_EQ(out.stream.list_words, rep.list_words);
  EXPECT_EQ(out.stream.list_words + out.stream.idle_words, words.size());

  Lists direct;
  ASSERT_TRUE(
      decodeSegmentStreamFromPixels(words.data(), words.size(), width, height, &direct).ok());
  expectListsEqual(expectedDecode(prev, rep), direct);

  // A VDMA buffer with padded lines (garbage in the padding) decodes the same.
  const int stride = width + 3;
  std::vector<uint64_t> padded(static_cast<std::size_t>(stride) * height, 0xDEADBEEFDEADBEEFull);
  for (int y = 0; y < height; ++y) {
    std::copy(words.begin() + static_cast<long>(y) * width,
              words.begin() + static_cast<long>(y + 1) * width,
              padded.begin() + static_cast<long>(y) * stride);
  }
  DecodedFrame out2;
  st = decodeFrame(ImageView<const uint64_t>(padded.data(), width, height, stride), &out2);
  ASSERT_TRUE(st.ok()) << st.toString();
  expectListsEqual(expectedDecode(prev, rep), out2.segments);
  EXPECT_EQ(0,
            std::memcmp(out2.gray.data(), out.gray.data(), out.gray.width() * out.gray.height()));

  // A nonzero reserved byte, and a flipped bit in the segment field, are corrupt.
  std::vector<uint64_t> bad = words;
  bad[words.size() / 2] |= 1;
  EXPECT_EQ(decodeFrame(bad.data(), width, height, &out).code, StatusCode::kCorruptStream);
  bad = words;
  bad[rng() % rep.list_words] ^= 1ull << (8 + rng() % 16);
  EXPECT_EQ(decodeFrame(bad.data(), width, height, &out).code, StatusCode::kCorruptStream);
  // Reusing the output object after an error works.
  ASSERT_TRUE(decodeFrame(words.data(), width, height, &out).ok());
  expectListsEqual(expectedDecode(prev, rep), out.segments);
}

TEST(Frame, RoundTripVga752x480) { frameRoundTrip(752, 480, {300, 0, 2048, 17}, 20); }
TEST(Frame, RoundTripFullLists752x480) { frameRoundTrip(752, 480, {2048, 2048, 2048, 2048}, 21); }
TEST(Frame, RoundTrip64x48) { frameRoundTrip(64, 48, {500, 500, 500, 500}, 22); }  // 609 fit
TEST(Frame, RoundTripOdd17x9) { frameRoundTrip(17, 9, {3, 40, 1, 0}, 23); }  // 25 records fit
TEST(Frame, RoundTripSmallestAndLargest) {
  frameRoundTrip(2, 13, {1, 0, 0, 0}, 24);  // 26 words: the empty list exactly
  frameRoundTrip(1, 26, {0, 0, 0, 0}, 25);
  frameRoundTrip(2048, 3, {0, 5, 0, 2}, 26);
}

TEST(Frame, CapacityAndInvalidInput) {
  std::mt19937_64 rng(27);
  std::vector<uint64_t> words;
  Lists prev;
  FrontEndFrame tiny = randomFrame(rng, 2, 2);
  EXPECT_EQ(encodeFrame(tiny, prev, &words).code, StatusCode::kCapacityExceeded);
  FrontEndFrame five = randomFrame(rng, 5, 5);
  EXPECT_EQ(encodeFrame(five, prev, &words).code, StatusCode::kCapacityExceeded);

  FrontEndFrame f = randomFrame(rng, 64, 48);
  prev = randomLists(rng, 64, 48, {1, 1, 1, 1});
  ASSERT_TRUE(encodeFrame(f, prev, &words).ok());
  prev[2].segments[0].x1 = 64;  // outside this frame
  EXPECT_EQ(encodeFrame(f, prev, &words).code, StatusCode::kInvalidArgument);
  prev[2].segments[0].x1 = 0;
  f.kirsch[1].resize(63, 48);
  EXPECT_EQ(encodeFrame(f, prev, &words).code, StatusCode::kInvalidArgument);
  FrontEndFrame empty;
  EXPECT_EQ(encodeFrame(empty, prev, &words).code, StatusCode::kInvalidArgument);
  EXPECT_EQ(encodeFrame(tiny, prev, nullptr).code, StatusCode::kInvalidArgument);

  DecodedFrame out;
  EXPECT_EQ(decodeFrame(nullptr, 4, 4, &out).code, StatusCode::kInvalidArgument);
  std::vector<uint64_t> idle(64 * 48, packPixelWord(1, 2, 3, 4, 5, kIdleWord));
  const Status st = decodeFrame(idle.data(), 64, 48, &out);
  EXPECT_EQ(st.code, StatusCode::kCorruptStream);
  EXPECT_NE(st.message.find("missing end record"), std::string::npos) << st.message;
  EXPECT_EQ(decodeFrame(ImageView<const uint64_t>(idle.data(), 64, 48, 63), &out).code,
            StatusCode::kInvalidArgument);
}

// ---- Extended records: the eight feature points and pixel_count ------------------------------

BlobFeatures randomFeatures(std::mt19937_64& rng, int width, int height) {
  std::uniform_int_distribution<int> ux(0, width - 1), uy(0, height - 1);
  BlobFeatures f;
  for (const auto member : kFeaturePointOrder) {
    (f.*member).x = static_cast<uint16_t>(ux(rng));
    (f.*member).y = static_cast<uint16_t>(uy(rng));
    (f.*member).theta_q13 = static_cast<int16_t>(rng() % 1000);  // not carried
  }
  // Mostly small blobs, sometimes beyond the 22-bit field (saturates).
  f.pixel_count = rng() % 8 == 0 ? static_cast<uint32_t>(rng()) : static_cast<uint32_t>(rng() % 5000);
  return f;
}

Lists randomExtendedLists(std::mt19937_64& rng, int width, int height,
                          const std::array<int, kNumDirections>& counts) {
  Lists lists = randomLists(rng, width, height, counts);
  for (SegmentList& l : lists) {
    for (BlobFeatures& f : l.features) f = randomFeatures(rng, width, height);
  }
  return lists;
}

// What an extended list must decode to: expectedDecode plus the features (theta 0, pixel_count
// saturated).
Lists expectedExtendedDecode(const Lists& in, const EncodeReport& rep) {
  Lists out = expectedDecode(in, rep);
  for (int d = 0; d < kNumDirections; ++d) {
    for (uint32_t j = 0; j < rep.segments_written[d]; ++j) {
      BlobFeatures f = in[d].features[j];
      for (const auto member : kFeaturePointOrder) (f.*member).theta_q13 = 0;
      f.pixel_count = std::min(f.pixel_count, kStreamCounterMax);
      out[d].features.push_back(f);
    }
  }
  return out;
}

void expectExtendedListsEqual(const Lists& expected, const Lists& got) {
  for (int d = 0; d < kNumDirections; ++d) {
    SCOPED_TRACE("direction " + std::to_string(d));
    EXPECT_EQ(expected[d].segments, got[d].segments);
    ASSERT_EQ(expected[d].features.size(), got[d].features.size());
    for (std::size_t j = 0; j < expected[d].features.size(); ++j) {
      ASSERT_TRUE(expected[d].features[j] == got[d].features[j]) << "features #" << j;
    }
    EXPECT_EQ(expected[d].segment_overflow, got[d].segment_overflow);
    EXPECT_EQ(expected[d].dropped_pixels, got[d].dropped_pixels);
  }
}

std::vector<uint16_t> encodeExtended(const Lists& in, std::size_t capacity,
                                     EncodeReport* rep = nullptr) {
  std::vector<uint16_t> w;
  const Status st =
      encodeSegmentStream(in, capacity, &w, rep, SegmentRecordFormat::kWithFeatures);
  EXPECT_TRUE(st.ok()) << st.toString();
  return w;
}

std::vector<uint16_t> smallExtendedStream() {
  std::mt19937_64 rng(31);
  return encodeExtended(randomExtendedLists(rng, 752, 480, {2, 1, 0, 3}), 1 << 20);
}

static_assert(kExtendedRecordWords == 23 && listOverheadWords(SegmentRecordFormat::kWithFeatures) == 27,
              "extended sizes");
static_assert(frameRecordCapacity(752, 480, SegmentRecordFormat::kBasic) == 72186, "VGA basic");
static_assert(frameRecordCapacity(752, 480, SegmentRecordFormat::kWithFeatures) == 15692,
              "VGA extended");
static_assert(kMaxExtendedListWords == 188443 && kMaxExtendedListWords <= 752u * 480u,
              "the largest extended list fits a 752x480 frame");

TEST(ExtendedStream, EmptyListIsFormatWordEndAndCheck) {
  Lists in;
  const std::vector<uint16_t> w = encodeExtended(in, 1000);
  ASSERT_EQ(w.size(), 27u);
  EXPECT_EQ(w[0], 0xF001);  // f = 7, s = 2, payload 1
  EXPECT_EQ(w[0], makeStreamWord(StreamField::kControl, kFormatSub, kFormatWithFeatures));
  Lists got;
  DecodeReport rep;
  ASSERT_TRUE(decodeSegmentStream(w.data(), w.size(), 8, 8, &got, &rep).ok());
  EXPECT_EQ(rep.format, SegmentRecordFormat::kWithFeatures);
  for (const SegmentList& l : got) EXPECT_TRUE(l.segments.empty() && l.features.empty());
  std::vector<uint16_t> out;
  EXPECT_EQ(encodeSegmentStream(in, 26, &out, nullptr, SegmentRecordFormat::kWithFeatures).code,
            StatusCode::kCapacityExceeded);
}

TEST(ExtendedStream, OneRecordWordLayout) {
  Lists in;
  LineSegment s;
  s.x0 = 3, s.y0 = 4, s.x1 = 30, s.y1 = 40, s.theta_q13 = 0, s.direction = Direction::kNW;
  BlobFeatures f;
  for (int p = 0; p < kNumFeaturePoints; ++p) {
    (f.*kFeaturePointOrder[p]).x = static_cast<uint16_t>(100 + p);
    (f.*kFeaturePointOrder[p]).y = static_cast<uint16_t>(200 + p);
  }
  f.pixel_count = 5000;  // 5000 = 904 + (2 << 11)
  in[1].segments.push_back(s);
  in[1].features.push_back(f);
  const std::vector<uint16_t> w = encodeExtended(in, 100);
  ASSERT_EQ(w.size(), 1u + 23 + 26);
  const int d = 1;
  EXPECT_EQ(w[1], (0 << 13) | (d << 11) | 3);
  EXPECT_EQ(w[5], (4 << 13) | (d << 11) | 0);
  for (int p = 0; p < kNumFeaturePoints; ++p) {
    EXPECT_EQ(w[6 + 2 * p], (0 << 13) | (d << 11) | (100 + p)) << p;
    EXPECT_EQ(w[7 + 2 * p], (1 << 13) | (d << 11) | (200 + p)) << p;
  }
  EXPECT_EQ(w[22], (6 << 13) | (d << 11) | (5000 & 0x7FF));
  EXPECT_EQ(w[23], (6 << 13) | (d << 11) | (5000 >> 11));
  EXPECT_EQ(w[24], 0xA000);  // the end record of N starts
  const uint16_t crc = crc16CcittFalse(w.data(), w.size() - 2);  // format word included
  EXPECT_EQ(w[w.size() - 2], makeStreamWord(StreamField::kControl, kCheckSubLo, crc));
}

TEST(ExtendedStream, RandomRoundTripsWithCountersAndSaturation) {
  std::mt19937_64 rng(32);
  for (int t = 0; t < 10 * kScale; ++t) {
    const int width = 1 + static_cast<int>(rng() % 2048), height = 1 + static_cast<int>(rng() % 2048);
    std::array<int, kNumDirections> counts;
    for (int& c : counts) c = static_cast<int>(rng() % 60);
    Lists in = randomExtendedLists(rng, width, height, counts);
    for (SegmentList& l : in) {
      l.segment_overflow = static_cast<uint32_t>(rng() % 3 == 0 ? rng() : rng() % 10);
      l.dropped_pixels = static_cast<uint32_t>(rng() % 3 == 0 ? rng() : rng() % 10);
    }
    EncodeReport rep;
    std::vector<uint16_t> w = encodeExtended(in, 1 << 20, &rep);
    ASSERT_EQ(w.size(), rep.list_words);
    w.resize(w.size() + 11, kIdleWord);
    Lists got;
    DecodeReport drep;
    const Status st = decodeSegmentStream(w.data(), w.size(), width, height, &got, &drep);
    ASSERT_TRUE(st.ok()) << st.toString();
    EXPECT_EQ(drep.format, SegmentRecordFormat::kWithFeatures);
    EXPECT_EQ(drep.idle_words, 11u);
    expectExtendedListsEqual(expectedExtendedDecode(in, rep), got);
  }
}

TEST(ExtendedStream, FullListsFitAVgaFrame) {
  std::mt19937_64 rng(33);
  const Lists in = randomExtendedLists(rng, 752, 480, {2048, 2048, 2048, 2048});
  EncodeReport rep;
  const std::vector<uint16_t> w = encodeExtended(in, 752 * 480, &rep);
  EXPECT_EQ(w.size(), kMaxExtendedListWords);
  for (int d = 0; d < kNumDirections; ++d) EXPECT_EQ(rep.segments_dropped[d], 0u);
  Lists got;
  ASSERT_TRUE(decodeSegmentStream(w.data(), w.size(), 752, 480, &got).ok());
  expectExtendedListsEqual(expectedExtendedDecode(in, rep), got);
}

TEST(ExtendedStream, CapacityDropsWholeRecordsFromTheEnd) {
  std::mt19937_64 rng(34);
  const Lists in = randomExtendedLists(rng, 64, 48, {10, 10, 10, 10});
  // Room for 25 records and 22 spare words.
  const std::size_t capacity = 27 + 25 * 23 + 22;
  EncodeReport rep;
  const std::vector<uint16_t> w = encodeExtended(in, capacity, &rep);
  EXPECT_EQ(w.size(), 27u + 25 * 23);
  EXPECT_EQ(rep.segments_written[2], 5u);
  EXPECT_EQ(rep.segments_dropped[3], 10u);
  Lists got;
  ASSERT_TRUE(decodeSegmentStream(w.data(), w.size(), 64, 48, &got).ok());
  expectExtendedListsEqual(expectedExtendedDecode(in, rep), got);
  EXPECT_EQ(frameRecordCapacity(64, 48, SegmentRecordFormat::kWithFeatures), (64u * 48 - 27) / 23);
}

TEST(ExtendedStream, EncoderRefusesMissingOrOutOfRangeFeatures) {
  std::mt19937_64 rng(35);
  Lists in = randomExtendedLists(rng, 752, 480, {3, 3, 3, 3});
  std::vector<uint16_t> w;
  in[2].features.pop_back();
  EXPECT_EQ(encodeSegmentStream(in, 1 << 20, &w, nullptr, SegmentRecordFormat::kWithFeatures).code,
            StatusCode::kInvalidArgument);
  // The basic form ignores features, present or not.
  EXPECT_TRUE(encodeSegmentStream(in, 1 << 20, &w, nullptr, SegmentRecordFormat::kBasic).ok());
  in[2].features.push_back(BlobFeatures());
  in[0].features[1].max_diff.y = 2048;
  EXPECT_EQ(encodeSegmentStream(in, 1 << 20, &w, nullptr, SegmentRecordFormat::kWithFeatures).code,
            StatusCode::kInvalidArgument);
  EXPECT_EQ(encodeSegmentStream(in, 1 << 20, &w, nullptr, static_cast<SegmentRecordFormat>(7)).code,
            StatusCode::kInvalidArgument);
}

TEST(ExtendedStreamErrors, EverySingleBitFlipAndEveryTruncation) {
  std::vector<uint16_t> w = smallExtendedStream();
  ASSERT_EQ(w.size(), 1u + 6 * 23 + 26);
  Lists lists;
  ASSERT_TRUE(decodeWords(w, 752, 480, &lists).ok());
  const std::size_t list_words = w.size();
  w.resize(list_words + 8, kIdleWord);
  for (std::size_t i = 0; i < w.size(); ++i) {
    for (int b = 0; b < 16; ++b) {
      std::vector<uint16_t> bad = w;
      bad[i] ^= static_cast<uint16_t>(1u << b);
      expectCorrupt(bad, 752, 480, "flip word " + std::to_string(i) + " bit " + std::to_string(b));
    }
  }
  for (std::size_t cut = 0; cut < list_words; ++cut) {
    std::vector<uint16_t> padded(w.begin(), w.begin() + static_cast<long>(cut));
    padded.resize(list_words + 8, kIdleWord);
    expectCorrupt(padded, 752, 480, "cut and padded at " + std::to_string(cut));
  }
}

TEST(ExtendedStreamErrors, PreciseMessages) {
  const std::vector<uint16_t> w = smallExtendedStream();
  // An unknown format.
  std::vector<uint16_t> bad = w;
  bad[0] = makeStreamWord(StreamField::kControl, kFormatSub, 2);
  recomputeCrc(&bad);
  expectCorruptWith(bad, 752, 480, "unknown record format");
  // The format word dropped: the features read as a basic list out of order.
  bad.assign(w.begin() + 1, w.end());
  recomputeCrc(&bad);
  expectCorruptWith(bad, 752, 480, "wrong field order");
  // A feature y word with an x header.
  bad = w;
  bad[1 + 5 + 1] = makeStreamWord(StreamField::kX0, 0, 7);
  recomputeCrc(&bad);
  expectCorruptWith(bad, 752, 480, "feature word 1");
  // A feature point outside the frame, with a good CRC.
  bad = w;
  bad[1 + 5 + 2 * 3] = makeStreamWord(StreamField::kX0, 0, 752);
  recomputeCrc(&bad);
  expectCorruptWith(bad, 752, 480, "outside the frame");
  // A format word in the middle of the records.
  bad = w;
  bad[1 + 23] = makeStreamWord(StreamField::kControl, kFormatSub, kFormatWithFeatures);
  recomputeCrc(&bad);
  expectCorruptWith(bad, 752, 480, "missing end record");
}

TEST(ExtendedFrame, RoundTripVgaAndDecodeFrame) {
  std::mt19937_64 rng(36);
  const FrontEndFrame frame = randomFrame(rng, 752, 480);
  Lists prev = randomExtendedLists(rng, 752, 480, {300, 40, 2048, 17});
  std::vector<uint64_t> words;
  EncodeReport rep;
  ASSERT_TRUE(encodeFrame(frame, prev, &words, &rep, SegmentRecordFormat::kWithFeatures).ok());
  DecodedFrame out;
  ASSERT_TRUE(decodeFrame(words.data(), 752, 480, &out).ok());
  EXPECT_EQ(out.stream.format, SegmentRecordFormat::kWithFeatures);
  expectExtendedListsEqual(expectedExtendedDecode(prev, rep), out.segments);
  // The basic form of the same frame still decodes, without features.
  ASSERT_TRUE(encodeFrame(frame, prev, &words, &rep).ok());
  ASSERT_TRUE(decodeFrame(words.data(), 752, 480, &out).ok());
  EXPECT_EQ(out.stream.format, SegmentRecordFormat::kBasic);
  expectListsEqual(expectedDecode(prev, rep), out.segments);
  // A feature point outside the frame is refused by the frame encoder.
  prev[1].features[0].min_sum.x = 752;
  EXPECT_EQ(encodeFrame(frame, prev, &words, &rep, SegmentRecordFormat::kWithFeatures).code,
            StatusCode::kInvalidArgument);
}

// ---- Layout 1: one extended list per direction, after the pixel words ---------------------------

static_assert(directionListWords(0) == 27 && directionListWords(4096) == 23u * 4096u + 27u, "direction list sizes");
static_assert(directionRegionBytes(2048) == 94264 && directionRegionBytes(2048) % 8 == 0, "region of 2048 records");

TEST(DirectionList, RoundTripUpToACapacityOf4096) {
  std::mt19937_64 rng(41);
  for (int d = 0; d < kNumDirections; ++d) {
    std::array<int, kNumDirections> counts{};
    counts[d] = d == 2 ? 4096 : 100 * d + 3;
    Lists in = randomExtendedLists(rng, 2048, 2048, counts);
    in[d].segment_overflow = 7;
    in[d].dropped_pixels = 9;
    std::vector<uint16_t> w;
    EncodeReport rep;
    ASSERT_TRUE(encodeDirectionList(in[d], d, 4096, &w, &rep).ok());
    EXPECT_EQ(w.size(), directionListWords(static_cast<std::size_t>(counts[d])));
    EXPECT_EQ(rep.segments_written[d], static_cast<uint32_t>(counts[d]));
    // Whatever follows the list in its region is not read (older frames' words).
    const std::size_t list_words = w.size();
    for (int k = 0; k < 50; ++k) w.push_back(static_cast<uint16_t>(rng()));
    SegmentList got;
    DecodeReport drep;
    const Status st = decodeDirectionList(w.data(), w.size(), d, 4096, 2048, 2048, &got, &drep);
    ASSERT_TRUE(st.ok()) << st.toString();
    EXPECT_EQ(drep.list_words, list_words);
    Lists got_all;
    got_all[d] = got;
    expectExtendedListsEqual(expectedExtendedDecode(in, rep), got_all);
    // The same region read with the 2048 of a smaller bitstream is refused, not cut.
    if (counts[d] > 2048) {
      const Status small = decodeDirectionList(w.data(), w.size(), d, 2048, 2048, 2048, &got, nullptr);
      EXPECT_EQ(small.code, StatusCode::kCorruptStream);
      EXPECT_NE(small.message.find("more than 2048"), std::string::npos) << small.message;
      EXPECT_TRUE(got.segments.empty());
    }
  }
}

TEST(DirectionList, CapacityCountsTheRestAsOverflow) {
  std::mt19937_64 rng(42);
  Lists in = randomExtendedLists(rng, 640, 480, {0, 10, 0, 0});
  std::vector<uint16_t> w;
  EncodeReport rep;
  ASSERT_TRUE(encodeDirectionList(in[1], 1, 4, &w, &rep).ok());
  EXPECT_EQ(rep.segments_written[1], 4u);
  EXPECT_EQ(rep.segments_dropped[1], 6u);
  SegmentList got;
  ASSERT_TRUE(decodeDirectionList(w.data(), w.size(), 1, 4, 640, 480, &got).ok());
  EXPECT_EQ(got.segments.size(), 4u);
  EXPECT_EQ(got.segment_overflow, 6u);
}

TEST(DirectionList, ErrorsNameTheDirection) {
  std::mt19937_64 rng(43);
  Lists in = randomExtendedLists(rng, 640, 480, {0, 5, 0, 0});
  std::vector<uint16_t> w;
  ASSERT_TRUE(encodeDirectionList(in[1], 1, 2048, &w).ok());
  SegmentList got;
  // Read as the region of another direction.
  Status st = decodeDirectionList(w.data(), w.size(), 2, 2048, 640, 480, &got);
  EXPECT_EQ(st.code, StatusCode::kCorruptStream);
  EXPECT_NE(st.message.find("in the list of direction W"), std::string::npos) << st.message;
  // The empty list of direction 0 with counters of direction 3 (CRC recomputed).
  std::vector<uint16_t> e;
  ASSERT_TRUE(encodeDirectionList(SegmentList(), 0, 2048, &e).ok());
  e[1 + 3 * kEndWordsPerDirection + 2] = makeStreamWord(StreamField::kOverflow, 3, 1);
  e.resize(e.size() - kCheckWords);
  const uint16_t crc = crc16CcittFalse(e.data(), e.size());
  e.push_back(makeStreamWord(StreamField::kControl, kCheckSubLo, crc));
  e.push_back(makeStreamWord(StreamField::kControl, kCheckSubHi, crc >> kStreamPayloadBits));
  st = decodeDirectionList(e.data(), e.size(), 0, 2048, 640, 480, &got);
  EXPECT_EQ(st.code, StatusCode::kCorruptStream);
  EXPECT_NE(st.message.find("nonzero counters"), std::string::npos) << st.message;
  // Every single bit flip of a small list, and every truncation, is refused.
  for (std::size_t b = 0; b < 16 * w.size(); ++b) {
    std::vector<uint16_t> f = w;
    f[b / 16] = static_cast<uint16_t>(f[b / 16] ^ (1u << (b % 16)));
    EXPECT_FALSE(decodeDirectionList(f.data(), f.size(), 1, 2048, 640, 480, &got).ok()) << "bit " << b;
  }
  for (std::size_t n = 0; n < w.size(); ++n) {
    EXPECT_FALSE(decodeDirectionList(w.data(), n, 1, 2048, 640, 480, &got).ok()) << n << " words";
  }
  EXPECT_EQ(decodeDirectionList(w.data(), w.size(), 1, 0, 640, 480, &got).code, StatusCode::kInvalidArgument);
  EXPECT_EQ(encodeDirectionList(in[1], 4, 2048, &w).code, StatusCode::kInvalidArgument);
  EXPECT_EQ(encodeDirectionList(in[1], 0, 2048, &w).code, StatusCode::kInvalidArgument);  // segments of NW
}

TEST(DirectionList, FrameAfterPixels) {
  std::mt19937_64 rng(44);
  const FrontEndFrame frame = randomFrame(rng, 64, 48);
  const Lists in = randomExtendedLists(rng, 64, 48, {3, 0, 12, 1});
  const uint32_t cap = 16;
  const std::size_t region_words = directionRegionBytes(cap) / 2;
  std::vector<uint16_t> regions(4 * region_words, 0x1234);  // stale words of earlier frames
  Lists expected;
  for (int d = 0; d < kNumDirections; ++d) {
    std::vector<uint16_t> w;
    EncodeReport rep;
    ASSERT_TRUE(encodeDirectionList(in[d], d, cap, &w, &rep).ok());
    std::copy(w.begin(), w.end(), regions.begin() + static_cast<std::ptrdiff_t>(d * region_words));
    Lists one;
    one[d] = in[d];
    expected[d] = expectedExtendedDecode(one, rep)[d];
  }
  std::vector<uint64_t> words;
  ASSERT_TRUE(encodePixelWords(frame, &words).ok());
  for (uint64_t w : words) ASSERT_EQ(pixelWordSegmentField(w), kIdleWord);
  DecodedFrame out;
  const ImageView<const uint64_t> view(words.data(), 64, 48, 64);
  Status st = decodeFrameAfterPixels(view, regions.data(), region_words, cap, &out);
  ASSERT_TRUE(st.ok()) << st.toString();
  EXPECT_TRUE(out.list_of_this_frame);
  expectExtendedListsEqual(expected, out.segments);
  EXPECT_EQ(out.gray.at(5, 7), frame.gray.at(5, 7));
  // A segment field that is not idle: the device wrote the other layout.
  words[100] &= ~(0xFFFFull << kPixelSegmentShift);
  st = decodeFrameAfterPixels(view, regions.data(), region_words, cap, &out);
  EXPECT_EQ(st.code, StatusCode::kCorruptStream);
  EXPECT_NE(st.message.find("must be idle"), std::string::npos) << st.message;
  EXPECT_EQ(decodeFrameAfterPixels(view, nullptr, region_words, cap, &out).code, StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fpga
}  // namespace ravven_tag
