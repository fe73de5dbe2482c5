#include "core/augment.h"

#include "core/warp.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <utility>
#include <vector>

namespace panconvert {
namespace {

// True when a and b have the same size and type and equal elements.
bool MatsEqual(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size() || a.type() != b.type()) return false;
  if (a.empty()) return true;
  cv::Mat diff;
  cv::compare(a.reshape(1), b.reshape(1), diff, cv::CMP_NE);
  return cv::countNonZero(diff) == 0;
}

// A deterministic pair with distinct values everywhere.
AugmentedPair MakePair(int width, int height) {
  AugmentedPair pair;
  pair.image0.create(height, width, CV_8UC3);
  pair.image1.create(height, width, CV_32FC1);
  pair.gt.flow.create(height, width, CV_32FC2);
  pair.gt.valid.create(height, width, CV_8UC1);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const int i = y * width + x;
      pair.image0.at<cv::Vec3b>(y, x) =
          cv::Vec3b(i % 251, (3 * i) % 251, (7 * i) % 251);
      pair.image1.at<float>(y, x) = 0.5f * i;
      pair.gt.flow.at<cv::Vec2f>(y, x) =
          cv::Vec2f(0.25f * (x - y), -0.125f * i);
      pair.gt.valid.at<uint8_t>(y, x) = (i % 5 == 0) ? kInvalid : kValid;
      if (i % 5 == 0) pair.gt.flow.at<cv::Vec2f>(y, x) = cv::Vec2f(0.0f, 0.0f);
    }
  }
  return pair;
}

TEST(RotateImage90, MatchesNumpyRot90) {
  // m = [[1, 2, 3], [4, 5, 6]]
  const cv::Mat m = (cv::Mat_<int>(2, 3) << 1, 2, 3, 4, 5, 6);
  // np.rot90(m, 1) = [[3, 6], [2, 5], [1, 4]]
  const cv::Mat k1 = (cv::Mat_<int>(3, 2) << 3, 6, 2, 5, 1, 4);
  // np.rot90(m, 2) = [[6, 5, 4], [3, 2, 1]]
  const cv::Mat k2 = (cv::Mat_<int>(2, 3) << 6, 5, 4, 3, 2, 1);
  // np.rot90(m, 3) = np.rot90(m, -1) = [[4, 1], [5, 2], [6, 3]]
  const cv::Mat k3 = (cv::Mat_<int>(3, 2) << 4, 1, 5, 2, 6, 3);
  EXPECT_TRUE(MatsEqual(RotateImage90(m, 0), m));
  EXPECT_TRUE(MatsEqual(RotateImage90(m, 1), k1));
  EXPECT_TRUE(MatsEqual(RotateImage90(m, 2), k2));
  EXPECT_TRUE(MatsEqual(RotateImage90(m, 3), k3));
  EXPECT_TRUE(MatsEqual(RotateImage90(m, -1), k3));
  EXPECT_TRUE(MatsEqual(RotateImage90(m, -3), k1));
  EXPECT_TRUE(MatsEqual(RotateImage90(m, 5), k1));
  EXPECT_TRUE(MatsEqual(RotateImage90(m, -6), k2));
}

TEST(RotateImage90, PixelMappingOfOneTurn) {
  // Input (x, y) goes to output (y, W - 1 - x); output shape (W, H).
  const int width = 5;
  const int height = 3;
  cv::Mat m(height, width, CV_32SC1);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) m.at<int>(y, x) = 100 * y + x;
  }
  const cv::Mat r = RotateImage90(m, 1);
  ASSERT_EQ(r.rows, width);
  ASSERT_EQ(r.cols, height);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      // at(row, col) = at(y', x') with x' = y, y' = W - 1 - x.
      EXPECT_EQ(r.at<int>(width - 1 - x, y), m.at<int>(y, x));
    }
  }
}

TEST(RotateImage90, RejectsEmpty) {
  EXPECT_THROW(RotateImage90(cv::Mat(), 1), std::invalid_argument);
}

