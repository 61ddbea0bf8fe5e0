// Status values returned by every core function (the core never throws, logs or aborts).
#pragma once

#include <string>
#include <utility>

namespace ravven_tag {

enum class StatusCode {
  kOk = 0,
  kInvalidArgument,      // null pointer, mismatched sizes, bad option value
  kUnsupportedEncoding,  // pixel format the stage does not take
  kImageTooSmall,        // below kMinImageSide in either dimension
  kImageTooLarge,        // above kMaxImageWidth / kMaxImageHeight
  kCapacityExceeded,     // an output buffer (e.g. the segment field of a frame) is too small
  kCorruptStream,        // a stream failed its structure or check word
  kTimeout,              // nothing arrived before a deadline (e.g. a stalled frame stream)
  kIoError,              // an operating-system call failed (open, mmap, read, poll)
  kOutOfRange,           // an access outside a configured window (register page, /dev/mem range)
};

const char* statusCodeName(StatusCode code);

struct Status {
  StatusCode code = StatusCode::kOk;
  std::string message;

  bool ok() const { return code == StatusCode::kOk; }
  static Status Ok() { return Status{}; }
  static Status Error(StatusCode c, std::string msg) { return Status{c, std::move(msg)}; }
  // "kind: message", for one-line error reports.
  std::string toString() const;
};

}  // namespace ravven_tag
