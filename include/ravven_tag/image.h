// Image views and owning images used between the front-end stages.
//
// A view is (pointer, width, height, stride); stride counts elements of T (for uint8_t that is
// bytes, as sensor_msgs/Image::step). Views never own memory, so a stage can write straight into a
// buffer that somebody else allocated (a ROS message, a VDMA frame buffer).
#pragma once

#include <cstddef>
#include <cstdint>
#include <algorithm>
#include <vector>

namespace ravven_tag {

// Size limits of the front end. The 11-bit coordinates of the segment stream (Table 7.1 format)
// bound the frame at 2048x2048; 8x8 is the smallest frame with a meaningful interior for the 3x3
// windows (Gaussian, gradient, Kirsch) and the segmenter.
constexpr int kMinImageSide = 8;
constexpr int kMaxImageWidth = 2048;
constexpr int kMaxImageHeight = 2048;

template <typename T>
struct ImageView {
  T* data = nullptr;
  int width = 0;
  int height = 0;
  std::ptrdiff_t stride = 0;  // elements of T between the starts of two rows

  ImageView() = default;
  ImageView(T* d, int w, int h, std::ptrdiff_t s) : data(d), width(w), height(h), stride(s) {}
  // A view of mutable data converts to a view of const data.
  template <typename U>
  ImageView(const ImageView<U>& o) : data(o.data), width(o.width), height(o.height), stride(o.stride) {}

  bool empty() const { return data == nullptr || width <= 0 || height <= 0; }
  T* row(int y) const { return data + static_cast<std::ptrdiff_t>(y) * stride; }
  T& at(int x, int y) const { return row(y)[x]; }
};

// Owning, densely packed image. resize() keeps the allocation when it is large enough, so a
// stage that runs frame after frame allocates once.
template <typename T>
class Image {
 public:
  Image() = default;
  Image(int w, int h, T fill = T()) { resize(w, h, fill); }

  void resize(int w, int h) {
    width_ = w;
    height_ = h;
    buffer_.resize(static_cast<std::size_t>(w) * static_cast<std::size_t>(h));
  }
  void resize(int w, int h, T fill) {
    resize(w, h);
    std::fill(buffer_.begin(), buffer_.end(), fill);
  }

  int width() const { return width_; }
  int height() const { return height_; }
  T* data() { return buffer_.data(); }
  const T* data() const { return buffer_.data(); }
  T& at(int x, int y) { return buffer_[static_cast<std::size_t>(y) * width_ + x]; }
  const T& at(int x, int y) const { return buffer_[static_cast<std::size_t>(y) * width_ + x]; }

  ImageView<T> view() { return ImageView<T>(buffer_.data(), width_, height_, width_); }
  ImageView<const T> view() const { return ImageView<const T>(buffer_.data(), width_, height_, width_); }
  ImageView<const T> cview() const { return view(); }

 private:
  std::vector<T> buffer_;
  int width_ = 0;
  int height_ = 0;
};

}  // namespace ravven_tag