TEST(Rotate90, FourTurnsAreIdentity) {
  const AugmentedPair pair = MakePair(7, 4);
  AugmentedPair rotated = pair;
  for (int i = 0; i < 4; ++i) rotated = Rotate90(rotated, 1);
  EXPECT_TRUE(MatsEqual(rotated.image0, pair.image0));
  EXPECT_TRUE(MatsEqual(rotated.image1, pair.image1));
  EXPECT_TRUE(MatsEqual(rotated.gt.flow, pair.gt.flow));
  EXPECT_TRUE(MatsEqual(rotated.gt.valid, pair.gt.valid));
  const AugmentedPair four = Rotate90(pair, 4);
  EXPECT_TRUE(MatsEqual(four.gt.flow, pair.gt.flow));
  // Negative k and k > 4 reduce mod 4.
  EXPECT_TRUE(MatsEqual(Rotate90(pair, -1).gt.flow, Rotate90(pair, 3).gt.flow));
  EXPECT_TRUE(MatsEqual(Rotate90(pair, 6).gt.flow, Rotate90(pair, 2).gt.flow));
  const AugmentedPair two = Rotate90(Rotate90(pair, 1), 1);
  EXPECT_TRUE(MatsEqual(two.gt.flow, Rotate90(pair, 2).gt.flow));
}

TEST(Rotate90, VectorsTurnWithTheImage) {
  const int width = 6;
  const int height = 4;
  const AugmentedPair pair = MakePair(width, height);
  const AugmentedPair rotated = Rotate90(pair, 1);
  ASSERT_EQ(rotated.gt.flow.size(), cv::Size(height, width));
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const cv::Vec2f f = pair.gt.flow.at<cv::Vec2f>(y, x);
      // p = (x, y) -> p' = (y, W - 1 - x); target p + f -> (y + v, W - 1 - x -
      // u), so f' = (v, -u).
      const cv::Vec2f g = rotated.gt.flow.at<cv::Vec2f>(width - 1 - x, y);
      EXPECT_EQ(g[0], f[1]);
      EXPECT_EQ(g[1], -f[0]);
      EXPECT_EQ(rotated.gt.valid.at<uint8_t>(width - 1 - x, y),
                pair.gt.valid.at<uint8_t>(y, x));
    }
  }
}

TEST(Rotate90, InvalidPixelsKeepPositiveZeroFlow) {
  const AugmentedPair rotated = Rotate90(MakePair(5, 5), 2);
  for (int y = 0; y < 5; ++y) {
    for (int x = 0; x < 5; ++x) {
      if (rotated.gt.valid.at<uint8_t>(y, x) != kInvalid) continue;
      const cv::Vec2f f = rotated.gt.flow.at<cv::Vec2f>(y, x);
      EXPECT_FALSE(std::signbit(f[0]));
      EXPECT_FALSE(std::signbit(f[1]));
    }
  }
}

TEST(Rotate90, RotatedFlowStillWarpsTheSameTexture) {
  // img1 = a linear ramp, flow arbitrary in view: warping the rotated img1
  // with the rotated flow gives the rotated warp.
  const int width = 9;
  const int height = 6;
  AugmentedPair pair;
  pair.image0 = cv::Mat(height, width, CV_32FC1, cv::Scalar(0.0f));
  pair.image1.create(height, width, CV_32FC1);
  pair.gt.flow.create(height, width, CV_32FC2);
  pair.gt.valid = cv::Mat(height, width, CV_8UC1, cv::Scalar(kValid));
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      pair.image1.at<float>(y, x) = static_cast<float>((x * 7 + y * 13) % 17);
      pair.gt.flow.at<cv::Vec2f>(y, x) = cv::Vec2f(
          0.3f * ((x + 2 * y) % 5) - 0.6f, 0.45f * ((3 * x + y) % 4) - 0.7f);
    }
  }
  const WarpResult warped = BackwardWarp(pair.image1, pair.gt.flow);
  for (int k = 1; k < 4; ++k) {
    const AugmentedPair rotated = Rotate90(pair, k);
    const WarpResult warped_rotated =
        BackwardWarp(rotated.image1, rotated.gt.flow);
    const cv::Mat expected_image = RotateImage90(warped.image, k);
    const cv::Mat expected_in_view = RotateImage90(warped.in_view, k);
    EXPECT_TRUE(MatsEqual(warped_rotated.in_view, expected_in_view))
        << "k " << k;
    EXPECT_LT(cv::norm(warped_rotated.image, expected_image, cv::NORM_INF),
              1e-4)
        << "k " << k;
  }
}

