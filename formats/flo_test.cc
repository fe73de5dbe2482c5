#include "formats/flo.h"

#include "formats/test_util.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>

namespace panconvert {
namespace {

using testing::ExpectFileError;

FlowField MakeFlow(int w, int h) {
  FlowField f;
  f.flow.create(h, w, CV_32FC2);
  f.valid.create(h, w, CV_8UC1);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      f.flow.at<cv::Vec2f>(y, x) =
          cv::Vec2f(0.37f * x - 1.5f, -0.11f * y + 0.25f);
      f.valid.at<uint8_t>(y, x) = (x + y) % 5 == 0 ? kInvalid : kValid;
      if ((x + y) % 5 == 0) f.flow.at<cv::Vec2f>(y, x) = cv::Vec2f(0.f, 0.f);
    }
  }
  return f;
}

bool SameBits(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() &&
         std::memcmp(a.data, b.data, a.total() * a.elemSize()) == 0;
}

TEST(Flo, RoundTripBitExact) {
  const FlowField flow = MakeFlow(7, 5);
  const Bytes bytes = EncodeFlo(flow);
  ASSERT_EQ(bytes.size(), 12u + 8u * 35u);
  const FlowField back = ReadFlo(bytes, "mem.flo");
  EXPECT_TRUE(SameBits(flow.flow, back.flow));
  EXPECT_TRUE(SameBits(flow.valid, back.valid));
  EXPECT_EQ(EncodeFlo(back), bytes);
}

TEST(Flo, RoundTripThroughFile) {
  const auto path = testing::TestDir() / "a.flo";
  const FlowField flow = MakeFlow(3, 4);
  WriteFlo(path, flow);
  const FlowField back = ReadFlo(path);
  EXPECT_TRUE(SameBits(flow.flow, back.flow));
}

TEST(Flo, UnknownAndNanAreInvalid) {
  FlowField flow = MakeFlow(2, 1);
  flow.valid.setTo(kValid);
  Bytes bytes = EncodeFlo(flow);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(&bytes[12], &nan, 4);  // pixel 0: u = NaN
  const float big = 1.5e9f;
  std::memcpy(&bytes[12 + 12], &big, 4);  // pixel 1: v = 1.5e9
  const FlowField back = ReadFlo(bytes, "x.flo");
  EXPECT_EQ(back.valid.at<uint8_t>(0, 0), kInvalid);
  EXPECT_EQ(back.valid.at<uint8_t>(0, 1), kInvalid);
  EXPECT_EQ(back.flow.at<cv::Vec2f>(0, 0), cv::Vec2f(0.f, 0.f));
  EXPECT_EQ(back.flow.at<cv::Vec2f>(0, 1), cv::Vec2f(0.f, 0.f));
}

TEST(Flo, Errors) {
  const Bytes good = EncodeFlo(MakeFlow(4, 3));
  ExpectFileError([&] { ReadFlo(Bytes{}, "e.flo"); }, "e.flo", "empty file");
  for (size_t cut : {size_t{1},
                     size_t{4},
                     size_t{8},
                     size_t{11},
                     size_t{12},
                     good.size() / 2,
                     good.size() - 1}) {
    const Bytes b(good.begin(), good.begin() + cut);
    ExpectFileError([&] { ReadFlo(b, "t.flo"); }, "t.flo", "truncated");
  }
  Bytes trailing = good;
  trailing.push_back(0);
  ExpectFileError(
      [&] { ReadFlo(trailing, "t.flo"); }, "t.flo", "trailing data");
  Bytes magic = good;
  magic[0] ^= 0xff;
  ExpectFileError([&] { ReadFlo(magic, "m.flo"); }, "m.flo", "bad magic");
  Bytes swapped = good;
  std::reverse(swapped.begin(), swapped.begin() + 4);
  ExpectFileError([&] { ReadFlo(swapped, "s.flo"); }, "s.flo", "byte order");
  Bytes absurd = good;
  const int32_t huge = 1000000000;
  std::memcpy(&absurd[4], &huge, 4);
  std::memcpy(&absurd[8], &huge, 4);
  ExpectFileError(
      [&] { ReadFlo(absurd, "a.flo"); }, "a.flo", "1000000000x1000000000");
  Bytes negative = good;
  const int32_t minus = -4;
  std::memcpy(&negative[4], &minus, 4);
  ExpectFileError([&] { ReadFlo(negative, "n.flo"); }, "n.flo", "outside 1..");
  const auto dir = testing::TestDir();
  ExpectFileError(
      [&] { ReadFlo(dir / "missing.flo"); }, "missing.flo", "no such file");
  ExpectFileError(
      [&] { ReadFlo(dir); }, dir.filename().string(), "is a directory");
}

