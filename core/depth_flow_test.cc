#include "core/depth_flow.h"

#include "core/depth_flow_levels.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <string>
#include <utility>
#include <vector>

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

// Runs DepthPoseToFlow with the row kernels capped at `level` (0 scalar,
// 1 AVX2, 2 AVX-512); false when the processor lacks that level.
bool RunAtKernelLevel(int level,
                      const Camera& camera0,
                      const cv::Mat& depth0,
                      const Camera& camera1,
                      const Rigid3d& cam1_from_cam0,
                      DepthKind kind,
                      const cv::Mat& depth1,
                      const DepthToFlowOptions& options,
                      DepthToFlowResult* result) {
  if (level > internal::WidestDepthFlowKernelLevel()) return false;
  *result = internal::DepthPoseToFlowAtKernelLevel(
      level, camera0, depth0, camera1, cam1_from_cam0, kind, depth1, options);
  return true;
}

// Prints the vector levels this processor (or build) cannot run, which the
// byte comparisons then leave out.
void PrintLevelsNotRun() {
  const char* names[] = {"scalar", "AVX2", "AVX-512"};
  for (int level = internal::WidestDepthFlowKernelLevel() + 1;
       level <= internal::kAvx512DepthFlowKernel;
       ++level) {
    std::printf("kernel level %d (%s) not available here: not compared\n",
                level,
                names[level]);
  }
}

void ExpectByteIdentical(const DepthToFlowResult& a,
                         const DepthToFlowResult& b,
                         const std::string& what) {
  EXPECT_EQ(cv::norm(a.status, b.status, cv::NORM_INF), 0.0) << what;
  EXPECT_EQ(cv::norm(a.flow.valid, b.flow.valid, cv::NORM_INF), 0.0) << what;
  ASSERT_EQ(a.flow.flow.size(), b.flow.flow.size()) << what;
  const size_t bytes = a.flow.flow.total() * a.flow.flow.elemSize();
  EXPECT_EQ(std::memcmp(a.flow.flow.data, b.flow.flow.data, bytes), 0) << what;
}

TEST(DepthPoseToFlow, VectorAndScalarKernelsAreByteIdentical) {
  // Random depth maps (holes, NaNs, infinities, many occlusions), a generic
  // pose, a width that leaves a tail after the 8-pixel blocks and one wider
  // than a 256-pixel chunk; pinhole pairs (the kernels' pinhole fast path)
  // and a Hypersim tilt-shift camera 0 (the general path), both depth kinds,
  // with and without target depth. Every vector kernel the processor has
  // must give the scalar kernel's bytes.
  HypersimCamera tilt_shift;
  tilt_shift.width = 301;
  tilt_shift.height = 29;
  tilt_shift.cam_from_uv << 0.58, 0.015, -0.06,  //
      0.0, 0.435, 0.08,                          //
      0.05, -0.1, -1.0;
  const std::vector<std::pair<Camera, Camera>> pairs = {
      {PinholeCamera{37, 29, 40.0, 42.0, 18.3, 13.9},
       PinholeCamera{41, 23, 39.0, 41.0, 20.1, 11.2}},
      {PinholeCamera{301, 29, 300.0, 310.0, 150.3, 13.9},
       PinholeCamera{277, 31, 290.0, 300.0, 139.1, 15.2}},
      {tilt_shift, PinholeCamera{277, 31, 290.0, 300.0, 139.1, 15.2}},
  };
  const Rigid3d cam1_from_cam0{
      Eigen::AngleAxisd(0.05, Vector3d(0.2, 1.0, 0.1).normalized())
          .toRotationMatrix(),
      Vector3d(-0.2, 0.05, 0.1)};
  cv::RNG rng(12345);
  PrintLevelsNotRun();
  int vector_runs = 0;
  for (const auto& [camera0, camera1] : pairs) {
    cv::Mat depth0(Height(camera0), Width(camera0), CV_32FC1);
    cv::Mat depth1(Height(camera1), Width(camera1), CV_32FC1);
    rng.fill(depth0, cv::RNG::UNIFORM, 1.0, 4.0);
    rng.fill(depth1, cv::RNG::UNIFORM, 1.0, 4.0);
    depth0.at<float>(3, 4) = std::numeric_limits<float>::quiet_NaN();
    depth0.at<float>(5, 6) = 0.0f;
    depth0.at<float>(6, 7) = -1.0f;
    depth0.at<float>(7, 8) = std::numeric_limits<float>::infinity();
    depth1.at<float>(7, 8) = std::numeric_limits<float>::infinity();
    depth1.at<float>(9, 10) = -2.0f;
    depth1.row(depth1.rows - 1).setTo(std::numeric_limits<float>::quiet_NaN());
    for (DepthKind kind : {DepthKind::kPlanarZ, DepthKind::kRayDistance}) {
      for (bool occlusion : {true, false}) {
        DepthToFlowOptions options;
        options.occlusion_threshold = 0.2;
        const cv::Mat target = occlusion ? depth1 : cv::Mat();
        DepthToFlowResult scalar;
        ASSERT_TRUE(RunAtKernelLevel(0,
                                     camera0,
                                     depth0,
                                     camera1,
                                     cam1_from_cam0,
                                     kind,
                                     target,
                                     options,
                                     &scalar));
        EXPECT_GT(cv::countNonZero(scalar.flow.valid), 50);
        if (occlusion) {
          EXPECT_GT(CountStatus(scalar.status, CorrespondenceStatus::kOccluded),
                    50);
        }
        for (int level : {1, 2}) {
          DepthToFlowResult vector;
          if (!RunAtKernelLevel(level,
                                camera0,
                                depth0,
                                camera1,
                                cam1_from_cam0,
                                kind,
                                target,
                                options,
                                &vector)) {
            continue;
          }
          ++vector_runs;
          ExpectByteIdentical(
              vector,
              scalar,
              "level " + std::to_string(level) + ", " +
                  std::to_string(Width(camera0)) + " px, " +
                  (kind == DepthKind::kPlanarZ ? "planar" : "distance") +
                  (occlusion ? ", occlusion" : ""));
        }
      }
    }
  }
  if (vector_runs == 0) {
    GTEST_SKIP() << "no vector kernel on this processor or build";
  }
}

