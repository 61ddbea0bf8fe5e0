// The emulated FPGA front end: bit-exact model (FrontEnd) + Table 7.1 encoder into a
// memory-mapped register page and frame-buffer ring (emulated_device.h; docs/design.md "FPGA backend").
#include "ravven_tag/fpga/emulated_device.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <ctime>
#include <random>

#include "ravven_tag/fpga/frame_source.h"

namespace ravven_tag {
namespace fpga {

namespace {

constexpr uint64_t kSegmentFieldMask = 0xFFFFull << kPixelSegmentShift;

uint64_t monotonicNs() {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<uint64_t>(ts.tv_sec) * 1000000000ull + static_cast<uint64_t>(ts.tv_nsec);
}

std::size_t roundUp(std::size_t v, std::size_t to) { return (v + to - 1) / to * to; }

// Up to `count` distinct entries of `candidates` (bit positions 16 * word + bit), drawn by a
// partial Fisher-Yates shuffle seeded with `seed`; `flip` is called with each, in draw order.
template <typename Flip>
void flipDistinctBits(std::vector<std::size_t>* candidates, int count, uint64_t seed, Flip flip) {
  std::mt19937_64 rng(seed);
  const std::size_t n = std::min(candidates->size(), static_cast<std::size_t>(std::max(0, count)));
  for (std::size_t i = 0; i < n; ++i) {
    std::uniform_int_distribution<std::size_t> pick(i, candidates->size() - 1);
    std::swap((*candidates)[i], (*candidates)[pick(rng)]);
    flip((*candidates)[i]);
  }
}

}  // namespace

Status EmulatedDevice::create(const std::string& path, int width, int height, int buffers,
                              std::unique_ptr<EmulatedDevice>* out,
                              const EmulatedDeviceOptions& options) {
  if (out == nullptr) return Status::Error(StatusCode::kInvalidArgument, "EmulatedDevice: null output");
  Status st = checkFrameSize(width, height);
  if (!st.ok()) return st;
  if (buffers < 1 || buffers > kMaxBuffers) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "EmulatedDevice: buffers must be 1 .. " + std::to_string(kMaxBuffers));
  }
  const int stride = options.stride_words == 0 ? width : options.stride_words;
  if (stride < width || stride > 4 * kMaxImageWidth) {
    return Status::Error(StatusCode::kInvalidArgument, "EmulatedDevice: stride below width or too large");
  }
  if (options.record_format != SegmentRecordFormat::kBasic &&
      options.record_format != SegmentRecordFormat::kWithFeatures) {
    return Status::Error(StatusCode::kInvalidArgument, "EmulatedDevice: unknown record format");
  }
  const bool after_pixels = options.list_layout == ListLayout::kAfterPixels;
  if (options.list_layout != ListLayout::kInFields && !after_pixels) {
    return Status::Error(StatusCode::kInvalidArgument, "EmulatedDevice: unknown list layout");
  }
  // Layout 0 carries a list in the next frame's segment fields, at most
  // kMaxStreamSegmentsPerDirection (2048) records a direction: a larger capacity (the library's
  // default is 4096) is that. Layout 1's regions hold the capacity asked for.
  FrontEndOptions initial = options.initial;
  if (!after_pixels) {
    initial.segmenter.segment_capacity =
        std::min(initial.segmenter.segment_capacity, kMaxStreamSegmentsPerDirection);
  }
  const int capacity = initial.segmenter.segment_capacity;
  if (after_pixels && (capacity < 1 || static_cast<uint32_t>(capacity) > kMaxListCapacity)) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "EmulatedDevice: lists after the pixel words need a segment capacity of 1 .. " +
                             std::to_string(kMaxListCapacity));
  }
  FrontEndRegisters initial_regs;
  st = frontEndRegistersFromOptions(initial, &initial_regs);
  if (!st.ok()) return st;
  if ((requiredCapabilities(initial) & ~options.capabilities) != 0) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "EmulatedDevice: initial options need capabilities the device lacks");
  }

  std::unique_ptr<EmulatedDevice> dev(new EmulatedDevice());
  dev->path_ = path;
  dev->width_ = width;
  dev->height_ = height;
  dev->stride_words_ = stride;
  dev->buffers_ = buffers;
  dev->capabilities_ = options.capabilities;
  dev->record_format_ = options.record_format;
  const std::size_t page = static_cast<std::size_t>(sysconf(_SC_PAGESIZE) > 0 ? sysconf(_SC_PAGESIZE) : 4096);
  dev->list_layout_ = options.list_layout;
  const std::size_t frame_bytes = static_cast<std::size_t>(stride) * height * sizeof(uint64_t);
  if (after_pixels) {
    dev->list_capacity_ = static_cast<uint32_t>(capacity);
    dev->list_offset_bytes_ = frame_bytes;
    dev->region_bytes_ = directionRegionBytes(dev->list_capacity_);
  }
  dev->buffer_bytes_ = roundUp(frame_bytes + kNumDirections * dev->region_bytes_, page);
  const std::size_t ring_offset = emulatedRingOffset();
  dev->file_bytes_ = ring_offset + dev->buffer_bytes_ * static_cast<std::size_t>(buffers);

  dev->fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (dev->fd_ < 0) {
    return Status::Error(StatusCode::kIoError, "EmulatedDevice: cannot create " + path + ": " + std::strerror(errno));
  }
  if (::ftruncate(dev->fd_, static_cast<off_t>(dev->file_bytes_)) != 0) {
    return Status::Error(StatusCode::kIoError, "EmulatedDevice: cannot size " + path + ": " + std::strerror(errno));
  }
  void* p = ::mmap(nullptr, dev->file_bytes_, PROT_READ | PROT_WRITE, MAP_SHARED, dev->fd_, 0);
  if (p == MAP_FAILED) {
    return Status::Error(StatusCode::kIoError, "EmulatedDevice: cannot map " + path + ": " + std::strerror(errno));
  }
  dev->base_ = static_cast<uint8_t*>(p);
  dev->regs_ = dev->base_;
  dev->ring_ = dev->base_ + ring_offset;

  // The page of a device that has published nothing yet (ftruncate zero-filled the rest).
  dev->writeRegister(kRegVersion, kVersionWord);
  dev->writeRegister(kRegCapabilities, options.capabilities);
  dev->writeRegister(kRegFrameCounter, 0);
  dev->writeRegister(kRegLastIndex, kNoBuffer);
  dev->writeRegister(kRegWidth, static_cast<uint32_t>(width));
  dev->writeRegister(kRegHeight, static_cast<uint32_t>(height));
  dev->writeRegister(kRegStrideBytes, static_cast<uint32_t>(stride * sizeof(uint64_t)));
  dev->writeRegister(kRegNumBuffers, static_cast<uint32_t>(buffers));
  dev->writeRegister(kRegBufferBytes, static_cast<uint32_t>(dev->buffer_bytes_));
  dev->writeRegister(kRegLabelCapacity, static_cast<uint32_t>(initial.segmenter.label_capacity));
  dev->writeRegister(kRegSegmentCapacity, static_cast<uint32_t>(initial.segmenter.segment_capacity));
  dev->writeRegister(kRegListLayout, after_pixels ? 1u : 0u);
  dev->writeRegister(kRegListOffsetBytes, static_cast<uint32_t>(dev->list_offset_bytes_));
  dev->writeRegister(kRegListDirectionBytes, static_cast<uint32_t>(dev->region_bytes_));
  for (const FrontEndRegisterField& f : kFrontEndRegisterFields) {
    dev->writeRegister(f.offset, initial_regs.*(f.field));
  }
  dev->writeRegister(kRegConfigCommit, 0);
  dev->writeRegister(kRegConfigApplied, 0);
  dev->writeRegister(kRegControl, options.enabled ? kControlEnable : 0u);
  dev->front_end_.setOptions(initial);
  // The ID last: a reader that sees it sees a complete page.
  dev->writeRegister(kRegId, kDeviceId);
  *out = std::move(dev);
  return Status::Ok();
}

