#include "formats/pfm.h"

#include "formats/test_util.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>

namespace panconvert {
namespace {

using testing::ExpectFileError;

cv::Mat Ramp(int w, int h, int channels) {
  cv::Mat m(h, w, CV_MAKETYPE(CV_32F, channels));
  float* p = m.ptr<float>();
  for (size_t i = 0; i < m.total() * channels; ++i) p[i] = 0.5f * i - 3.25f;
  return m;
}

bool SameBits(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() &&
         std::memcmp(a.data, b.data, a.total() * a.elemSize()) == 0;
}

TEST(Pfm, RoundTripBothByteOrdersBitExact) {
  for (int channels : {1, 3}) {
    for (PfmByteOrder order :
         {PfmByteOrder::kLittleEndian, PfmByteOrder::kBigEndian}) {
      const cv::Mat image = Ramp(5, 3, channels);
      const Bytes bytes = EncodePfm(image, order);
      const PfmImage back = ReadPfm(bytes, "x.pfm");
      EXPECT_TRUE(SameBits(image, back.data));
      EXPECT_EQ(back.header.byte_order, order);
      EXPECT_EQ(EncodePfm(back.data, order), bytes);
    }
  }
}

TEST(Pfm, RowsAreStoredBottomUp) {
  cv::Mat image(2, 1, CV_32FC1);
  image.at<float>(0, 0) = 1.0f;  // top row
  image.at<float>(1, 0) = 2.0f;
  const Bytes bytes = EncodePfm(image);
  float first;
  std::memcpy(&first, bytes.data() + bytes.size() - 8, 4);
  EXPECT_EQ(first, 2.0f);  // the first stored row is the bottom row
}

TEST(Pfm, FlowFromThreeChannels) {
  cv::Mat image(1, 3, CV_32FC3, cv::Scalar(0, 0, 0));
  image.at<cv::Vec3f>(0, 0) = cv::Vec3f(1.5f, -2.0f, 0.0f);
  image.at<cv::Vec3f>(0, 1) =
      cv::Vec3f(std::numeric_limits<float>::quiet_NaN(), 1, 0);
  image.at<cv::Vec3f>(0, 2) =
      cv::Vec3f(std::numeric_limits<float>::infinity(), 1, 0);
  const FlowField flow = PfmToFlow(ReadPfm(EncodePfm(image), "f.pfm"), "f.pfm");
  EXPECT_EQ(flow.flow.at<cv::Vec2f>(0, 0), cv::Vec2f(1.5f, -2.0f));
  EXPECT_EQ(flow.valid.at<uint8_t>(0, 0), kValid);
  EXPECT_EQ(flow.valid.at<uint8_t>(0, 1), kInvalid);
  EXPECT_EQ(flow.valid.at<uint8_t>(0, 2), kInvalid);
  EXPECT_EQ(flow.flow.at<cv::Vec2f>(0, 1), cv::Vec2f(0.f, 0.f));
  // A 2-channel flow is written with a zero third channel.
  const PfmImage three = ReadPfm(EncodePfm(flow.flow), "g.pfm");
  EXPECT_EQ(three.data.channels(), 3);
  EXPECT_EQ(three.data.at<cv::Vec3f>(0, 0)[2], 0.0f);
  ExpectFileError(
      [&] { PfmToFlow(ReadPfm(EncodePfm(Ramp(2, 2, 1)), "d.pfm"), "d.pfm"); },
      "d.pfm",
      "3-channel");
}

TEST(Pfm, OnePassFlowDecodeMatchesImageThenFlow) {
  // Random values with NaN / inf scattered in u or v, both byte orders, an
  // odd width: the fused decoder gives the same bits as ReadPfm + PfmToFlow.
  cv::Mat image(7, 13, CV_32FC3);
  cv::RNG rng(11);
  rng.fill(image, cv::RNG::UNIFORM, -300.0, 300.0);
  image.at<cv::Vec3f>(0, 0)[0] = std::numeric_limits<float>::quiet_NaN();
  image.at<cv::Vec3f>(3, 12)[1] = std::numeric_limits<float>::infinity();
  image.at<cv::Vec3f>(6, 5)[2] = std::numeric_limits<float>::quiet_NaN();
  // Pixels at several positions of a row, in u and in v, with
  // NaN, +-inf, -0.0 (kept as is) and the largest finite value.
  const float specials[] = {std::numeric_limits<float>::quiet_NaN(),
                            std::numeric_limits<float>::infinity(),
                            -std::numeric_limits<float>::infinity(),
                            -0.0f,
                            std::numeric_limits<float>::max()};
  for (int k = 0; k < 8; ++k) {
    image.at<cv::Vec3f>(1 + k % 5, 4 + k % 4)[k / 4] = specials[k % 5];
  }
  image.at<cv::Vec3f>(5, 1)[1] = -0.0f;
  for (const PfmByteOrder order :
       {PfmByteOrder::kLittleEndian, PfmByteOrder::kBigEndian}) {
    const Bytes bytes = EncodePfm(image, order);
    const FlowField fused = DecodePfmFlow(bytes, "f.pfm");
    const FlowField staged = PfmToFlow(ReadPfm(bytes, "f.pfm"), "f.pfm");
    ASSERT_EQ(fused.flow.size(), staged.flow.size());
    EXPECT_EQ(std::memcmp(fused.flow.data,
                          staged.flow.data,
                          fused.flow.total() * fused.flow.elemSize()),
              0);
    EXPECT_EQ(cv::norm(fused.valid, staged.valid, cv::NORM_INF), 0.0);
    EXPECT_EQ(fused.valid.at<uint8_t>(0, 0), kInvalid);
    EXPECT_EQ(fused.valid.at<uint8_t>(3, 12), kInvalid);
    EXPECT_EQ(fused.valid.at<uint8_t>(6, 5), kValid);  // third channel
    // Bottom-up rows: image row 0 is the file's last row.
    EXPECT_EQ(
        fused.flow.at<cv::Vec2f>(1, 2),
        cv::Vec2f(image.at<cv::Vec3f>(1, 2)[0], image.at<cv::Vec3f>(1, 2)[1]));
  }
  ExpectFileError([&] { DecodePfmFlow(EncodePfm(Ramp(2, 2, 1)), "d.pfm"); },
                  "d.pfm",
                  "3-channel");
  const Bytes good = EncodePfm(Ramp(4, 3, 3));
  const Bytes cut(good.begin(), good.end() - 1);
  ExpectFileError([&] { DecodePfmFlow(cut, "t.pfm"); }, "t.pfm", "truncated");
}

TEST(Pfm, ReadFileBytesIntoReusesTheBuffer) {
  const std::filesystem::path dir = testing::TestDir();
  const Bytes big = EncodePfm(Ramp(40, 30, 3));
  const Bytes small = EncodePfm(Ramp(4, 3, 3));
  WriteFileBytes(dir / "big.pfm", big);
  WriteFileBytes(dir / "small.pfm", small);
  Bytes buffer;
  ReadFileBytesInto(dir / "big.pfm", &buffer);
  EXPECT_EQ(buffer, big);
  const uint8_t* storage = buffer.data();
  ReadFileBytesInto(dir / "small.pfm", &buffer);
  EXPECT_EQ(buffer, small);
  EXPECT_EQ(buffer.data(), storage);  // shrinking keeps the allocation
  ReadFileBytesInto(dir / "big.pfm", &buffer);
  EXPECT_EQ(buffer, big);
  ExpectFileError([&] { ReadFileBytesInto(dir / "none.pfm", &buffer); },
                  "none.pfm",
                  "no such file");
}

TEST(Pfm, LenientHeaderWhitespace) {
  std::string text = "Pf \n2   1 \n-1.0\n";
  Bytes bytes(text.begin(), text.end());
  AppendF32LE(bytes, 4.0f);
  AppendF32LE(bytes, 5.0f);
  const PfmImage image = ReadPfm(bytes, "w.pfm");
  EXPECT_EQ(image.data.at<float>(0, 1), 5.0f);
}

TEST(Pfm, Errors) {
  const Bytes good = EncodePfm(Ramp(4, 3, 3));
  ExpectFileError([&] { ReadPfm(Bytes{}, "e.pfm"); }, "e.pfm", "empty file");
  for (size_t cut : {size_t{1},
                     size_t{2},
                     size_t{5},
                     size_t{9},
                     good.size() / 2,
                     good.size() - 1}) {
    const Bytes b(good.begin(), good.begin() + cut);
    ExpectFileError([&] { ReadPfm(b, "t.pfm"); }, "t.pfm", "truncated");
  }
  Bytes magic = good;
  magic[1] = 'X';
  ExpectFileError([&] { ReadPfm(magic, "m.pfm"); }, "m.pfm", "bad magic");
  const std::string absurd = "PF\n1000000000 1000000000\n-1\n";
  ExpectFileError([&] { ReadPfm(AsBytes(absurd), "a.pfm"); },
                  "a.pfm",
                  "1000000000x1000000000");
  const std::string zero_scale = "Pf\n1 1\n0\n\x01\x02\x03\x04";
  ExpectFileError(
      [&] { ReadPfm(AsBytes(zero_scale), "z.pfm"); }, "z.pfm", "scale");
  const std::string letters = "Pf\nab 1\n-1\n";
  ExpectFileError(
      [&] { ReadPfm(AsBytes(letters), "l.pfm"); }, "l.pfm", "not an integer");
  // Wrong byte order: a big-endian scale on little-endian data still parses
  // (the format cannot tell), but the values come out byte-swapped.
  Bytes swapped = EncodePfm(Ramp(1, 1, 1), PfmByteOrder::kLittleEndian);
  swapped[swapped.size() - 7] = ' ';  // "-1" -> " 1"
  const PfmImage s = ReadPfm(swapped, "s.pfm");
  EXPECT_EQ(s.header.byte_order, PfmByteOrder::kBigEndian);
  EXPECT_NE(s.data.at<float>(0, 0), -3.25f);
  ExpectFileError([&] { ReadPfm(testing::TestDir() / "none.pfm"); },
                  "none.pfm",
                  "no such file");
}

// Facts derived with python3 + numpy: header parsed by regex, payload read
// with np.frombuffer('<f4') and flipped with [::-1].
TEST(Pfm, RealFlyingThingsDisparity) {
  PANCONVERT_REAL_SAMPLE(path, "sceneflow/disparity/left/A-0032-0006.pfm");
  const PfmImage image = ReadPfm(path);
  EXPECT_EQ(image.header.width, 960);
  EXPECT_EQ(image.header.height, 540);
  EXPECT_EQ(image.header.channels, 1);
  EXPECT_EQ(image.header.scale, -1.0);
  EXPECT_EQ(image.header.byte_order, PfmByteOrder::kLittleEndian);
  EXPECT_FLOAT_EQ(image.data.at<float>(0, 0), 17.674602508544922f);
  EXPECT_FLOAT_EQ(image.data.at<float>(539, 0), 69.82109069824219f);
  EXPECT_FLOAT_EQ(image.data.at<float>(10, 20), 15.334104537963867f);
  double lo, hi;
  cv::minMaxLoc(image.data, &lo, &hi);
  EXPECT_FLOAT_EQ(static_cast<float>(lo), 1.2063816f);
  EXPECT_FLOAT_EQ(static_cast<float>(hi), 130.36458f);
  EXPECT_EQ(EncodePfm(image.data).size(), ReadFileBytes(path).size() - 4);
}

TEST(Pfm, RealMiddleburyInfinities) {
  PANCONVERT_REAL_SAMPLE(path,
                         "middlebury2014/trainingQ/Motorcycle/disp0GT.pfm");
  const PfmImage image = ReadPfm(path);
  EXPECT_EQ(image.header.width, 741);
  EXPECT_EQ(image.header.height, 497);
  EXPECT_DOUBLE_EQ(image.header.scale, -0.003922);
  int inf = 0;
  for (int y = 0; y < image.data.rows; ++y) {
    for (int x = 0; x < image.data.cols; ++x)
      inf += std::isinf(image.data.at<float>(y, x));
  }
  EXPECT_EQ(inf, 7684);  // numpy: np.isinf(a).sum()
  EXPECT_FLOAT_EQ(image.data.at<float>(0, 0), 11.36392593383789f);
  EXPECT_FLOAT_EQ(image.data.at<float>(496, 0), 59.50613784790039f);
}

TEST(Pfm, RealMmflowFixture) {
  PANCONVERT_REAL_SAMPLE(
      path, "flyingchairs2_mmflow_fixture/0000000-occ_weights_01.pfm");
  const PfmImage image = ReadPfm(path);
  EXPECT_EQ(image.data.size(), cv::Size(50, 50));
  double lo, hi;
  cv::minMaxLoc(image.data, &lo, &hi);
  EXPECT_EQ(lo, 0.0);
  EXPECT_EQ(hi, 1.0);
}

}  // namespace
}  // namespace panconvert
