#include "formats/png16.h"

#include "formats/half.h"
#include "formats/image.h"
#include "formats/test_util.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>

namespace panconvert {
namespace {

using testing::ExpectFileError;

bool SameBits(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() &&
         std::memcmp(a.data, b.data, a.total() * a.elemSize()) == 0;
}

// Flow on KITTI's 1/64 grid, with some invalid pixels.
FlowField QuantizedFlow(int w, int h) {
  FlowField f;
  f.flow.create(h, w, CV_32FC2);
  f.valid.create(h, w, CV_8UC1);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const bool ok = (3 * x + y) % 7 != 0;
      f.flow.at<cv::Vec2f>(y, x) =
          ok ? cv::Vec2f((x * 97 - 300) / 64.0f, (y * 13 - 50) / 64.0f)
             : cv::Vec2f(0, 0);
      f.valid.at<uint8_t>(y, x) = ok ? kValid : kInvalid;
    }
  }
  return f;
}

TEST(KittiFlowPng, RoundTripBitExact) {
  const FlowField flow = QuantizedFlow(9, 6);
  const Bytes bytes = EncodeKittiFlowPng(flow);
  const FlowField back = ReadKittiFlowPng(bytes, "k.png");
  EXPECT_TRUE(SameBits(flow.flow, back.flow));
  EXPECT_TRUE(SameBits(flow.valid, back.valid));
  EXPECT_EQ(EncodeKittiFlowPng(back), bytes);
}

TEST(KittiFlowPng, ChannelOrderAndLimits) {
  FlowField flow;
  flow.flow = cv::Mat(1, 2, CV_32FC2);
  flow.valid = cv::Mat(1, 2, CV_8UC1, cv::Scalar(kValid));
  flow.flow.at<cv::Vec2f>(0, 0) = cv::Vec2f(1.0f, -0.5f);
  flow.flow.at<cv::Vec2f>(0, 1) =
      cv::Vec2f(600.0f, 0.0f);  // beyond +-511: invalid
  const cv::Mat raw = DecodeImage(EncodeKittiFlowPng(flow), "k.png");
  // OpenCV BGR: [2] = R = u, [1] = G = v, [0] = B = valid.
  EXPECT_EQ(raw.at<cv::Vec3w>(0, 0), cv::Vec3w(1, 32768 - 32, 32768 + 64));
  EXPECT_EQ(raw.at<cv::Vec3w>(0, 1), cv::Vec3w(0, 32768, 32768));
}

TEST(KittiFlowPng, WrongDepthOrChannels) {
  const Bytes eight = EncodePng(cv::Mat(2, 2, CV_8UC3, cv::Scalar(1, 2, 3)));
  ExpectFileError(
      [&] { ReadKittiFlowPng(eight, "8.png"); }, "8.png", "16-bit 3-channel");
  const Bytes gray = EncodePng(cv::Mat(2, 2, CV_16UC1, cv::Scalar(1)));
  ExpectFileError(
      [&] { ReadKittiFlowPng(gray, "g.png"); }, "g.png", "1 channel");
  ExpectFileError(
      [&] { ReadKittiFlowPng(AsBytes("P5\n1 1\n255\n\x01"), "p.pgm"); },
      "p.pgm",
      "must be a PNG");
}

TEST(ScaledPng, RoundTripEveryPreset) {
  for (const Uint16Encoding* e : {&kKittiDisparityEncoding,
                                  &kCreStereoDisparityEncoding,
                                  &kVkitti2DepthEncoding,
                                  &kFallingThingsDepthEncoding}) {
    cv::Mat raw(4, 5, CV_16UC1);
    for (int i = 0; i < 20; ++i)
      raw.at<uint16_t>(i / 5, i % 5) = static_cast<uint16_t>(i * 3000 + 1);
    raw.at<uint16_t>(0, 0) = e->invalid_raw[0];
    const Bytes png = EncodePng(raw);
    const ScalarField field = ReadScaledPng(png, "s.png", *e);
    EXPECT_EQ(field.valid.at<uint8_t>(0, 0), kInvalid);
    EXPECT_EQ(field.values.at<float>(0, 0), 0.0f);
    EXPECT_EQ(cv::countNonZero(field.valid), 19);
    EXPECT_FLOAT_EQ(field.values.at<float>(0, 1),
                    static_cast<float>(3001 * e->scale));
    const Bytes again = EncodeScaledPng(field, *e);
    EXPECT_TRUE(SameBits(DecodeImage(again, "s.png"), raw)) << e->unit;
  }
}

