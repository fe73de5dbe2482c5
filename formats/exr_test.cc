#include "formats/exr.h"

#include "formats/half.h"
#include "formats/info.h"
#include "formats/test_util.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

namespace panconvert {
namespace {

using testing::ExpectFileError;

ExrImage MakeImage() {
  ExrImage image;
  image.width = 7;
  image.height = 5;
  cv::Mat depth(5, 7, CV_32FC1), half(5, 7, CV_32FC1), ids(5, 7, CV_32SC1);
  for (int i = 0; i < 35; ++i) {
    depth.at<float>(i / 7, i % 7) = 0.1f * i + 1e-3f;
    half.at<float>(i / 7, i % 7) =
        HalfToFloat(static_cast<uint16_t>(0x3800 + 13 * i));
    ids.at<int32_t>(i / 7, i % 7) = i * 1000003;
  }
  depth.at<float>(0, 0) = std::numeric_limits<float>::infinity();
  image.channels = {{"B", ExrPixelType::kHalf, half},
                    {"Z", ExrPixelType::kFloat, depth},
                    {"id", ExrPixelType::kUInt, ids}};
  return image;
}

bool SameBits(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() &&
         std::memcmp(a.data, b.data, a.total() * a.elemSize()) == 0;
}

TEST(Exr, RoundTripEveryChannelTypeBitExact) {
  const ExrImage image = MakeImage();
  const Bytes bytes = EncodeExr(image);
  const ExrImage back = ReadExr(bytes, "a.exr");
  EXPECT_EQ(back.width, 7);
  EXPECT_EQ(back.height, 5);
  ASSERT_EQ(back.channels.size(), 3u);
  for (const ExrChannel& c : image.channels) {
    const ExrChannel* b = back.Find(c.name);
    ASSERT_NE(b, nullptr) << c.name;
    EXPECT_EQ(b->type, c.type);
    EXPECT_TRUE(SameBits(b->values, c.values)) << c.name;
  }
  const auto dir = testing::TestDir();
  WriteFileBytes(dir / "a.exr", bytes);
  const nlohmann::json j = InfoFile(dir / "a.exr");
  EXPECT_EQ(j["format"], "exr");
  EXPECT_EQ(j["exr_channels"][1]["name"], "Z");
  EXPECT_EQ(j["exr_channels"][1]["stats"]["inf"], 1);
}

TEST(Exr, Errors) {
  const Bytes good = EncodeExr(MakeImage());
  ExpectFileError([&] { ReadExr(Bytes{}, "e.exr"); }, "e.exr", "empty file");
  Bytes magic = good;
  magic[0] = 0;
  ExpectFileError([&] { ReadExr(magic, "m.exr"); }, "m.exr", "bad magic");
  for (size_t n :
       {size_t{4}, size_t{10}, size_t{60}, good.size() / 2, good.size() - 1}) {
    const Bytes b(good.begin(), good.begin() + n);
    EXPECT_THROW(ReadExr(b, "t.exr"), FileError) << n;
  }
  ExpectFileError(
      [&] { ReadExr(testing::TestDir() / "x.exr"); }, "x.exr", "no such file");
}

}  // namespace
}  // namespace panconvert
