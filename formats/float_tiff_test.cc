#include "formats/float_tiff.h"

#include "formats/file_error.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <vector>

namespace panconvert {
namespace {

Bytes EncodeTiff(const cv::Mat& image) {
  std::vector<uchar> tiff;
  cv::imencode(".tiff", image, tiff, {cv::IMWRITE_TIFF_COMPRESSION, 1});
  return Bytes(tiff.begin(), tiff.end());
}

TEST(Float32Tiff, ReadsSizeAndValues) {
  cv::Mat image(3, 5, CV_32FC1);
  for (int i = 0; i < 15; ++i) image.at<float>(i / 5, i % 5) = 0.5f * i - 2;
  const Bytes bytes = EncodeTiff(image);
  EXPECT_EQ(Float32TiffSize(bytes, "d.tiff"), cv::Size(5, 3));
  const cv::Mat back = DecodeFloat32Tiff(bytes, "d.tiff", cv::Size(5, 3));
  ASSERT_EQ(back.type(), CV_32FC1);
  EXPECT_EQ(cv::norm(back, image, cv::NORM_INF), 0.0);
}

TEST(Float32Tiff, RejectsOtherSampleTypesTruncationAndGarbage) {
  EXPECT_THROW(Float32TiffSize(EncodeTiff(cv::Mat(4, 4, CV_8UC1)), "u8.tiff"),
               FileError);
  Bytes cut = EncodeTiff(cv::Mat(64, 64, CV_32FC1, cv::Scalar(1.0f)));
  cut.resize(cut.size() / 2);
  EXPECT_THROW(Float32TiffSize(cut, "cut.tiff"), FileError);
  EXPECT_THROW(
      Float32TiffSize(Bytes{'n', 'o', 't', 'a', 't', 'i', 'f', 'f'}, "x.tiff"),
      FileError);
  const Bytes good = EncodeTiff(cv::Mat(4, 4, CV_32FC1, cv::Scalar(1.0f)));
  EXPECT_THROW(DecodeFloat32Tiff(good, "d.tiff", cv::Size(8, 4)), FileError);
}

}  // namespace
}  // namespace panconvert