EmulatedDevice::~EmulatedDevice() {
  if (base_ != nullptr) ::munmap(base_, file_bytes_);
  if (fd_ >= 0) ::close(fd_);
}

uint32_t EmulatedDevice::readRegister(uint32_t offset) const {
  if ((offset & 3u) != 0 || offset > kRegisterPageBytes - 4) return 0;
  return loadRegister(regs_, offset);
}

void EmulatedDevice::writeRegister(uint32_t offset, uint32_t value) {
  if ((offset & 3u) != 0 || offset > kRegisterPageBytes - 4) return;
  storeRegister(regs_, offset, value);
}

void EmulatedDevice::flipBitsInNextList(int count, uint64_t seed, BitFlipTarget target) {
  flip_count_ = std::max(0, count);
  flip_seed_ = seed;
  flip_target_ = target;
}

void EmulatedDevice::truncateNextList(std::size_t keep_words) {
  truncate_ = true;
  truncate_keep_ = keep_words;
}

void EmulatedDevice::latchConfiguration(EmulatedFrameReport* report) {
  const uint32_t commit = readRegister(kRegConfigCommit);
  if (commit == readRegister(kRegConfigApplied)) return;
  report->config_latched = true;
  FrontEndRegisters regs;
  for (const FrontEndRegisterField& f : kFrontEndRegisterFields) regs.*(f.field) = readRegister(f.offset);
  FrontEndOptions options;
  Status st = frontEndOptionsFromRegisters(regs, readRegister(kRegLabelCapacity),
                                           readRegister(kRegSegmentCapacity), &options);
  if (st.ok() && (requiredCapabilities(options) & ~capabilities_) != 0) {
    st = Status::Error(StatusCode::kInvalidArgument, "capability missing");
  }
  if (st.ok()) {
    front_end_.setOptions(options);
  } else {
    report->config_rejected = true;
    writeRegister(kRegErrorFlags, readRegister(kRegErrorFlags) | kErrorBadConfig);
  }
  writeRegister(kRegConfigApplied, commit);
}