TEST(Rotate90, RejectsUnequalSizes) {
  AugmentedPair pair = MakePair(6, 4);
  pair.image1 = cv::Mat(4, 7, CV_8UC1, cv::Scalar(0));
  EXPECT_THROW(Rotate90(pair, 1), std::invalid_argument);
  pair = MakePair(6, 4);
  pair.gt.flow = cv::Mat(4, 5, CV_32FC2, cv::Scalar(0, 0));
  EXPECT_THROW(Rotate90(pair, 1), std::invalid_argument);
  pair = MakePair(6, 4);
  pair.gt.valid = cv::Mat();
  EXPECT_THROW(Rotate90(pair, 1), std::invalid_argument);
}

TEST(RotatePinhole90, AgreesWithRotatedPixelCoordinates) {
  PinholeCamera camera;
  camera.width = 640;
  camera.height = 480;
  camera.fx = 500.0;
  camera.fy = 520.0;
  camera.cx = 318.3;
  camera.cy = 241.7;
  const std::vector<Vector3d> points = {
      {0.1, -0.2, 2.0}, {-1.3, 0.7, 5.5}, {0.0, 0.0, 1.0}, {2.0, 1.5, 3.0}};
  for (int k = -5; k <= 5; ++k) {
    const PinholeCamera rotated_camera = RotatePinhole90(camera, k);
    const Matrix3d r_z = QuarterTurnRotation(k);
    for (const Vector3d& point : points) {
      Vector2d pixel = *Project(camera, point);
      // Rotate the pixel coordinate turn by turn: (x, y) -> (y, W - 1 - x).
      int width = camera.width;
      int height = camera.height;
      for (int turn = 0; turn < ((k % 4) + 4) % 4; ++turn) {
        pixel = Vector2d(pixel.y(), width - 1 - pixel.x());
        std::swap(width, height);
      }
      EXPECT_EQ(rotated_camera.width, width);
      EXPECT_EQ(rotated_camera.height, height);
      const Vector2d rotated_pixel = *Project(rotated_camera, r_z * point);
      EXPECT_NEAR((rotated_pixel - pixel).norm(), 0.0, 1e-12) << "k " << k;
    }
  }
}

TEST(RotatePinhole90, OneTurnValues) {
  PinholeCamera camera;
  camera.width = 8;
  camera.height = 6;
  camera.fx = 10.0;
  camera.fy = 11.0;
  camera.cx = 3.0;
  camera.cy = 2.5;
  const PinholeCamera rotated = RotatePinhole90(camera, 1);
  EXPECT_EQ(rotated.width, 6);
  EXPECT_EQ(rotated.height, 8);
  EXPECT_EQ(rotated.fx, 11.0);
  EXPECT_EQ(rotated.fy, 10.0);
  EXPECT_EQ(rotated.cx, 2.5);
  EXPECT_EQ(rotated.cy, 8.0 - 1.0 - 3.0);
  const Matrix3d r = QuarterTurnRotation(1);
  EXPECT_EQ(r * Vector3d(1.0, 2.0, 3.0), Vector3d(2.0, -1.0, 3.0));
  EXPECT_EQ(QuarterTurnRotation(4), Matrix3d::Identity());
  EXPECT_EQ(QuarterTurnRotation(-1), r.transpose());
}