TEST(ScaledPng, EveryRawValueWithZeroToThreeInvalidCodes) {
  // All 65536 raw values, against the definition (value = raw * scale in
  // double, then float; invalid where raw is one of the codes), for the
  // two-constant fast path (0 - 2 codes) and the general one (3).
  cv::Mat raw(256, 256, CV_16UC1);
  for (int i = 0; i < 65536; ++i) {
    raw.at<uint16_t>(i / 256, i % 256) = static_cast<uint16_t>(i);
  }
  const Bytes png = EncodePng(raw);
  const std::vector<std::vector<uint16_t>> code_sets = {
      {}, {0}, {65535}, {0, 65535}, {0, 7, 65535}};
  for (const auto& codes : code_sets) {
    const Uint16Encoding e{1.0 / 32.0, codes, "px"};
    const ScalarField field = ReadScaledPng(png, "s.png", e);
    for (int i = 0; i < 65536; ++i) {
      const bool invalid =
          std::find(codes.begin(), codes.end(), i) != codes.end();
      const int y = i / 256, x = i % 256;
      ASSERT_EQ(field.valid.at<uint8_t>(y, x), invalid ? kInvalid : kValid)
          << i << " with " << codes.size() << " codes";
      ASSERT_EQ(field.values.at<float>(y, x),
                invalid ? 0.0f : static_cast<float>(i * e.scale))
          << i;
    }
  }
}

TEST(ScaledPng, EncodeRejectsUnrepresentable) {
  ScalarField f{cv::Mat(1, 1, CV_32FC1, cv::Scalar(-1.0)), cv::Mat()};
  EXPECT_THROW(EncodeScaledPng(f, kKittiDisparityEncoding),
               std::invalid_argument);
  f.values.at<float>(0, 0) = 0.001f;  // quantises to raw 0 = invalid code
  EXPECT_THROW(EncodeScaledPng(f, kKittiDisparityEncoding),
               std::invalid_argument);
}

TEST(Vkitti2FlowPng, RoundTripRawCodes) {
  cv::Mat raw(5, 8, CV_16UC3);
  for (int y = 0; y < 5; ++y) {
    for (int x = 0; x < 8; ++x) {
      raw.at<cv::Vec3w>(y, x) = cv::Vec3w(65535,
                                          static_cast<uint16_t>(1000 * y + 7),
                                          static_cast<uint16_t>(8000 * x + 3));
    }
  }
  raw.at<cv::Vec3w>(2, 3) = cv::Vec3w(0, 0, 0);
  const FlowField flow = ReadVkitti2FlowPng(EncodePng(raw), "v.png");
  EXPECT_EQ(flow.valid.at<uint8_t>(2, 3), kInvalid);
  EXPECT_EQ(cv::countNonZero(flow.valid), 39);
  // R = 3 at x = 0: u = (2 * 3 / 65535 - 1) * (W - 1).
  EXPECT_FLOAT_EQ(flow.flow.at<cv::Vec2f>(0, 0)[0],
                  static_cast<float>((2.0 * 3 / 65535 - 1) * 7));
  EXPECT_TRUE(SameBits(DecodeImage(EncodeVkitti2FlowPng(flow), "v.png"), raw));
}

TEST(DynamicReplicaPng, DepthAndFlowRoundTrip) {
  cv::Mat depth(3, 4, CV_32FC1);
  for (int i = 0; i < 12; ++i)
    depth.at<float>(i / 4, i % 4) =
        HalfToFloat(static_cast<uint16_t>(0x3c00 + 37 * i));
  const cv::Mat back =
      ReadDynamicReplicaDepthPng(EncodeDynamicReplicaDepthPng(depth), "d.png");
  EXPECT_TRUE(SameBits(depth, back));
  cv::Mat flow(3, 4, CV_32FC2);
  for (int i = 0; i < 12; ++i) {
    flow.at<cv::Vec2f>(i / 4, i % 4) =
        cv::Vec2f(HalfToFloat(static_cast<uint16_t>(0xc000 + i)),
                  HalfToFloat(static_cast<uint16_t>(0x4000 + 5 * i)));
  }
  const Bytes png = EncodeDynamicReplicaFlowPng(flow);
  EXPECT_EQ(CheckImage(png, "f.png").width, 8);  // 2W wide
  const FlowField f = ReadDynamicReplicaFlowPng(png, "f.png");
  EXPECT_TRUE(SameBits(flow, f.flow));
  EXPECT_EQ(cv::countNonZero(f.valid), 12);
  const Bytes odd = EncodePng(cv::Mat(2, 3, CV_16UC1, cv::Scalar(0)));
  ExpectFileError(
      [&] { ReadDynamicReplicaFlowPng(odd, "o.png"); }, "o.png", "odd");
}

