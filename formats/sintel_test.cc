#include "formats/sintel.h"

#include "formats/test_util.h"

#include <gtest/gtest.h>

#include <cstring>

namespace panconvert {
namespace {

using testing::ExpectFileError;

TEST(SintelDepth, RoundTripBitExact) {
  cv::Mat depth(3, 5, CV_32FC1);
  for (int i = 0; i < 15; ++i)
    depth.at<float>(i / 5, i % 5) = 0.125f * i + 1.0f;
  const Bytes bytes = EncodeSintelDepth(depth);
  EXPECT_EQ(bytes.size(), 12u + 60u);
  const cv::Mat back = ReadSintelDepth(bytes, "d.dpt");
  EXPECT_EQ(std::memcmp(back.data, depth.data, 60), 0);
  EXPECT_EQ(EncodeSintelDepth(back), bytes);
}

TEST(SintelDepth, Errors) {
  const Bytes good =
      EncodeSintelDepth(cv::Mat(4, 4, CV_32FC1, cv::Scalar(2.0)));
  ExpectFileError(
      [&] { ReadSintelDepth(Bytes{}, "e.dpt"); }, "e.dpt", "empty file");
  for (size_t n : {size_t{2}, size_t{6}, size_t{11}, good.size() - 1}) {
    const Bytes b(good.begin(), good.begin() + n);
    ExpectFileError([&] { ReadSintelDepth(b, "t.dpt"); }, "t.dpt", "truncated");
  }
  Bytes magic = good;
  magic[0] ^= 1;
  ExpectFileError(
      [&] { ReadSintelDepth(magic, "m.dpt"); }, "m.dpt", "bad magic");
  Bytes swapped = good;
  std::reverse(swapped.begin(), swapped.begin() + 4);
  ExpectFileError(
      [&] { ReadSintelDepth(swapped, "s.dpt"); }, "s.dpt", "byte order");
  Bytes absurd = good;
  const int32_t huge = 1 << 30;
  std::memcpy(&absurd[4], &huge, 4);
  ExpectFileError(
      [&] { ReadSintelDepth(absurd, "a.dpt"); }, "a.dpt", "outside 1..");
}

TEST(SintelCamera, RoundTripAndErrors) {
  SintelCamera cam;
  cam.K << 1120, 0, 511.5, 0, 1120, 217.5, 0, 0, 1;
  cam.cam_from_world << 1, 0, 0, 0.5, 0, 0, -1, 1.25, 0, 1, 0, -3;
  const Bytes bytes = EncodeSintelCamera(cam);
  EXPECT_EQ(bytes.size(), 172u);
  const SintelCamera back = ReadSintelCamera(bytes, "c.cam");
  EXPECT_EQ(back.K, cam.K);
  EXPECT_EQ(back.cam_from_world, cam.cam_from_world);
  EXPECT_EQ(EncodeSintelCamera(back), bytes);
  const Bytes cut(bytes.begin(), bytes.begin() + 100);
  ExpectFileError(
      [&] { ReadSintelCamera(cut, "t.cam"); }, "t.cam", "truncated");
  Bytes nan = bytes;
  std::memset(&nan[4], 0xff, 8);
  ExpectFileError(
      [&] { ReadSintelCamera(nan, "n.cam"); }, "n.cam", "non-finite");
  ExpectFileError([&] { ReadSintelCamera(testing::TestDir() / "x.cam"); },
                  "x.cam",
                  "no such file");
}

}  // namespace
}  // namespace panconvert
