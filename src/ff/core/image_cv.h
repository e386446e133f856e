// Zero-copy interop between ff::ImageView / ff::Image and cv::Mat.
//
// `ToMat` wraps Freeform memory in a cv::Mat header (no copy, the Mat must not outlive the
// image); `FromMat` wraps a cv::Mat's memory in an ImageView after checking its type.
#pragma once

#include <opencv2/core.hpp>

#include "ff/core/image.h"

namespace ff {

template <typename T>
struct CvType;
template <> struct CvType<uint8_t> { static constexpr int value = CV_8UC1; };
template <> struct CvType<uint16_t> { static constexpr int value = CV_16UC1; };
template <> struct CvType<int16_t> { static constexpr int value = CV_16SC1; };
template <> struct CvType<int32_t> { static constexpr int value = CV_32SC1; };
template <> struct CvType<float> { static constexpr int value = CV_32FC1; };
template <> struct CvType<double> { static constexpr int value = CV_64FC1; };
template <> struct CvType<Rgb8> { static constexpr int value = CV_8UC3; };

/// A cv::Mat header over the view's memory (no copy). Rgb8 maps to CV_8UC3 in r,g,b order.
template <typename T>
cv::Mat ToMat(ImageView<T> v) {
  using U = std::remove_const_t<T>;
  return cv::Mat(v.height(), v.width(), CvType<U>::value, const_cast<U*>(v.data()),
                 static_cast<std::size_t>(v.stride()) * sizeof(U));
}
template <typename T>
cv::Mat ToMat(Image<T>& img) { return ToMat(img.view()); }
template <typename T>
cv::Mat ToMat(const Image<T>& img) { return ToMat(img.view()); }

/// An ImageView over a cv::Mat's memory (no copy). Throws ff::Error on a type mismatch.
template <typename T>
ImageView<T> FromMat(const cv::Mat& m) {
  using U = std::remove_const_t<T>;
  FF_CHECK(m.type() == CvType<U>::value, "FromMat: cv::Mat type ", m.type(), " does not match ",
           CvType<U>::value);
  FF_CHECK(m.step[0] % sizeof(U) == 0, "FromMat: row step not a multiple of the pixel size");
  return ImageView<T>(reinterpret_cast<U*>(m.data), m.cols, m.rows,
                      static_cast<std::ptrdiff_t>(m.step[0] / sizeof(U)));
}

}  // namespace ff
