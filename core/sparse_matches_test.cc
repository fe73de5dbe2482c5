#include "core/sparse_matches.h"

#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

namespace panconvert {
namespace {

FlowField ConstantFlow(int width, int height, float u, float v) {
  return {cv::Mat(height, width, CV_32FC2, cv::Scalar(u, v)),
          cv::Mat(height, width, CV_8UC1, cv::Scalar(kValid))};
}

TEST(SparseMatches, ConsistentConstantFlowGivesOneMatchPerCell) {
  // img0 -> img1 by (3, 2); every target with x + 3 <= 39, y + 2 <= 29 is in
  // view. Cells 8 x 8 over 40 x 30: 5 x 4 cells, all with an in-view pixel.
  const FlowField fwd = ConstantFlow(40, 30, 3.0f, 2.0f);
  const FlowField bwd = ConstantFlow(40, 30, -3.0f, -2.0f);
  const cv::Mat confidence = ForwardBackwardConfidence(fwd, bwd);
  EXPECT_FLOAT_EQ(confidence.at<float>(0, 0), 1.0f);
  EXPECT_FLOAT_EQ(confidence.at<float>(27, 36), 1.0f);  // target (39, 29)
  EXPECT_FLOAT_EQ(confidence.at<float>(27, 37), 0.0f);  // target x = 40: out
  EXPECT_FLOAT_EQ(confidence.at<float>(28, 36), 0.0f);  // target y = 30: out

  const SparseMatches matches = ExtractSparseMatches(fwd, bwd);
  ASSERT_EQ(matches.size(), 20u);
  // Ties: the first pixel of each cell in row-major order.
  EXPECT_EQ(matches.points0[0], Vector2d(0, 0));
  EXPECT_EQ(matches.points0[1], Vector2d(8, 0));
  EXPECT_EQ(matches.points0[5], Vector2d(0, 8));
  for (size_t i = 0; i < matches.size(); ++i) {
    EXPECT_EQ(matches.points1[i], matches.points0[i] + Vector2d(3, 2));
    EXPECT_DOUBLE_EQ(matches.confidence[i], 1.0);
  }
}

TEST(SparseMatches, InconsistentFlowIsDroppedByTheConfidenceThreshold) {
  // |F + B| = 1 px: confidence 1 - tanh(0.1) = 0.9003.
  const FlowField fwd = ConstantFlow(40, 30, 3.0f, 2.0f);
  const FlowField bwd = ConstantFlow(40, 30, -3.0f, -1.0f);
  EXPECT_NEAR(ForwardBackwardConfidence(fwd, bwd).at<float>(5, 5),
              1.0 - std::tanh(0.1),
              1e-6);
  EXPECT_EQ(ExtractSparseMatches(fwd, bwd).size(), 0u);  // needs >= 0.95
  EXPECT_EQ(ExtractSparseMatches(fwd, bwd, {.min_confidence = 0.9}).size(),
            20u);
}

TEST(SparseMatches, InvalidPixelsOnEitherSideAreNeverMatched) {
  FlowField fwd = ConstantFlow(16, 8, 0.5f, 0.0f);
  FlowField bwd = ConstantFlow(16, 8, -0.5f, 0.0f);
  // Forward invalid at (0, 0); backward invalid at (5, 0), which the
  // bilinear lookup at (4.5, y) and (5.5, y) reads.
  fwd.valid.at<uint8_t>(0, 0) = kInvalid;
  bwd.valid.at<uint8_t>(0, 5) = kInvalid;
  const cv::Mat c = ForwardBackwardConfidence(fwd, bwd);
  EXPECT_EQ(c.at<float>(0, 0), 0.0f);
  EXPECT_EQ(c.at<float>(0, 4), 0.0f);
  EXPECT_EQ(c.at<float>(0, 5), 0.0f);
  EXPECT_FLOAT_EQ(c.at<float>(0, 3), 1.0f);
  EXPECT_FLOAT_EQ(c.at<float>(1, 4), 1.0f);
  // Cell (0..7, 0..7): first valid pixel in row-major order is (1, 0).
  const SparseMatches m = ExtractSparseMatches(fwd, bwd);
  ASSERT_EQ(m.size(), 2u);
  EXPECT_EQ(m.points0[0], Vector2d(1, 0));
  EXPECT_EQ(m.points0[1], Vector2d(8, 0));
}

TEST(SparseMatches, MaxMatchesKeepsTheMostConfident) {
  // Backward error grows with the column: cells further right are worse.
  const FlowField fwd = ConstantFlow(32, 8, 0.0f, 0.0f);
  FlowField bwd = ConstantFlow(32, 8, 0.0f, 0.0f);
  for (int y = 0; y < 8; ++y) {
    for (int x = 0; x < 32; ++x) {
      bwd.flow.at<cv::Vec2f>(y, x) = cv::Vec2f(0.0f, 0.01f * x);
    }
  }
  const SparseMatches m = ExtractSparseMatches(
      fwd, bwd, {.min_confidence = 0.0, .grid_step = 8, .max_matches = 2});
  ASSERT_EQ(m.size(), 2u);
  EXPECT_EQ(m.points0[0], Vector2d(0, 0));
  EXPECT_EQ(m.points0[1], Vector2d(8, 0));
  EXPECT_GT(m.confidence[0], m.confidence[1]);
}

TEST(SparseMatches, RejectsBadInput) {
  const FlowField f = ConstantFlow(8, 8, 0.0f, 0.0f);
  EXPECT_THROW(ExtractSparseMatches(f, f, {.grid_step = 0}),
               std::invalid_argument);
  EXPECT_THROW(ExtractSparseMatches(f, f, {.max_matches = 0}),
               std::invalid_argument);
  EXPECT_THROW(ExtractSparseMatches(f, f, {.min_confidence = 1.5}),
               std::invalid_argument);
  EXPECT_THROW(ExtractSparseMatches(f, f, {.confidence_coefficient = 0.0}),
               std::invalid_argument);
  FlowField bad = f;
  bad.valid = cv::Mat(4, 4, CV_8UC1, cv::Scalar(kValid));
  EXPECT_THROW(ExtractSparseMatches(bad, f), std::invalid_argument);
  EXPECT_THROW(ExtractSparseMatches({cv::Mat(8, 8, CV_32FC1), {}}, f),
               std::invalid_argument);
}

}  // namespace
}  // namespace panconvert