TEST(RotateRelativePose90, RotatedPosedFlowIsTheRotatedFlow) {
  // Posed pair: p0 = project(cam0, X0), p1 = project(cam1, T X0), F = p1 - p0.
  // After rotating both images, cameras and the pose, the flow at the rotated
  // p0 is the rotated vector, and p1 is the rotated p1.
  PinholeCamera cam0;
  cam0.width = 64;
  cam0.height = 48;
  cam0.fx = 60.0;
  cam0.fy = 58.0;
  cam0.cx = 31.2;
  cam0.cy = 24.1;
  PinholeCamera cam1 = cam0;
  cam1.fx = 61.5;
  cam1.cx = 32.9;
  Rigid3d cam1_from_cam0;
  cam1_from_cam0.rotation =
      Eigen::AngleAxisd(0.1, Vector3d(0.3, -1.0, 0.2).normalized())
          .toRotationMatrix();
  cam1_from_cam0.translation = Vector3d(-0.2, 0.05, 0.1);
  const std::vector<Vector3d> points = {
      {0.1, -0.2, 2.0}, {-0.5, 0.3, 3.5}, {0.4, 0.4, 4.0}};
  for (int k = 0; k < 4; ++k) {
    const PinholeCamera rcam0 = RotatePinhole90(cam0, k);
    const PinholeCamera rcam1 = RotatePinhole90(cam1, k);
    const Rigid3d rpose = RotateRelativePose90(cam1_from_cam0, k);
    const Matrix3d r_z = QuarterTurnRotation(k);
    for (const Vector3d& x0 : points) {
      const Vector2d p0 = *Project(cam0, x0);
      const Vector2d p1 = *Project(cam1, cam1_from_cam0 * x0);
      Vector2d flow = p1 - p0;
      Vector2d rp0 = p0;
      for (int turn = 0; turn < k; ++turn) {
        rp0 = Vector2d(
            rp0.y(), (turn % 2 == 0 ? cam0.width : cam0.height) - 1 - rp0.x());
        flow = Vector2d(flow.y(), -flow.x());
      }
      const Vector2d q0 = *Project(rcam0, r_z * x0);
      const Vector2d q1 = *Project(rcam1, rpose * (r_z * x0));
      EXPECT_NEAR((q0 - rp0).norm(), 0.0, 1e-12);
      EXPECT_NEAR((q1 - q0 - flow).norm(), 0.0, 1e-12);
    }
  }
}

TEST(CropPinhole, ShiftsPrincipalPoint) {
  PinholeCamera camera;
  camera.width = 100;
  camera.height = 80;
  camera.fx = 90.0;
  camera.fy = 91.0;
  camera.cx = 49.5;
  camera.cy = 39.25;
  const PinholeCamera cropped = CropPinhole(camera, {10, 20, 50, 40});
  EXPECT_EQ(cropped.width, 50);
  EXPECT_EQ(cropped.height, 40);
  EXPECT_EQ(cropped.fx, 90.0);
  EXPECT_EQ(cropped.fy, 91.0);
  EXPECT_EQ(cropped.cx, 39.5);
  EXPECT_EQ(cropped.cy, 19.25);
  // A point projects to the same place minus (left, top).
  const Vector3d point(0.3, -0.1, 2.0);
  EXPECT_NEAR(
      (*Project(cropped, point) - (*Project(camera, point) - Vector2d(10, 20)))
          .norm(),
      0.0,
      1e-12);
  EXPECT_THROW(CropPinhole(camera, {60, 0, 50, 40}), std::invalid_argument);
  EXPECT_THROW(CropPinhole(camera, {0, -1, 50, 40}), std::invalid_argument);
  EXPECT_THROW(CropPinhole(camera, {0, 0, 0, 40}), std::invalid_argument);
}

// Left-reference stereo pair: F = (-d, 0) with d = 0.5 (x - left) inside the
// crop's columns, so horizontal targets stay inside the crop.
struct StereoScene {
  cv::Mat img0;
  cv::Mat img1;
  FlowField gt;
};