void EmulatedDevice::applyFaults(std::size_t list_words, EmulatedFrameReport* report) {
  if (flip_count_ > 0 && list_words > static_cast<std::size_t>(kCheckWords)) {
    // Candidate bit positions, numbered 16 * word + bit over the list words.
    std::vector<std::size_t> candidates;
    if (flip_target_ == BitFlipTarget::kListPayload) {
      for (std::size_t w = 0; w + kCheckWords < list_words; ++w) {
        for (int b = 0; b < kStreamPayloadBits; ++b) candidates.push_back(16 * w + b);
      }
    } else {
      for (std::size_t b = 0; b < 16 * list_words; ++b) candidates.push_back(b);
    }
    flipDistinctBits(&candidates, flip_count_, flip_seed_, [&](std::size_t bit) {
      words_[bit / 16] ^= 1ull << (kPixelSegmentShift + bit % 16);
      report->flipped_bits.push_back(bit);
    });
  }
  if (truncate_ && truncate_keep_ < list_words) {
    for (std::size_t w = truncate_keep_; w < list_words; ++w) {
      words_[w] = (words_[w] & ~kSegmentFieldMask) | (static_cast<uint64_t>(kIdleWord) << kPixelSegmentShift);
    }
    report->truncated_to = truncate_keep_;
  }
  flip_count_ = 0;
  truncate_ = false;
}

