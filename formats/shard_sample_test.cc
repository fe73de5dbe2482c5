#include "formats/shard_sample.h"

#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/npy.h"
#include "formats/tar.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <cstring>
#include <limits>

namespace panconvert {
namespace {

Sample MakeSample(int width, int height) {
  Sample s;
  s.key = "test_scene_0001_0002";
  cv::Mat image(height, width, CV_8UC3);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      image.at<cv::Vec3b>(y, x) =
          cv::Vec3b(x * 7 % 256, y * 5 % 256, (x + y) % 256);
    }
  }
  s.image0 = EncodePng(image);
  std::vector<uchar> jpg;
  cv::imencode(".jpg", image, jpg);
  s.image1 = Bytes(jpg.begin(), jpg.end());
  s.image1_ext = "jpg";
  s.flow.flow.create(height, width, CV_32FC2);
  s.flow.valid.create(height, width, CV_8UC1);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const bool ok = (x + y) % 5 != 0;
      s.flow.valid.at<uint8_t>(y, x) = ok ? kValid : kInvalid;
      s.flow.flow.at<cv::Vec2f>(y, x) =
          ok ? cv::Vec2f(0.37f * x - 3.1f, -0.011f * y * y) : cv::Vec2f(0, 0);
    }
  }
  s.meta = {{"dataset", "test"},
            {"task", "flow"},
            {"key", s.key},
            {"b", 1},
            {"a", 2}};
  return s;
}

std::map<std::string, Bytes> ByExtension(
    const std::vector<ShardMember>& members) {
  std::map<std::string, Bytes> out;
  for (const ShardMember& m : members) {
    std::string key, ext;
    EXPECT_TRUE(SplitMemberName(m.name, &key, &ext));
    out[ext] = m.Contents();
  }
  return out;
}

TEST(SampleKey, Validation) {
  EXPECT_TRUE(IsValidSampleKey("hypersim_ai_001_001_cam_00_0003_0004"));
  EXPECT_FALSE(IsValidSampleKey(""));
  EXPECT_FALSE(IsValidSampleKey("a.b"));
  EXPECT_FALSE(IsValidSampleKey("Abc"));
  EXPECT_FALSE(IsValidSampleKey(std::string(91, 'a')));
  EXPECT_TRUE(IsValidSampleKey(std::string(90, 'a')));
}

TEST(SampleKey, MakeSampleKeyShortensWithHash) {
  EXPECT_EQ(MakeSampleKey("Frame.0003-A"), "frame_0003_a");
  const std::string long_a = MakeSampleKey(std::string(120, 'a'));
  const std::string long_b = MakeSampleKey(std::string(119, 'a') + "b");
  EXPECT_EQ(long_a.size(), kMaxSampleKeyLength);
  EXPECT_TRUE(IsValidSampleKey(long_a));
  EXPECT_NE(long_a, long_b);
  EXPECT_EQ(long_a, MakeSampleKey(std::string(120, 'a')));
}

TEST(SampleKey, HostileTextBecomesAFlatKey) {
  const auto keyed = [](const std::string& key) {
    Sample s = MakeSample(4, 3);
    s.key = key;
    s.meta.erase("key");
    return s;
  };
  // Texts a dataset path or list file could hold: MakeSampleKey never lets
  // '/', '.', NUL, non-UTF-8 or overlong text through into a member name.
  const std::vector<std::string> texts = {"../../etc/passwd",
                                          "/abs/path",
                                          "a/../b",
                                          std::string("nul\0byte", 8),
                                          "\xff\xfe\x80",
                                          "caf\xc3\xa9",
                                          "..",
                                          ".",
                                          "",
                                          std::string(5000, '/')};
  for (const std::string& text : texts) {
    const std::string key = MakeSampleKey(text);
    EXPECT_TRUE(IsValidSampleKey(key)) << key;
    for (const ShardMember& m :
         EncodeSampleMembers(keyed(key), FlowCodec::kNpy)) {
      EXPECT_EQ(m.name.find('/'), std::string::npos) << m.name;
      EXPECT_LE(m.name.size(), kTarMaxNameLength) << m.name;
    }
  }
  EXPECT_EQ(MakeSampleKey("../../etc/passwd"), "______etc_passwd");
  EXPECT_EQ(MakeSampleKey(std::string("a\0b", 3)), "a_b");
  // A source that hands over an unsanitised key is refused, not written.
  for (const std::string bad : {"../x", "a/b", "A", "k.json", ""}) {
    EXPECT_FALSE(IsValidSampleKey(bad)) << bad;
    EXPECT_THROW(EncodeSampleMembers(keyed(bad), FlowCodec::kNpy), SampleError)
        << bad;
  }
  EXPECT_FALSE(IsValidSampleKey(std::string("a\0b", 3)));
  EXPECT_FALSE(IsValidSampleKey("k\xff"));
}

