#include "readers/posed_conversion.h"

#include "readers/reader_test_util.h"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>

namespace panconvert {
namespace {

// Depth of every kind a map can hold: mostly a slanted surface at 1 - 9 m,
// with zeros, negatives, NaN, infinities, denormals and huge values.
cv::Mat MixedDepth(int width, int height, uint32_t seed) {
  cv::Mat depth(height, width, CV_32FC1);
  const float specials[] = {0.0f,
                            -0.0f,
                            -1.0f,
                            std::numeric_limits<float>::quiet_NaN(),
                            std::numeric_limits<float>::infinity(),
                            -std::numeric_limits<float>::infinity(),
                            std::numeric_limits<float>::denorm_min(),
                            1e30f,
                            1e-30f};
  uint32_t state = seed;
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      state = state * 1664525u + 1013904223u;
      const uint32_t r = state >> 8;
      depth.at<float>(y, x) =
          r % 13 == 0 ? specials[(r / 13) % 9]
                      : 1.0f + 8.0f * static_cast<float>(r % 1000) / 1000.0f;
    }
  }
  return depth;
}

Rigid3d TiltedPose() {
  Rigid3d pose;
  pose.rotation =
      Eigen::AngleAxisd(0.08, Vector3d(0.3, 1.0, 0.2).normalized()).matrix();
  pose.translation = Vector3d(0.4, -0.1, 0.2);
  return pose;
}

// AssembleSample skips FinalizeFlowField after ReprojectPosedPair where the
// flow cannot leave img0's bound: for both depth kinds, cameras of one size
// and an img1 of exactly twice img0's larger side, every kind of depth value.
TEST(PosedConversion, ReprojectedFlowIsAlreadyFinal) {
  const PinholeCamera camera0 =
      PinholeCamera::SquarePixels(64, 48, 50.0, 31.5, 23.5);
  const PinholeCamera same = camera0;
  // Side 128 = 2 x 64, the principal point far right: flow up to ~ +100 px.
  const PinholeCamera twice =
      PinholeCamera::SquarePixels(128, 96, 50.0, 100.0, 47.5);
  // Threshold 100: almost every in-view pixel is visible; 0.01: random
  // target depths occlude most of them.
  for (const double threshold : {100.0, 0.01}) {
    for (const DepthKind kind :
         {DepthKind::kPlanarZ, DepthKind::kRayDistance}) {
      for (const PinholeCamera& camera1 : {same, twice}) {
        const PosedFlowRule rule{kind, threshold, "test rule", "m", ""};
        SampleParts parts;
        ReprojectPosedPair({camera0, camera1, TiltedPose()},
                           MixedDepth(64, 48, 7),
                           MixedDepth(camera1.width, camera1.height, 11),
                           rule,
                           parts);
        EXPECT_TRUE(parts.flow_final) << camera1.width;
        EXPECT_GT(cv::countNonZero(parts.flow.valid),
                  threshold > 1.0 ? 64 * 48 / 2 : 20);
        testing::ExpectFinalizeChangesNothing(
            parts.flow, "camera1 " + std::to_string(camera1.width));
      }
    }
  }
}

// An img1 over twice img0's larger side can hold flow beyond the bound: that
// flow is left to FinalizeFlowField, which invalidates it.
TEST(PosedConversion, FlowOntoAMuchLargerImageIsFinalized) {
  const PinholeCamera camera0 =
      PinholeCamera::SquarePixels(40, 30, 40.0, 19.5, 14.5);
  // Principal point at x = 380: every pixel lands about 360 px to the right,
  // beyond the bound of 2 x 40 = 80 px.
  const PinholeCamera camera1 =
      PinholeCamera::SquarePixels(400, 30, 40.0, 380.0, 14.5);
  cv::Mat depth0(30, 40, CV_32FC1, cv::Scalar(2.0f));
  cv::Mat depth1(30, 400, CV_32FC1, cv::Scalar(2.0f));
  SampleParts parts;
  ReprojectPosedPair({camera0, camera1, Rigid3d()},
                     depth0,
                     depth1,
                     {DepthKind::kPlanarZ, 0.01, "test rule", "m", ""},
                     parts);
  EXPECT_FALSE(parts.flow_final);
  const FlowField finalized = testing::FinalizedCopy(parts.flow);
  EXPECT_GT(cv::countNonZero(parts.flow.valid), 0);
  EXPECT_EQ(finalized.bound_invalidated,
            static_cast<uint64_t>(cv::countNonZero(parts.flow.valid)));
}

}  // namespace
}  // namespace panconvert
