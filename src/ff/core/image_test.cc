#include "ff/core/image.h"

#include <gtest/gtest.h>

#include "ff/core/image_cv.h"

namespace ff {
namespace {

TEST(Image, ResizeReusesAllocation) {
  Image<float> img(64, 48);
  const float* p = img.data();
  img.resize(32, 24);
  EXPECT_EQ(img.data(), p);
  img.resize(64, 48);
  EXPECT_EQ(img.data(), p);
  EXPECT_EQ(reinterpret_cast<std::uintptr_t>(p) % 64, 0u);
}

TEST(Image, CopyIsDeepAndViewSeesWrites) {
  Image<uint16_t> a(4, 3, 7);
  Image<uint16_t> b = a;
  b(1, 1) = 9;
  EXPECT_EQ(a(1, 1), 7);
  ImageView<uint16_t> v = a.view();
  v(2, 2) = 5;
  EXPECT_EQ(a(2, 2), 5);
  ImageView<uint16_t> s = v.sub(1, 1, 2, 2);
  EXPECT_EQ(s(1, 1), 5);
  EXPECT_EQ(s.stride(), 4);
  EXPECT_THROW(v.sub(3, 0, 2, 1), Error);
}

TEST(Image, CvMatInteropIsZeroCopy) {
  Image<float> img(8, 6, 1.5f);
  cv::Mat m = ToMat(img);
  EXPECT_EQ(m.data, reinterpret_cast<uchar*>(img.data()));
  m.at<float>(2, 3) = 4.0f;  // row 2, column 3
  EXPECT_FLOAT_EQ(img(3, 2), 4.0f);

  cv::Mat rgb(5, 7, CV_8UC3, cv::Scalar(1, 2, 3));
  ImageView<Rgb8> v = FromMat<Rgb8>(rgb);
  EXPECT_EQ(v.width(), 7);
  EXPECT_EQ(v(6, 4).b, 3);
  v(0, 0).r = 42;
  EXPECT_EQ(rgb.at<cv::Vec3b>(0, 0)[0], 42);
  cv::Mat roi = cv::Mat(10, 10, CV_32FC1, cv::Scalar(0))(cv::Rect(2, 2, 4, 4));
  ImageView<float> rv = FromMat<float>(roi);
  EXPECT_EQ(rv.stride(), 10);
  EXPECT_THROW(FromMat<float>(rgb), Error);
}

}  // namespace
}  // namespace ff
