// Image<T> (owning, contiguous) and ImageView<T> (non-owning, with a row stride).
//
// Images are row-major; pixel (x, y) is column x, row y. Depth images are float metres with
// 0 = invalid. Storage is 64-byte aligned so row loops vectorise. See image_cv.h for zero-copy
// interop with cv::Mat.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <new>
#include <type_traits>

#include "ff/core/error.h"

namespace ff {

/// 8-bit RGB pixel (byte order r, g, b as in PNG).
struct Rgb8 {
  uint8_t r = 0, g = 0, b = 0;
};

/// Non-owning view of a 2-D array of T. `stride` counts elements between row starts.
template <typename T>
class ImageView {
 public:
  ImageView() = default;
  ImageView(T* data, int width, int height, std::ptrdiff_t stride)
      : data_(data), width_(width), height_(height), stride_(stride) {}
  ImageView(T* data, int width, int height) : ImageView(data, width, height, width) {}
  /// A view of T is also a view of const T.
  template <typename U, typename = std::enable_if_t<std::is_same_v<const U, T>>>
  ImageView(const ImageView<U>& other)  // NOLINT(google-explicit-constructor)
      : ImageView(other.data(), other.width(), other.height(), other.stride()) {}

  int width() const { return width_; }
  int height() const { return height_; }
  std::ptrdiff_t stride() const { return stride_; }
  bool empty() const { return width_ == 0 || height_ == 0; }
  std::size_t size() const { return static_cast<std::size_t>(width_) * height_; }
  T* data() const { return data_; }
  T* row(int y) const { return data_ + y * stride_; }
  T& operator()(int x, int y) const { return data_[y * stride_ + x]; }
  bool contains(int x, int y) const { return x >= 0 && y >= 0 && x < width_ && y < height_; }
  bool is_contiguous() const { return stride_ == width_; }

  /// A sub-rectangle sharing the same memory.
  ImageView sub(int x, int y, int w, int h) const {
    FF_CHECK(x >= 0 && y >= 0 && w >= 0 && h >= 0 && x + w <= width_ && y + h <= height_,
             "ImageView::sub: rectangle out of bounds");
    return ImageView(data_ + y * stride_ + x, w, h, stride_);
  }

  void fill(const T& v) const {
    for (int y = 0; y < height_; ++y) {
      T* r = row(y);
      for (int x = 0; x < width_; ++x) r[x] = v;
    }
  }

 private:
  T* data_ = nullptr;
  int width_ = 0;
  int height_ = 0;
  std::ptrdiff_t stride_ = 0;
};

/// Owning image with contiguous, 64-byte aligned rows. Copy deep-copies; `resize` keeps the
/// allocation when the element count does not grow (so per-frame reuse never allocates).
template <typename T>
class Image {
  // Pixels are plain values (scalars, Rgb8, fixed-size Eigen vectors): no destructor runs.
  static_assert(std::is_trivially_destructible_v<T>, "Image<T> holds plain pixel types");

 public:
  Image() = default;
  Image(int width, int height) { resize(width, height); }
  Image(int width, int height, const T& value) {
    resize(width, height);
    fill(value);
  }
  Image(const Image& other) { *this = other; }
  Image(Image&& other) noexcept { swap(other); }
  Image& operator=(const Image& other) {
    if (this != &other) {
      resize(other.width_, other.height_);
      if (size() > 0) std::copy_n(other.data_.get(), size(), data_.get());
    }
    return *this;
  }
  Image& operator=(Image&& other) noexcept {
    swap(other);
    return *this;
  }

  void swap(Image& o) noexcept {
    std::swap(data_, o.data_);
    std::swap(width_, o.width_);
    std::swap(height_, o.height_);
    std::swap(capacity_, o.capacity_);
  }

  /// Sets the size; contents are unspecified afterwards unless the size is unchanged.
  void resize(int width, int height) {
    FF_CHECK(width >= 0 && height >= 0, "Image: negative size ", width, "x", height);
    const std::size_t n = static_cast<std::size_t>(width) * height;
    if (n > capacity_) {
      const std::size_t bytes = ((n * sizeof(T) + 63) / 64) * 64;
      void* p = std::aligned_alloc(64, bytes);
      if (p == nullptr) throw std::bad_alloc();
      data_.reset(static_cast<T*>(p));
      capacity_ = n;
    }
    width_ = width;
    height_ = height;
  }

  int width() const { return width_; }
  int height() const { return height_; }
  std::ptrdiff_t stride() const { return width_; }
  bool empty() const { return width_ == 0 || height_ == 0; }
  std::size_t size() const { return static_cast<std::size_t>(width_) * height_; }
  T* data() { return data_.get(); }
  const T* data() const { return data_.get(); }
  T* row(int y) { return data_.get() + static_cast<std::ptrdiff_t>(y) * width_; }
  const T* row(int y) const { return data_.get() + static_cast<std::ptrdiff_t>(y) * width_; }
  T& operator()(int x, int y) { return data_.get()[static_cast<std::ptrdiff_t>(y) * width_ + x]; }
  const T& operator()(int x, int y) const {
    return data_.get()[static_cast<std::ptrdiff_t>(y) * width_ + x];
  }
  bool contains(int x, int y) const { return x >= 0 && y >= 0 && x < width_ && y < height_; }
  void fill(const T& v) {
    T* p = data();
    for (std::size_t i = 0, n = size(); i < n; ++i) p[i] = v;
  }

  ImageView<T> view() { return ImageView<T>(data(), width_, height_, width_); }
  ImageView<const T> view() const { return ImageView<const T>(data(), width_, height_, width_); }
  operator ImageView<T>() { return view(); }              // NOLINT(google-explicit-constructor)
  operator ImageView<const T>() const { return view(); }  // NOLINT(google-explicit-constructor)

 private:
  struct FreeDeleter {
    void operator()(T* p) const { std::free(p); }
  };
  std::unique_ptr<T, FreeDeleter> data_;
  int width_ = 0;
  int height_ = 0;
  std::size_t capacity_ = 0;
};

/// Copies a view into an owning image (deep copy).
template <typename T>
Image<std::remove_const_t<T>> Clone(ImageView<T> v) {
  Image<std::remove_const_t<T>> out(v.width(), v.height());
  for (int y = 0; y < v.height(); ++y) {
    const T* src = v.row(y);
    auto* dst = out.row(y);
    for (int x = 0; x < v.width(); ++x) dst[x] = src[x];
  }
  return out;
}

}  // namespace ff