StereoScene MakeStereoScene(int width, int height, int left) {
  StereoScene scene;
  scene.img0.create(height, width, CV_8UC1);
  scene.img1.create(height, width, CV_8UC1);
  scene.gt.flow.create(height, width, CV_32FC2);
  scene.gt.valid = cv::Mat(height, width, CV_8UC1, cv::Scalar(kValid));
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      scene.img0.at<uint8_t>(y, x) = static_cast<uint8_t>(10 * y + x);
      scene.img1.at<uint8_t>(y, x) = static_cast<uint8_t>(100 + 10 * y + x);
      const float d = x >= left ? 0.5f * (x - left) : 0.0f;
      scene.gt.flow.at<cv::Vec2f>(y, x) = cv::Vec2f(-d, 0.0f);
    }
  }
  return scene;
}

TEST(VerticalShiftCrop, StereoFlowBecomesMinusDMinusDy) {
  const int left = 2;
  const StereoScene scene = MakeStereoScene(12, 9, left);
  const CropWindow crop0{left, 1, 6, 5};
  for (const int dy : {2, -1, 0, 3}) {
    const AugmentedPair out =
        VerticalShiftCrop(scene.img0, scene.img1, scene.gt, crop0, dy);
    ASSERT_EQ(out.image0.size(), cv::Size(6, 5));
    ASSERT_EQ(out.image1.size(), cv::Size(6, 5));
    for (int y = 0; y < 5; ++y) {
      // Target row y - dy leaves the crop exactly when y < dy or y - dy > 4.
      const bool row_valid = y - dy >= 0 && y - dy <= 4;
      for (int x = 0; x < 6; ++x) {
        EXPECT_EQ(out.image0.at<uint8_t>(y, x),
                  scene.img0.at<uint8_t>(y + 1, x + left));
        EXPECT_EQ(out.image1.at<uint8_t>(y, x),
                  scene.img1.at<uint8_t>(y + 1 + dy, x + left));
        const cv::Vec2f f = out.gt.flow.at<cv::Vec2f>(y, x);
        ASSERT_EQ(out.gt.valid.at<uint8_t>(y, x), row_valid ? kValid : kInvalid)
            << "dy " << dy << " at " << x << "," << y;
        if (row_valid) {
          EXPECT_EQ(f[0], -0.5f * x);
          EXPECT_EQ(f[1], static_cast<float>(-dy));
        } else {
          EXPECT_EQ(f, cv::Vec2f(0.0f, 0.0f));
        }
      }
    }
  }
}

TEST(VerticalShiftCrop, ShiftedPairStillWarps) {
  // img1(x, y) = img0(x + d, y) with a linear ramp, constant d = 1.5: after the
  // shift-crop, warping image1 with the new GT reproduces image0 where valid.
  const int width = 10;
  const int height = 8;
  const float d = 1.5f;
  cv::Mat img0(height, width, CV_32FC1);
  cv::Mat img1(height, width, CV_32FC1);
  FlowField gt{cv::Mat(height, width, CV_32FC2, cv::Scalar(-d, 0.0f)),
               cv::Mat(height, width, CV_8UC1, cv::Scalar(kValid))};
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      img0.at<float>(y, x) = 3.0f * x + 5.0f * y;
      img1.at<float>(y, x) = 3.0f * (x + d) + 5.0f * y;
    }
  }
  const AugmentedPair shifted =
      VerticalShiftCrop(img0, img1, gt, {1, 2, 7, 4}, -2);
  int valid_count = 0;
  for (int k = 0; k < 4; ++k) {
    const AugmentedPair out = Rotate90(shifted, k);
    const WarpResult warped = BackwardWarp(out.image1, out.gt.flow);
    for (int y = 0; y < out.image0.rows; ++y) {
      for (int x = 0; x < out.image0.cols; ++x) {
        if (out.gt.valid.at<uint8_t>(y, x) == kInvalid) continue;
        ++valid_count;
        EXPECT_EQ(warped.in_view.at<uint8_t>(y, x), 255);
        EXPECT_EQ(warped.image.at<float>(y, x), out.image0.at<float>(y, x))
            << "k " << k << " at " << x << "," << y;
      }
    }
  }
  // Columns x' < 1.5 and rows y' > 1 (y' + 2 > 3) leave the crop: 5 x 2 valid.
  EXPECT_EQ(valid_count, 4 * 5 * 2);
}

