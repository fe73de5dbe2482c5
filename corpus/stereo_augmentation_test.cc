#include "corpus/stereo_augmentation.h"

#include "formats/image.h"

#include <gtest/gtest.h>

#include <map>
#include <set>

namespace panconvert {
namespace {

// A rectified pair with integer disparity d(x, y) = 3 + (x + 2 y) % 5:
// img1(x - d, y) = img0(x, y), flow (-d, 0) wherever x - d >= 0.
Sample IntegerStereoSample(int width, int height) {
  cv::Mat img0(height, width, CV_8UC3),
      img1(height, width, CV_8UC3, cv::Scalar(0, 0, 0));
  cv::RNG rng(7);
  rng.fill(img0, cv::RNG::UNIFORM, 0, 256);
  Sample s;
  s.key = "test_pair_0001_l2r";
  s.flow.flow = cv::Mat(height, width, CV_32FC2, cv::Scalar(0, 0));
  s.flow.valid = cv::Mat(height, width, CV_8UC1, cv::Scalar(kInvalid));
  for (int y = 0; y < height; ++y) {
    for (int x = width - 1; x >= 0; --x) {
      const int d = 3 + y % 5;  // constant along a row: no overwrites
      if (x - d < 0) continue;
      img1.at<cv::Vec3b>(y, x - d) = img0.at<cv::Vec3b>(y, x);
    }
  }
  // Valid only where img1 at the target holds img0's pixel (a later x may
  // have overwritten it: a surface further right with a larger disparity).
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const int d = 3 + y % 5;  // constant along a row: no overwrites
      if (x - d < 0) continue;
      if (img1.at<cv::Vec3b>(y, x - d) != img0.at<cv::Vec3b>(y, x)) continue;
      s.flow.flow.at<cv::Vec2f>(y, x) = {static_cast<float>(-d), 0.0f};
      s.flow.valid.at<uint8_t>(y, x) = kValid;
    }
  }
  s.image0 = EncodePng(img0);
  s.image1 = EncodePng(img1);
  s.meta = {{"key", s.key},
            {"task", "stereo"},
            {"reverse_key", "test_pair_0001_r2l"},
            {"K0", {{100.0, 0.0, 40.0}, {0.0, 100.0, 30.0}, {0.0, 0.0, 1.0}}},
            {"K1", {{100.0, 0.0, 40.0}, {0.0, 100.0, 30.0}, {0.0, 0.0, 1.0}}}};
  return s;
}

TEST(DrawAugmentation, DeterministicAndInRange) {
  StereoAugmentation a;
  a.crop_height = 40;
  a.crop_width = 50;
  a.dy_min = -6;
  a.dy_max = 6;
  std::set<int> dys, ks;
  for (int i = 0; i < 400; ++i) {
    const std::string key = "k_" + std::to_string(i);
    const AugmentationDraw d = DrawAugmentation(a, 11, key, 80, 60);
    const AugmentationDraw again = DrawAugmentation(a, 11, key, 80, 60);
    EXPECT_EQ(d.ToJson(), again.ToJson());
    dys.insert(d.dy);
    ks.insert(d.k);
    EXPECT_EQ(d.crop0.width, 50);
    EXPECT_EQ(d.crop0.height, 40);
    EXPECT_GE(d.crop0.top, 0);
    EXPECT_GE(d.crop0.top + d.dy, 0);
    EXPECT_LE(d.crop0.top + 40, 60);
    EXPECT_LE(d.crop0.top + d.dy + 40, 60);
    EXPECT_LE(d.crop0.left + 50, 80);
  }
  EXPECT_EQ(dys.size(), 13u);  // every integer of [-6, 6]
  EXPECT_EQ(ks, (std::set<int>{0, 1, 3}));
  EXPECT_NE(DrawAugmentation(a, 12, "k_1", 80, 60).ToJson(),
            DrawAugmentation(a, 11, "k_1", 80, 60).ToJson());
  // A crop larger than the image is clipped to it.
  a.crop_height = 448;
  a.crop_width = 448;
  const AugmentationDraw clipped = DrawAugmentation(a, 1, "k", 80, 60);
  EXPECT_EQ(clipped.crop0.width, 80);
  EXPECT_EQ(clipped.crop0.height, 60 - std::abs(clipped.dy));
  EXPECT_THROW(DrawAugmentation(a, 1, "k", 80, 5), SampleError);
}

