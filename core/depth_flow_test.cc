#include "core/depth_flow.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>

namespace panconvert {
namespace {

const PinholeCamera kCamera{64, 48, 100.0, 110.0, 31.5, 23.5};

cv::Mat ConstantDepth(float z) {
  return cv::Mat(48, 64, CV_32FC1, cv::Scalar(z));
}

int CountStatus(const cv::Mat& status, CorrespondenceStatus s) {
  return cv::countNonZero(status == static_cast<int>(s));
}

TEST(DepthPoseToFlow, IdentityPoseGivesZeroFlow) {
  const cv::Mat depth = ConstantDepth(5.0f);
  const auto r = DepthPoseToFlow(
      kCamera, depth, kCamera, Rigid3d(), DepthKind::kPlanarZ, depth);
  EXPECT_EQ(cv::countNonZero(r.flow.valid), 64 * 48);
  EXPECT_LT(cv::norm(r.flow.flow, cv::NORM_INF), 1e-5);
}

TEST(DepthPoseToFlow, StereoBaselineOnFrontoParallelPlane) {
  // Camera 1 is 0.5 m to the right: x1 = x0 - fx * b / z = x0 - 6.25
  // (a fractional shift keeps every target off the image border).
  const double b = 0.5, z = 8.0;
  const Rigid3d cam1_from_cam0{Matrix3d::Identity(), Vector3d(-b, 0, 0)};
  const auto r = DepthPoseToFlow(
      kCamera, ConstantDepth(z), kCamera, cam1_from_cam0, DepthKind::kPlanarZ);
  const float expected_u = static_cast<float>(-100.0 * b / z);
  int valid = 0;
  for (int y = 0; y < 48; ++y) {
    for (int x = 0; x < 64; ++x) {
      const auto status =
          static_cast<CorrespondenceStatus>(r.status.at<uint8_t>(y, x));
      if (x >= 7) {
        ASSERT_EQ(status, CorrespondenceStatus::kValid) << x << "," << y;
        EXPECT_NEAR(r.flow.flow.at<cv::Vec2f>(y, x)[0], expected_u, 1e-5);
        EXPECT_NEAR(r.flow.flow.at<cv::Vec2f>(y, x)[1], 0.0f, 1e-5);
        ++valid;
      } else {
        EXPECT_EQ(status, CorrespondenceStatus::kOutOfView) << x << "," << y;
        EXPECT_EQ(r.flow.flow.at<cv::Vec2f>(y, x), cv::Vec2f(0, 0));
      }
    }
  }
  EXPECT_EQ(valid, 57 * 48);
}

TEST(DepthPoseToFlow, InvalidDepthValues) {
  cv::Mat depth = ConstantDepth(3.0f);
  depth.at<float>(0, 0) = std::numeric_limits<float>::quiet_NaN();
  depth.at<float>(0, 1) = 0.0f;
  depth.at<float>(0, 2) = -1.0f;
  depth.at<float>(0, 3) = std::numeric_limits<float>::infinity();
  const auto r = DepthPoseToFlow(
      kCamera, depth, kCamera, Rigid3d(), DepthKind::kRayDistance, depth);
  EXPECT_EQ(CountStatus(r.status, CorrespondenceStatus::kNoDepth), 4);
  for (int x = 0; x < 4; ++x) {
    EXPECT_EQ(r.flow.valid.at<uint8_t>(0, x), kInvalid);
    EXPECT_EQ(r.flow.flow.at<cv::Vec2f>(0, x), cv::Vec2f(0, 0));
  }
  // A target map that sees nothing near p1 cannot confirm visibility.
  cv::Mat empty_target(
      48, 64, CV_32FC1, cv::Scalar(std::numeric_limits<float>::quiet_NaN()));
  const auto r2 = DepthPoseToFlow(kCamera,
                                  ConstantDepth(3.0f),
                                  kCamera,
                                  Rigid3d(),
                                  DepthKind::kPlanarZ,
                                  empty_target);
  EXPECT_EQ(CountStatus(r2.status, CorrespondenceStatus::kOccluded), 64 * 48);
}

TEST(DepthPoseToFlow, BehindTargetCamera) {
  // Camera 1 turned around (180 degrees about y): everything is behind it.
  const Rigid3d turned{
      Eigen::AngleAxisd(M_PI, Vector3d::UnitY()).toRotationMatrix(),
      Vector3d::Zero()};
  const auto r = DepthPoseToFlow(
      kCamera, ConstantDepth(2.0f), kCamera, turned, DepthKind::kPlanarZ);
  EXPECT_EQ(CountStatus(r.status, CorrespondenceStatus::kBehindTarget),
            64 * 48);
}

TEST(DepthPoseToFlow, OcclusionThreshold) {
  cv::Mat target = ConstantDepth(4.0f);
  target(cv::Rect(10, 10, 8, 8)).setTo(3.0f);   // a closer surface: occludes
  target(cv::Rect(40, 20, 8, 8)).setTo(4.02f);  // within 1 %: visible
  const auto r = DepthPoseToFlow(kCamera,
                                 ConstantDepth(4.0f),
                                 kCamera,
                                 Rigid3d(),
                                 DepthKind::kPlanarZ,
                                 target);
  // p1 = p0: of the four neighbours of an integer position, one lies beyond
  // the block's edge on one side and still sees depth 4, so an 8x8 block
  // hides 7x7 pixels (the closest-of-four rule is deliberate: it keeps
  // correspondences at the edges of surfaces that are merely resampled).
  EXPECT_EQ(CountStatus(r.status, CorrespondenceStatus::kOccluded), 49);
  EXPECT_EQ(r.status.at<uint8_t>(12, 12),
            static_cast<uint8_t>(CorrespondenceStatus::kOccluded));
  EXPECT_EQ(r.status.at<uint8_t>(22, 42),
            static_cast<uint8_t>(CorrespondenceStatus::kValid));
  DepthToFlowOptions strict;
  strict.occlusion_threshold = 0.001;
  const auto r2 = DepthPoseToFlow(kCamera,
                                  ConstantDepth(4.0f),
                                  kCamera,
                                  Rigid3d(),
                                  DepthKind::kPlanarZ,
                                  target,
                                  strict);
  EXPECT_EQ(CountStatus(r2.status, CorrespondenceStatus::kOccluded), 98);
}

TEST(DepthPoseToFlow, RejectsBadArguments) {
  EXPECT_THROW(DepthPoseToFlow(
                   kCamera, cv::Mat(), kCamera, Rigid3d(), DepthKind::kPlanarZ),
               std::invalid_argument);
  EXPECT_THROW(DepthPoseToFlow(kCamera,
                               cv::Mat(10, 10, CV_32FC1),
                               kCamera,
                               Rigid3d(),
                               DepthKind::kPlanarZ),
               std::invalid_argument);
  EXPECT_THROW(DepthPoseToFlow(kCamera,
                               ConstantDepth(1.0f),
                               kCamera,
                               Rigid3d(),
                               DepthKind::kPlanarZ,
                               cv::Mat(3, 3, CV_32FC1)),
               std::invalid_argument);
  Rigid3d not_rigid;
  not_rigid.rotation(0, 0) = 2.0;
  EXPECT_THROW(DepthPoseToFlow(kCamera,
                               ConstantDepth(1.0f),
                               kCamera,
                               not_rigid,
                               DepthKind::kPlanarZ),
               std::invalid_argument);
  cv::Mat flow(48, 64, CV_32FC2, cv::Scalar(0.0f, 0.0f));
  EXPECT_THROW(FlowPoseToDepth(flow, cv::Mat(), kCamera, kCamera, not_rigid),
               std::invalid_argument);
  PinholeCamera singular = kCamera;
  singular.fy = 0.0;
  EXPECT_THROW(DepthPoseToFlow(singular,
                               ConstantDepth(1.0f),
                               kCamera,
                               Rigid3d(),
                               DepthKind::kPlanarZ),
               std::invalid_argument);
}

TEST(DistanceToPlanarDepth, PinholeRays) {
  const cv::Mat r = ConstantDepth(10.0f);
  const cv::Mat z = DistanceToPlanarDepth(kCamera, r);
  // Pixel (0, 0): ray ((0 - 31.5) / 100, (0 - 23.5) / 110, 1).
  const double rx = -0.315, ry = -23.5 / 110.0;
  EXPECT_NEAR(
      z.at<float>(0, 0), 10.0 / std::sqrt(rx * rx + ry * ry + 1.0), 1e-5);
  EXPECT_LT(z.at<float>(0, 0), 10.0f);
  EXPECT_THROW(DistanceToPlanarDepth(kCamera, cv::Mat(2, 2, CV_32FC1)),
               std::invalid_argument);
}

TEST(FlowPoseToDepth, StereoRecoversDepth) {
  // u = -fx b / z = -100 * 2 / 5 = -40 px (the gate needs u^2 > 0.4 fx = 40).
  const double b = 2.0, z = 5.0;
  const Rigid3d cam1_from_cam0{Matrix3d::Identity(), Vector3d(-b, 0, 0)};
  cv::Mat flow(48, 64, CV_32FC2, cv::Scalar(-40.0f, 0.0f));
  const auto r =
      FlowPoseToDepth(flow, cv::Mat(), kCamera, kCamera, cam1_from_cam0);
  EXPECT_EQ(cv::countNonZero(r.valid), 64 * 48);
  EXPECT_NEAR(r.depth.at<float>(20, 20), z, 1e-6);
  // Small parallax fails the degeneracy gate.
  cv::Mat small(48, 64, CV_32FC2, cv::Scalar(-2.0f, 0.0f));
  const auto r2 =
      FlowPoseToDepth(small, cv::Mat(), kCamera, kCamera, cam1_from_cam0);
  EXPECT_EQ(cv::countNonZero(r2.valid), 0);
  EXPECT_EQ(r2.depth.at<float>(3, 3), 0.0f);
  FlowToDepthOptions lenient;
  lenient.min_parallax_factor = 0.0;
  const auto r3 = FlowPoseToDepth(
      small, cv::Mat(), kCamera, kCamera, cam1_from_cam0, lenient);
  EXPECT_NEAR(r3.depth.at<float>(3, 3), 100.0, 1e-4);
  // Flow pointing the wrong way gives negative depth: invalid.
  cv::Mat wrong(48, 64, CV_32FC2, cv::Scalar(40.0f, 0.0f));
  EXPECT_EQ(
      cv::countNonZero(
          FlowPoseToDepth(wrong, cv::Mat(), kCamera, kCamera, cam1_from_cam0)
              .valid),
      0);
}

TEST(FlowPoseToDepth, ZeroBaselineIsDegenerate) {
  cv::Mat flow(48, 64, CV_32FC2, cv::Scalar(0.0f, 0.0f));
  const auto r = FlowPoseToDepth(flow, cv::Mat(), kCamera, kCamera, Rigid3d());
  EXPECT_EQ(cv::countNonZero(r.valid), 0);
}

TEST(DepthPoseToFlow, VectorAndScalarKernelsAreByteIdentical) {
  // Random depth maps (holes, NaNs, infinities, many occlusions), a generic
  // pose and a width that leaves a tail after the 4-pixel blocks. Where the
  // processor has no AVX2 both runs take the scalar path and this still holds.
  const PinholeCamera camera0{37, 29, 40.0, 42.0, 18.3, 13.9};
  const PinholeCamera camera1{41, 23, 39.0, 41.0, 20.1, 11.2};
  cv::RNG rng(12345);
  cv::Mat depth0(29, 37, CV_32FC1), depth1(23, 41, CV_32FC1);
  rng.fill(depth0, cv::RNG::UNIFORM, 1.0, 4.0);
  rng.fill(depth1, cv::RNG::UNIFORM, 1.0, 4.0);
  depth0.at<float>(3, 4) = std::numeric_limits<float>::quiet_NaN();
  depth0.at<float>(5, 6) = 0.0f;
  depth1.at<float>(7, 8) = std::numeric_limits<float>::infinity();
  depth1.row(22).setTo(std::numeric_limits<float>::quiet_NaN());
  const Rigid3d cam1_from_cam0{
      Eigen::AngleAxisd(0.05, Vector3d(0.2, 1.0, 0.1).normalized())
          .toRotationMatrix(),
      Vector3d(-0.2, 0.05, 0.1)};
  for (DepthKind kind : {DepthKind::kPlanarZ, DepthKind::kRayDistance}) {
    DepthToFlowOptions options;
    options.occlusion_threshold = 0.2;
    const auto vector = DepthPoseToFlow(
        camera0, depth0, camera1, cam1_from_cam0, kind, depth1, options);
    internal::ForceScalarKernelsForTesting(true);
    const auto scalar = DepthPoseToFlow(
        camera0, depth0, camera1, cam1_from_cam0, kind, depth1, options);
    internal::ForceScalarKernelsForTesting(false);
    EXPECT_GT(cv::countNonZero(scalar.flow.valid), 50);
    EXPECT_GT(CountStatus(scalar.status, CorrespondenceStatus::kOccluded), 50);
    EXPECT_EQ(cv::norm(vector.status, scalar.status, cv::NORM_INF), 0.0);
    EXPECT_EQ(cv::norm(vector.flow.valid, scalar.flow.valid, cv::NORM_INF),
              0.0);
    const size_t bytes = scalar.flow.flow.total() * scalar.flow.flow.elemSize();
    EXPECT_EQ(std::memcmp(vector.flow.flow.data, scalar.flow.flow.data, bytes),
              0);
  }
}

}  // namespace
}  // namespace panconvert