TEST(SampleMembers, OrderAndNames) {
  const Sample s = MakeSample(16, 12);
  const auto members = EncodeSampleMembers(s, FlowCodec::kNpy);
  ASSERT_EQ(members.size(), 5u);
  EXPECT_EQ(members[0].name, s.key + ".img0.png");
  EXPECT_EQ(members[1].name, s.key + ".img1.jpg");
  EXPECT_EQ(members[2].name, s.key + ".flow.npy");
  EXPECT_EQ(members[3].name, s.key + ".valid.png");
  EXPECT_EQ(members[4].name, s.key + ".json");
  EXPECT_EQ(members[0].data, s.image0);  // original bytes
  EXPECT_EQ(
      std::string(members[4].data.begin(), members[4].data.end()),
      "{\"a\":2,\"b\":1,\"dataset\":\"test\",\"key\":\"test_scene_0001_0002\","
      "\"task\":\"flow\"}");
  // npy: v1.0, data 64-byte aligned, '<f4', (H, W, 2).
  const NpyHeader header = ReadNpyHeader(members[2].Contents(), "flow.npy");
  EXPECT_EQ(header.descr, "<f4");
  EXPECT_EQ(header.data_offset % 64, 0u);
  EXPECT_EQ(header.shape, (std::vector<int64_t>{12, 16, 2}));
  const auto kitti = EncodeSampleMembers(s, FlowCodec::kKitti16);
  ASSERT_EQ(kitti.size(), 4u);
  EXPECT_EQ(kitti[2].name, s.key + ".flow.png");
  EXPECT_EQ(kitti[3].name, s.key + ".json");
}