TEST(VerticalShiftCrop, InvalidInputStaysInvalid) {
  StereoScene scene = MakeStereoScene(6, 6, 0);
  scene.gt.valid.at<uint8_t>(2, 3) = kInvalid;
  scene.gt.flow.at<cv::Vec2f>(3, 3) = cv::Vec2f(std::nanf(""), 0.0f);
  const AugmentedPair out =
      VerticalShiftCrop(scene.img0, scene.img1, scene.gt, {0, 0, 6, 6}, 0);
  EXPECT_EQ(out.gt.valid.at<uint8_t>(2, 3), kInvalid);
  EXPECT_EQ(out.gt.flow.at<cv::Vec2f>(2, 3), cv::Vec2f(0.0f, 0.0f));
  EXPECT_EQ(out.gt.valid.at<uint8_t>(3, 3), kInvalid);
  EXPECT_EQ(out.gt.flow.at<cv::Vec2f>(3, 3), cv::Vec2f(0.0f, 0.0f));
  EXPECT_EQ(out.gt.valid.at<uint8_t>(4, 3), kValid);
}

TEST(VerticalShiftCrop, ImagesOfDifferentSizes) {
  const StereoScene scene = MakeStereoScene(8, 6, 0);
  const cv::Mat big1(10, 12, CV_8UC1, cv::Scalar(7));
  const AugmentedPair out =
      VerticalShiftCrop(scene.img0, big1, scene.gt, {0, 0, 8, 6}, 4);
  EXPECT_EQ(out.image1.size(), cv::Size(8, 6));
  EXPECT_THROW(VerticalShiftCrop(scene.img0, big1, scene.gt, {0, 0, 8, 6}, 5),
               std::invalid_argument);
}

TEST(VerticalShiftCrop, RejectsBadWindowsAndInputs) {
  const StereoScene scene = MakeStereoScene(8, 6, 0);
  const auto crop = [&](const CropWindow& window, int dy) {
    return VerticalShiftCrop(scene.img0, scene.img1, scene.gt, window, dy);
  };
  EXPECT_THROW(crop({-1, 0, 4, 4}, 0), std::invalid_argument);
  EXPECT_THROW(crop({5, 0, 4, 4}, 0),
               std::invalid_argument);  // right edge 9 > 8
  EXPECT_THROW(crop({0, 3, 4, 4}, 0), std::invalid_argument);   // bottom 7 > 6
  EXPECT_THROW(crop({0, 0, 0, 4}, 0), std::invalid_argument);   // empty
  EXPECT_THROW(crop({0, 1, 4, 4}, 2), std::invalid_argument);   // img1 bottom 7
  EXPECT_THROW(crop({0, 1, 4, 4}, -2), std::invalid_argument);  // img1 top -1
  EXPECT_THROW(crop({0, 0, 4, 4}, std::numeric_limits<int>::max()),
               std::invalid_argument);
  EXPECT_THROW(crop({std::numeric_limits<int>::max(), 0, 4, 4}, 0),
               std::invalid_argument);
  EXPECT_NO_THROW(crop({4, 2, 4, 4}, 0));
  FlowField bad = scene.gt;
  bad.valid = cv::Mat();
  EXPECT_THROW(VerticalShiftCrop(scene.img0, scene.img1, bad, {0, 0, 4, 4}, 0),
               std::invalid_argument);
  bad = scene.gt;
  bad.flow = cv::Mat(6, 8, CV_32FC1, cv::Scalar(0));
  EXPECT_THROW(VerticalShiftCrop(scene.img0, scene.img1, bad, {0, 0, 4, 4}, 0),
               std::invalid_argument);
  EXPECT_THROW(
      VerticalShiftCrop(cv::Mat(), scene.img1, scene.gt, {0, 0, 4, 4}, 0),
      std::invalid_argument);
}

}  // namespace
}  // namespace panconvert