void EmulatedDevice::applyListFaults(EmulatedFrameReport* report) {
  if (flip_count_ > 0) {
    // Bit positions 16 * word + bit over the four lists back to back (the payload target leaves
    // out each list's two check words).
    std::vector<std::size_t> candidates;
    for (int d = 0; d < kNumDirections; ++d) {
      const std::size_t end = flip_target_ == BitFlipTarget::kListPayload ? list_starts_[d + 1] - kCheckWords
                                                                          : list_starts_[d + 1];
      for (std::size_t w = list_starts_[d]; w < end; ++w) {
        const int bits = flip_target_ == BitFlipTarget::kListPayload ? kStreamPayloadBits : 16;
        for (int b = 0; b < bits; ++b) candidates.push_back(16 * w + static_cast<std::size_t>(b));
      }
    }
    flipDistinctBits(&candidates, flip_count_, flip_seed_, [&](std::size_t bit) {
      lists_[bit / 16] = static_cast<uint16_t>(lists_[bit / 16] ^ (1u << (bit % 16)));
      report->flipped_bits.push_back(bit);
    });
  }
  if (truncate_ && truncate_keep_ < lists_.size()) {
    std::fill(lists_.begin() + static_cast<std::ptrdiff_t>(truncate_keep_), lists_.end(), kIdleWord);
    report->truncated_to = truncate_keep_;
  }
  flip_count_ = 0;
  truncate_ = false;
}