// Facts below were derived independently with python3 + numpy
// (np.frombuffer of the payload after the 12-byte header) on the same files.
TEST(Flo, RealFlyingChairs) {
  PANCONVERT_REAL_SAMPLE(path, "flyingchairs/0000000-gt.flo");
  const FlowField f = ReadFlo(path);
  EXPECT_EQ(f.width(), 512);
  EXPECT_EQ(f.height(), 384);
  EXPECT_EQ(cv::countNonZero(f.valid), 512 * 384);
  EXPECT_EQ(f.flow.at<cv::Vec2f>(0, 0), cv::Vec2f(-19.5f, 13.75f));
  EXPECT_EQ(f.flow.at<cv::Vec2f>(100, 200), cv::Vec2f(-0.59375f, -1.34375f));
  double lo, hi;
  cv::Mat u;
  cv::extractChannel(f.flow, u, 0);
  cv::minMaxLoc(u, &lo, &hi);
  EXPECT_EQ(lo, -75.65625);
  EXPECT_EQ(hi, 38.03125);
}

TEST(Flo, RealMiddleburyUnknownPixels) {
  PANCONVERT_REAL_SAMPLE(path, "middlebury_flow/flow_gt.flo");
  const FlowField f = ReadFlo(path);
  EXPECT_EQ(f.width(), 584);
  EXPECT_EQ(f.height(), 388);
  // numpy: ((|u| > 1e9) | (|v| > 1e9)).sum() == 3622; the sentinel stored is
  // 1666666752.0 (not 1e10), e.g. at pixel (0, 0).
  EXPECT_EQ(584 * 388 - cv::countNonZero(f.valid), 3622);
  EXPECT_EQ(f.valid.at<uint8_t>(0, 0), kInvalid);
  EXPECT_EQ(f.flow.at<cv::Vec2f>(0, 0), cv::Vec2f(0.f, 0.f));
  EXPECT_FLOAT_EQ(f.flow.at<cv::Vec2f>(100, 200)[0], 0.5310311913490295f);
  EXPECT_FLOAT_EQ(f.flow.at<cv::Vec2f>(100, 200)[1], -0.6516469120979309f);
}

TEST(Flo, RealSintelAndFixtures) {
  PANCONVERT_REAL_SAMPLE(sintel, "sintel/flow/frame_0001.flo");
  const FlowField s = ReadFlo(sintel);
  EXPECT_EQ(s.width(), 1024);
  EXPECT_EQ(s.height(), 436);
  EXPECT_EQ(cv::countNonZero(s.valid), 1024 * 436);
  EXPECT_FLOAT_EQ(s.flow.at<cv::Vec2f>(0, 0)[0], -1.7860807180404663f);
  EXPECT_FLOAT_EQ(s.flow.at<cv::Vec2f>(100, 200)[0], -4.902904510498047f);
  // Bytes re-encode identically: the file holds no unknown pixels.
  const Bytes bytes = ReadFileBytes(sintel);
  EXPECT_EQ(EncodeFlo(s), bytes);
  PANCONVERT_REAL_SAMPLE(chairs, "flyingchairs_mmflow_fixture/00001_flow.flo");
  const FlowField c = ReadFlo(chairs);
  EXPECT_EQ(c.width(), 50);
  EXPECT_FLOAT_EQ(c.flow.at<cv::Vec2f>(0, 0)[0], -8.693273544311523f);
  EXPECT_FLOAT_EQ(c.flow.at<cv::Vec2f>(0, 0)[1], -7.0224833488464355f);
}

}  // namespace
}  // namespace panconvert