// The warped pixels match exactly after crop, shift and every rotation:
// img1'(x + u, y + v) == img0'(x, y) on every valid pixel, and v = -dy
// before the rotation.
TEST(AugmentStereoSample, ExactOnIntegerDisparity) {
  const Sample sample = IntegerStereoSample(80, 60);
  for (int k : {0, 1, 2, 3}) {
    for (int dy : {-5, 0, 7}) {
      AugmentationDraw draw;
      draw.crop0 = {10, 8, 48, 36};
      draw.dy = dy;
      draw.k = k;
      const Sample out = AugmentStereoSample(sample, draw, 3);
      const cv::Mat a = DecodeImage(out.image0, "a");
      const cv::Mat b = DecodeImage(out.image1, "b");
      ASSERT_EQ(a.size(), out.flow.flow.size());
      const int expected_w = k % 2 ? 36 : 48;
      ASSERT_EQ(a.cols, expected_w);
      int valid = 0;
      for (int y = 0; y < a.rows; ++y) {
        for (int x = 0; x < a.cols; ++x) {
          if (out.flow.valid.at<uint8_t>(y, x) != kValid) continue;
          const cv::Vec2f f = out.flow.flow.at<cv::Vec2f>(y, x);
          const int tx = x + static_cast<int>(f[0]),
                    ty = y + static_cast<int>(f[1]);
          ASSERT_EQ(f[0], std::round(f[0]));
          ASSERT_EQ(f[1], std::round(f[1]));
          ASSERT_GE(tx, 0);
          ASSERT_LT(tx, b.cols);
          ASSERT_GE(ty, 0);
          ASSERT_LT(ty, b.rows);
          ASSERT_EQ(b.at<cv::Vec3b>(ty, tx), a.at<cv::Vec3b>(y, x))
              << "k " << k << " dy " << dy << " at " << x << "," << y;
          if (k == 0) {
            ASSERT_EQ(f[1], static_cast<float>(-dy));
          }
          ++valid;
        }
      }
      EXPECT_GT(valid, a.rows * a.cols / 2) << "k " << k << " dy " << dy;
      EXPECT_EQ(out.image0_ext, "png");
      EXPECT_FALSE(out.meta.contains("reverse_key"));
      EXPECT_EQ(out.meta["reverse_key_before_augmentation"],
                "test_pair_0001_r2l");
      const nlohmann::json& rec = out.meta["augmentation"];
      EXPECT_EQ(rec["dy"], dy);
      EXPECT_EQ(rec["k"], k);
      EXPECT_EQ(rec["crop1"][1], 8 + dy);
      EXPECT_EQ(out.meta["size0"][0], expected_w);
      // K0: crop moves the principal point, turns swap the axes.
      const double cx = 40.0 - 10, cy = 30.0 - 8;
      const nlohmann::json& K0 = out.meta["K0"];
      if (k == 0) {
        EXPECT_EQ(K0[0][2], cx);
        EXPECT_EQ(K0[1][2], cy);
      } else if (k == 1) {
        EXPECT_EQ(K0[0][2], cy);
        EXPECT_EQ(K0[1][2], 48 - 1 - cx);
      }
      if (k == 0) {
        EXPECT_EQ(out.meta["K1"][1][2], 30.0 - 8 - dy);  // img1's window
      }
    }
  }
}

}  // namespace
}  // namespace panconvert