Status EmulatedDevice::writeFrame(ImageView<const uint8_t> in, PixelFormat format,
                                  EmulatedFrameReport* report, uint64_t capture_stamp_ns) {
  EmulatedFrameReport local;
  EmulatedFrameReport& rep = report != nullptr ? *report : local;
  rep = EmulatedFrameReport();
  if (in.data == nullptr || in.width != width_ || in.height != height_) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "EmulatedDevice::writeFrame: input is not " + std::to_string(width_) + "x" +
                             std::to_string(height_));
  }
  if (stalled_) return Status::Ok();

  // Start of frame: register side effects, then the configuration for this frame.
  const uint32_t clear = readRegister(kRegErrorClear);
  if (clear != 0) {
    writeRegister(kRegErrorFlags, readRegister(kRegErrorFlags) & ~clear);
    writeRegister(kRegErrorClear, 0);
  }
  uint32_t control = readRegister(kRegControl);
  if ((control & kControlReset) != 0) {
    front_end_.reset();
    for (SegmentList& l : pending_) l.clear();
    control &= ~kControlReset;
    writeRegister(kRegControl, control);
  }
  latchConfiguration(&rep);
  if ((control & kControlEnable) == 0) return Status::Ok();

  Status st = front_end_.process(in, format, &frame_);
  if (!st.ok()) return st;
  // The list this buffer carries: the previous frame's in the segment fields (layout 0), or this
  // frame's after the pixel words (layout 1).
  const bool after_pixels = list_layout_ == ListLayout::kAfterPixels;
  const std::array<SegmentList, kNumDirections>& carried = after_pixels ? frame_.segments : pending_;
  if (after_pixels) {
    st = encodePixelWords(frame_, &words_);
    if (!st.ok()) return st;
    lists_.clear();
    std::vector<uint16_t> one;
    for (int d = 0; d < kNumDirections; ++d) {
      EncodeReport r;
      st = encodeDirectionList(frame_.segments[d], d, list_capacity_, &one, &r);
      if (!st.ok()) return st;
      list_starts_[d] = lists_.size();
      lists_.insert(lists_.end(), one.begin(), one.end());
      rep.encode.segments_written[d] = r.segments_written[d];
      rep.encode.segments_dropped[d] = r.segments_dropped[d];
    }
    list_starts_[kNumDirections] = lists_.size();
    rep.encode.list_words = lists_.size();
    applyListFaults(&rep);
  } else {
    st = encodeFrame(frame_, pending_, &words_, &rep.encode, record_format_);
    if (!st.ok()) return st;
    applyFaults(rep.encode.list_words, &rep);
  }

  const uint32_t last = readRegister(kRegLastIndex);
  const int index = last < static_cast<uint32_t>(buffers_) ? static_cast<int>((last + 1) % buffers_) : 0;
  const uint32_t counter = nextFrameCounter(readRegister(kRegFrameCounter));
  // Mark the buffer as being written before touching it, so a reader still holding it sees
  // isCurrent() == false.
  writeRegister(regBufferFrame(index), 0);
  uint64_t* dst = reinterpret_cast<uint64_t*>(ring_ + buffer_bytes_ * static_cast<std::size_t>(index));
  for (int y = 0; y < height_; ++y) {
    uint64_t* row = dst + static_cast<std::size_t>(y) * stride_words_;
    std::memcpy(row, words_.data() + static_cast<std::size_t>(y) * width_, sizeof(uint64_t) * width_);
    std::fill(row + width_, row + stride_words_, 0ull);
  }
  if (after_pixels) {
    // Region d: list d, 16-bit words little-endian (the host's order on x86 and ARM); the rest of
    // the region keeps what earlier frames left, as in the hardware.
    uint8_t* regions = reinterpret_cast<uint8_t*>(dst) + list_offset_bytes_;
    for (int d = 0; d < kNumDirections; ++d) {
      std::memcpy(regions + static_cast<std::size_t>(d) * region_bytes_, lists_.data() + list_starts_[d],
                  sizeof(uint16_t) * (list_starts_[d + 1] - list_starts_[d]));
    }
  }
  writeRegister(regBufferStampLo(index), static_cast<uint32_t>(capture_stamp_ns));
  writeRegister(regBufferStampHi(index), static_cast<uint32_t>(capture_stamp_ns >> 32));

  // Status of the carried list, then publication (register_map.h order).
  uint32_t errors = readRegister(kRegErrorFlags);
  for (int d = 0; d < kNumDirections; ++d) {
    const uint64_t ovf = static_cast<uint64_t>(carried[d].segment_overflow) + rep.encode.segments_dropped[d];
    const uint32_t overflow = static_cast<uint32_t>(std::min<uint64_t>(ovf, kStreamCounterMax));
    const uint32_t dropped = std::min(carried[d].dropped_pixels, kStreamCounterMax);
    writeRegister(regSegmentOverflow(d), overflow);
    writeRegister(regDroppedPixels(d), dropped);
    writeRegister(regSegmentCount(d), rep.encode.segments_written[d]);
    if (overflow != 0) errors |= kErrorSegmentOverflow;
    if (dropped != 0) errors |= kErrorDroppedPixels;
    if (rep.encode.segments_dropped[d] != 0) errors |= kErrorListTruncated;
  }
  writeRegister(kRegErrorFlags, errors);
  const uint64_t now = monotonicNs();
  writeRegister(kRegTimestampLo, static_cast<uint32_t>(now));
  writeRegister(kRegTimestampHi, static_cast<uint32_t>(now >> 32));
  writeRegister(regBufferFrame(index), counter);
  writeRegister(kRegLastIndex, static_cast<uint32_t>(index));
  writeRegister(kRegFrameCounter, counter);

  if (interrupt_fd_ >= 0 && (control & kControlIrqEnable) != 0) {
    ++interrupt_count_;
    // The reader may be slow or gone: a failed write is a lost interrupt, which the reader's
    // counter polling covers.
    ssize_t n = ::send(interrupt_fd_, &interrupt_count_, sizeof(interrupt_count_), MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n < 0 && errno == ENOTSOCK) n = ::write(interrupt_fd_, &interrupt_count_, sizeof(interrupt_count_));
    (void)n;
  }

  for (int d = 0; d < kNumDirections; ++d) pending_[d] = frame_.segments[d];
  rep.written = true;
  rep.index = index;
  rep.frame_counter = counter;
  return Status::Ok();
}

}  // namespace fpga
}  // namespace ravven_tag
