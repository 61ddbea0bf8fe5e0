// Reads a fuzzer's bytes as the fields a harness needs: integers, flags and the rest as data.
// Past the end every read gives 0 (false, empty), so each input means one thing.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <unistd.h>
#include <string>
#include <vector>

namespace ravven_tag {
namespace fuzz {

class FuzzInput {
 public:
  FuzzInput(const uint8_t* data, std::size_t size) : data_(data), size_(size) {}

  std::size_t remaining() const { return size_ - pos_; }
  const uint8_t* rest() const { return data_ + pos_; }

  uint8_t u8() { return pos_ < size_ ? data_[pos_++] : 0; }
  uint16_t u16() { return static_cast<uint16_t>(u8() | (u8() << 8)); }
  uint32_t u32() { return static_cast<uint32_t>(u16()) | (static_cast<uint32_t>(u16()) << 16); }
  uint64_t u64() { return static_cast<uint64_t>(u32()) | (static_cast<uint64_t>(u32()) << 32); }
  bool flag() { return (u8() & 1) != 0; }
  // lo .. hi inclusive (hi >= lo), from one or two bytes.
  int range(int lo, int hi) {
    const uint32_t span = static_cast<uint32_t>(hi - lo) + 1u;
    const uint32_t v = span <= 256 ? u8() : u16();
    return lo + static_cast<int>(v % span);
  }
  // A double that is usually ordinary: one byte picks a special value (0, negative, NaN, inf,
  // huge, tiny) or a value in [lo, hi] from two more bytes.
  double real(double lo, double hi) {
    const uint8_t kind = u8();
    switch (kind) {
      case 0: return 0.0;
      case 1: return -1.0;
      case 2: return __builtin_nan("");
      case 3: return __builtin_inf();
      case 4: return -__builtin_inf();
      case 5: return 1e300;
      case 6: return 1e-300;
      default: return lo + (hi - lo) * (u16() / 65535.0);
    }
  }
  // n bytes (fewer at the end).
  std::vector<uint8_t> bytes(std::size_t n) {
    n = n < remaining() ? n : remaining();
    std::vector<uint8_t> out(data_ + pos_, data_ + pos_ + n);
    pos_ += n;
    return out;
  }
  std::string restAsString() {
    std::string s(reinterpret_cast<const char*>(rest()), remaining());
    pos_ = size_;
    return s;
  }

 private:
  const uint8_t* data_;
  std::size_t size_;
  std::size_t pos_ = 0;
};

// Where a harness writes its scratch file: /dev/shm (memory) when it is writable, else /tmp.
inline std::string scratchDir() { return ::access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp"; }

// Fills n bytes by repeating `data` (zeros when it is empty): a frame of any declared size from a
// short input.
inline void tile(const uint8_t* data, std::size_t size, uint8_t* out, std::size_t n) {
  if (n == 0) return;
  if (size == 0) {
    std::memset(out, 0, n);
    return;
  }
  for (std::size_t i = 0; i < n; i += size) std::memcpy(out + i, data, n - i < size ? n - i : size);
}

}  // namespace fuzz
}  // namespace ravven_tag