TEST(DepthPoseToFlow, VectorKernelsHandleTargetsOnTheLastColumn) {
  // Identity pose, same camera: every target lands on its own pixel, so some
  // of the last column hit x1 == width1 - 1 exactly, where the vector
  // kernels' pair loads read the left neighbour too and must ignore it.
  // depth1 is depth0 with the last column doubled (exact hits there are
  // occluded) and the last column's true values one column to the left (a
  // kernel that used the left neighbour would call them visible).
  // A multiple of 8 wide, so that the last column is not in the scalar tail.
  const PinholeCamera camera{48, 13, 50.0, 50.0, 23.0, 6.0};
  cv::RNG rng(7);
  cv::Mat depth0(13, 48, CV_32FC1);
  rng.fill(depth0, cv::RNG::UNIFORM, 1.0, 4.0);
  cv::Mat depth1 = depth0.clone();
  depth0.col(47).copyTo(depth1.col(46));
  depth1.col(47) *= 2.0;
  DepthToFlowResult no_target, scalar;
  ASSERT_TRUE(RunAtKernelLevel(0,
                               camera,
                               depth0,
                               camera,
                               Rigid3d(),
                               DepthKind::kPlanarZ,
                               cv::Mat(),
                               {},
                               &no_target));
  ASSERT_TRUE(RunAtKernelLevel(0,
                               camera,
                               depth0,
                               camera,
                               Rigid3d(),
                               DepthKind::kPlanarZ,
                               depth1,
                               {},
                               &scalar));
  // Exact hits: in view with flow exactly 0 (a nonzero difference would not
  // round to 0.0f); the occlusion test must reject them all.
  int exact_hits = 0;
  for (int y = 0; y < 13; ++y) {
    if (no_target.flow.valid.at<uint8_t>(y, 47) == kValid &&
        no_target.flow.flow.at<cv::Vec2f>(y, 47)[0] == 0.0f) {
      ++exact_hits;
      EXPECT_EQ(scalar.status.at<uint8_t>(y, 47),
                static_cast<uint8_t>(CorrespondenceStatus::kOccluded))
          << y;
    }
  }
  EXPECT_GT(exact_hits, 0);
  PrintLevelsNotRun();
  for (int level : {1, 2}) {
    DepthToFlowResult vector;
    if (RunAtKernelLevel(level,
                         camera,
                         depth0,
                         camera,
                         Rigid3d(),
                         DepthKind::kPlanarZ,
                         depth1,
                         {},
                         &vector)) {
      ExpectByteIdentical(vector, scalar, "level " + std::to_string(level));
    }
  }
}

}  // namespace
}  // namespace panconvert