TEST(KubricFlowPng, RoundTripAndChannelMeaning) {
  const KubricRange range{-10.0, 30.0};
  cv::Mat raw(2, 3, CV_16UC3);
  for (int i = 0; i < 6; ++i) {
    raw.at<cv::Vec3w>(i / 3, i % 3) =
        cv::Vec3w(0,
                  static_cast<uint16_t>(10000 * i),
                  static_cast<uint16_t>(65535 - 9000 * i));
  }
  const FlowField f = ReadKubricFlowPng(EncodePng(raw), "k.png", range);
  // u = delta column = G (BGR index 1); v = delta row = R (index 2).
  EXPECT_FLOAT_EQ(f.flow.at<cv::Vec2f>(0, 1)[0],
                  static_cast<float>(10000 * 40.0 / 65535 - 10));
  EXPECT_FLOAT_EQ(f.flow.at<cv::Vec2f>(0, 0)[1], 30.0f);
  EXPECT_TRUE(
      SameBits(DecodeImage(EncodeKubricFlowPng(f.flow, range), "k.png"), raw));
  ExpectFileError(
      [&] {
        ReadKubricFlowPng(EncodePng(raw), "k.png", {1.0, 0.0});
      },
      "k.png",
      "range");
}

TEST(SintelDisparityPng, RoundTripAndPacking) {
  cv::Mat raw(2, 3, CV_8UC3);
  for (int i = 0; i < 6; ++i) {
    raw.at<cv::Vec3b>(i / 3, i % 3) =
        cv::Vec3b(static_cast<uint8_t>(i * 41),
                  static_cast<uint8_t>(i * 37 + 1),
                  static_cast<uint8_t>(i * 19));
  }
  const ScalarField d =
      ReadSintelDisparityPng(EncodePng(raw), "frame_0001.png");
  // (row 0, col 1): B = 41, G = 38, R = 19 -> 4 * 19 + 38 / 64 + 41 / 16384.
  EXPECT_EQ(d.values.at<float>(0, 1), 76.0f + 38.0f / 64.0f + 41.0f / 16384.0f);
  EXPECT_EQ(cv::countNonZero(d.valid), 6);
  EXPECT_TRUE(
      SameBits(DecodeImage(EncodeSintelDisparityPng(d.values), "x.png"), raw));
  ExpectFileError(
      [&] {
        ReadSintelDisparityPng(EncodePng(cv::Mat(2, 2, CV_16UC3)), "s.png");
      },
      "s.png",
      "8-bit RGB");
}

// Facts derived with python3 + numpy + zlib (a small PNG decoder applying the
// scanline filters, big-endian 16-bit samples, PNG channel order R, G, B).
TEST(KittiFlowPng, RealKitti2015) {
  PANCONVERT_REAL_SAMPLE(path, "kitti2015_flow/flow_gt.png");
  const FlowField f = ReadKittiFlowPng(path);
  EXPECT_EQ(f.width(), 1242);
  EXPECT_EQ(f.height(), 375);
  EXPECT_EQ(cv::countNonZero(f.valid), 75453);  // (B > 0).sum()
  // First valid pixel in row-major order: row 125, col 873, raw (35209,
  // 32314, 1) -> u = 38.140625, v = -7.09375.
  EXPECT_EQ(f.valid.at<uint8_t>(125, 872), kInvalid);
  EXPECT_EQ(f.flow.at<cv::Vec2f>(125, 873), cv::Vec2f(38.140625f, -7.09375f));
  EXPECT_EQ(f.flow.at<cv::Vec2f>(247, 231), cv::Vec2f(-163.265625f, 31.875f));
  cv::Mat u;
  cv::extractChannel(f.flow, u, 0);
  double lo, hi;
  cv::minMaxLoc(u, &lo, &hi, nullptr, nullptr, f.valid);
  EXPECT_EQ(lo, -184.25);
  EXPECT_EQ(hi, 74.609375);
  // Invalid pixels are stored as (32768, 32768, 0): re-encoding is exact.
  const cv::Mat original = DecodeImage(ReadFileBytes(path), path);
  EXPECT_TRUE(SameBits(DecodeImage(EncodeKittiFlowPng(f), "re.png"), original));
}

TEST(ScaledPng, RealKitti2015Disparity) {
  PANCONVERT_REAL_SAMPLE(path, "kitti2015/training/disp_occ_0/000046_10.png");
  const ScalarField d = ReadKittiDisparityPng(path);
  EXPECT_EQ(d.values.size(), cv::Size(1242, 375));
  EXPECT_EQ(cv::countNonZero(d.valid), 55068);  // (raw > 0).sum()
  double lo, hi;
  cv::minMaxLoc(d.values, &lo, &hi);
  EXPECT_EQ(hi, 16829.0 / 256.0);                              // max raw 16829
  EXPECT_EQ(d.values.at<float>(126, 342), 14660.0f / 256.0f);  // first non-zero
  const cv::Mat original = DecodeImage(ReadFileBytes(path), path);
  EXPECT_TRUE(SameBits(
      DecodeImage(EncodeScaledPng(d, kKittiDisparityEncoding), "re.png"),
      original));
}

}  // namespace
}  // namespace panconvert