TEST(SampleMembers, NpyRoundtripIsExact) {
  const Sample s = MakeSample(16, 12);
  const Sample back = DecodeSampleMembers(
      s.key, ByExtension(EncodeSampleMembers(s, FlowCodec::kNpy)), "x.tar");
  EXPECT_EQ(back.image0, s.image0);
  EXPECT_EQ(back.image1, s.image1);
  EXPECT_EQ(back.image1_ext, "jpg");
  EXPECT_EQ(back.meta, s.meta);
  EXPECT_EQ(cv::norm(back.flow.flow, s.flow.flow, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(back.flow.valid, s.flow.valid, cv::NORM_INF), 0.0);
}

// An 8-bit binary PPM is stored as it is, as KEY.img0.ppm, and decodes
// back to the same bytes and extension; one with bytes after its pixels is
// not a storable image.
TEST(SampleMembers, PpmBytesAreStoredAsTheyAre) {
  Sample s = MakeSample(16, 12);
  const cv::Mat image = DecodeImage(s.image0, "img0.png");
  s.image0 = EncodePnm(image);
  s.image0_ext = "ppm";
  const auto members = EncodeSampleMembers(s, FlowCodec::kNpy);
  EXPECT_EQ(members[0].name, s.key + ".img0.ppm");
  EXPECT_EQ(members[0].data, s.image0);
  const Sample back = DecodeSampleMembers(s.key, ByExtension(members), "x.tar");
  EXPECT_EQ(back.image0_ext, "ppm");
  EXPECT_EQ(back.image0, s.image0);
  EXPECT_EQ(cv::norm(DecodeImage(back.image0, "img0.ppm"), image, cv::NORM_INF),
            0.0);

  Sample png_named = s;
  png_named.image0_ext = "png";
  EXPECT_THROW(EncodeSampleMembers(png_named, FlowCodec::kNpy), SampleError);
  Sample trailing = s;
  trailing.image0.push_back(0);
  try {
    EncodeSampleMembers(trailing, FlowCodec::kNpy);
    FAIL() << "a PPM with a trailing byte was stored";
  } catch (const SampleError& e) {
    EXPECT_NE(std::string(e.what()).find("after the"), std::string::npos)
        << e.what();
  }
  // Two img0 members (ppm and png) are an error of the shard.
  auto both = ByExtension(members);
  both["img0.png"] = EncodePng(image);
  EXPECT_THROW(DecodeSampleMembers(s.key, both, "x.tar"), FileError);
}

TEST(SampleMembers, NpyMemberSharesTheFieldOnlyWhenTheSampleIsGivenUp) {
  Sample s = MakeSample(16, 12);
  const uint8_t* field = s.flow.flow.data;
  // Kept by the caller: the member holds its own copy of the field.
  const auto copied = EncodeSampleMembers(s, FlowCodec::kNpy);
  ASSERT_FALSE(copied[2].tail.empty());
  EXPECT_NE(copied[2].tail.data, field);
  // Given up: the member points at the field's buffer, no copy.
  const auto shared = EncodeSampleMembers(std::move(s), FlowCodec::kNpy);
  EXPECT_EQ(shared[2].tail.data, field);
  EXPECT_EQ(shared[2].Contents(), copied[2].Contents());
  EXPECT_EQ(shared[2].size(),
            shared[2].data.size() + 16u * 12u * 2u * sizeof(float));
  // Header and pixels read back as the field.
  const Array array = ReadNpy(shared[2].Contents(), "flow.npy");
  ASSERT_EQ(array.data.size(), 16u * 12u * 2u * sizeof(float));
  EXPECT_EQ(std::memcmp(array.data.data(), field, array.data.size()), 0);
}

TEST(SampleMembers, Kitti16RoundtripWithinQuantisation) {
  Sample s = MakeSample(16, 12);
  s.flow.flow.at<cv::Vec2f>(1, 1) =
      cv::Vec2f(600.0f, 0.0f);  // beyond +-511: invalid
  const Sample back = DecodeSampleMembers(
      s.key, ByExtension(EncodeSampleMembers(s, FlowCodec::kKitti16)), "x.tar");
  for (int y = 0; y < 12; ++y) {
    for (int x = 0; x < 16; ++x) {
      const bool in_range = !(x == 1 && y == 1);
      const bool valid = s.flow.valid.at<uint8_t>(y, x) && in_range;
      ASSERT_EQ(back.flow.valid.at<uint8_t>(y, x), valid ? kValid : kInvalid)
          << x << "," << y;
      if (!valid) continue;
      const cv::Vec2f d =
          back.flow.flow.at<cv::Vec2f>(y, x) - s.flow.flow.at<cv::Vec2f>(y, x);
      EXPECT_LE(std::abs(d[0]), 1.0 / 128 + 1e-6);
      EXPECT_LE(std::abs(d[1]), 1.0 / 128 + 1e-6);
    }
  }
}

TEST(SampleMembers, RejectsBadSamples) {
  Sample s = MakeSample(8, 6);
  s.key = "bad.key";
  EXPECT_THROW(EncodeSampleMembers(s, FlowCodec::kNpy), SampleError);
  s = MakeSample(8, 6);
  s.image0_ext = "jpg";
  EXPECT_THROW(EncodeSampleMembers(s, FlowCodec::kNpy), SampleError);
  s = MakeSample(8, 6);
  s.flow.flow.at<cv::Vec2f>(0, 1) = cv::Vec2f(NAN, 0.0f);
  EXPECT_THROW(EncodeSampleMembers(s, FlowCodec::kNpy), SampleError);
  s = MakeSample(8, 6);
  s.flow.flow.at<cv::Vec2f>(0, 0) = cv::Vec2f(1.0f, 0.0f);  // (0, 0) is invalid
  EXPECT_THROW(EncodeSampleMembers(s, FlowCodec::kNpy), SampleError);
  s = MakeSample(8, 6);
  s.flow.valid.at<uint8_t>(0, 1) = 1;
  EXPECT_THROW(EncodeSampleMembers(s, FlowCodec::kNpy), SampleError);
  s = MakeSample(8, 6);
  s.image0 = MakeSample(9, 6).image0;  // img0 size differs from the flow
  EXPECT_THROW(EncodeSampleMembers(s, FlowCodec::kNpy), SampleError);
  s = MakeSample(8, 6);
  s.image1 = Bytes{1, 2, 3};
  EXPECT_THROW(EncodeSampleMembers(s, FlowCodec::kNpy), SampleError);
}

// The row pre-check must let through what the rules allow (-0 at invalid
// pixels) and catch every kind of breach at any position, with the message
// naming the first offending pixel.
TEST(SampleMembers, FlowRulesCheckedAtEveryPosition) {
  Sample ok = MakeSample(37, 5);
  ok.flow.flow.at<cv::Vec2f>(0, 0) = cv::Vec2f(-0.0f, -0.0f);  // invalid
  EXPECT_NO_THROW(EncodeSampleMembers(ok, FlowCodec::kNpy));
  const float inf = std::numeric_limits<float>::infinity();
  for (const cv::Point p : {cv::Point(36, 4), cv::Point(17, 2)}) {
    for (int kind = 0; kind < 4; ++kind) {
      Sample s = MakeSample(37, 5);
      s.flow.valid.at<uint8_t>(p) = kValid;
      switch (kind) {
        case 0:
          s.flow.flow.at<cv::Vec2f>(p) = cv::Vec2f(0.0f, inf);
          break;
        case 1:
          s.flow.flow.at<cv::Vec2f>(p) = cv::Vec2f(-NAN, 1.0f);
          break;
        case 2:
          s.flow.valid.at<uint8_t>(p) = 7;
          break;
        default:
          s.flow.valid.at<uint8_t>(p) = kInvalid;
          s.flow.flow.at<cv::Vec2f>(p) = cv::Vec2f(0.0f, 1e-30f);
      }
      try {
        EncodeSampleMembers(s, FlowCodec::kNpy);
        ADD_FAILURE() << "kind " << kind << " at " << p << " accepted";
      } catch (const SampleError& e) {
        EXPECT_NE(std::string(e.what()).find("(" + std::to_string(p.x) + ", " +
                                             std::to_string(p.y) + ")"),
                  std::string::npos)
            << e.what();
      }
    }
  }
}

TEST(SampleMembers, DecodeNamesShardAndKey) {
  const Sample s = MakeSample(8, 6);
  auto members = ByExtension(EncodeSampleMembers(s, FlowCodec::kNpy));
  members.erase("valid.png");
  try {
    DecodeSampleMembers(s.key, members, "shard-000003.tar");
    FAIL();
  } catch (const FileError& e) {
    EXPECT_NE(std::string(e.what()).find("shard-000003.tar"),
              std::string::npos);
    EXPECT_NE(std::string(e.what()).find(s.key), std::string::npos);
  }
  members = ByExtension(EncodeSampleMembers(s, FlowCodec::kNpy));
  members["flow.npy"].resize(members["flow.npy"].size() - 4);
  EXPECT_THROW(DecodeSampleMembers(s.key, members, "x.tar"), FileError);
}

}  // namespace
}  // namespace panconvert
