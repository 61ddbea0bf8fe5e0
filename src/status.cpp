// Status names for one-line error reports.
#include "ravven_tag/status.h"

namespace ravven_tag {

const char* statusCodeName(StatusCode code) {
  switch (code) {
    case StatusCode::kOk: return "ok";
    case StatusCode::kInvalidArgument: return "invalid argument";
    case StatusCode::kUnsupportedEncoding: return "unsupported encoding";
    case StatusCode::kImageTooSmall: return "image too small";
    case StatusCode::kImageTooLarge: return "image too large";
    case StatusCode::kCapacityExceeded: return "capacity exceeded";
    case StatusCode::kCorruptStream: return "corrupt stream";
    case StatusCode::kTimeout: return "timeout";
    case StatusCode::kIoError: return "i/o error";
    case StatusCode::kOutOfRange: return "out of range";
  }
  return "unknown";
}

std::string Status::toString() const {
  if (ok()) return "ok";
  return std::string(statusCodeName(code)) + ": " + message;
}

}  // namespace ravven_tag
