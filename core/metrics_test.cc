#include "core/metrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

namespace panconvert {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();

cv::Mat FlowRow(const std::vector<cv::Vec2f>& values) {
  cv::Mat flow(1, static_cast<int>(values.size()), CV_32FC2);
  for (size_t i = 0; i < values.size(); ++i) {
    flow.at<cv::Vec2f>(0, static_cast<int>(i)) = values[i];
  }
  return flow;
}

cv::Mat ScalarRow(const std::vector<float>& values) {
  cv::Mat row(1, static_cast<int>(values.size()), CV_32FC1);
  for (size_t i = 0; i < values.size(); ++i) {
    row.at<float>(0, static_cast<int>(i)) = values[i];
  }
  return row;
}

TEST(FlowMetrics, HandComputedTwoByTwo) {
  // Errors: 0.5, 0, 5, 4; |gt|: 0, 5, 10, 100.
  const cv::Mat gt = (cv::Mat_<cv::Vec2f>(2, 2) << cv::Vec2f(0, 0),
                      cv::Vec2f(3, 4),
                      cv::Vec2f(10, 0),
                      cv::Vec2f(100, 0));
  const cv::Mat pred = (cv::Mat_<cv::Vec2f>(2, 2) << cv::Vec2f(0.5f, 0),
                        cv::Vec2f(3, 4),
                        cv::Vec2f(13, 4),
                        cv::Vec2f(100, 4));
  const FlowMetrics m = EvaluateFlow(pred, gt);
  EXPECT_EQ(m.count, 4);
  EXPECT_DOUBLE_EQ(m.epe, 9.5 / 4);
  EXPECT_DOUBLE_EQ(m.outlier_1px, 0.5);
  EXPECT_DOUBLE_EQ(m.outlier_3px, 0.5);
  EXPECT_DOUBLE_EQ(m.outlier_5px, 0.0);  // 5 is not > 5
  EXPECT_DOUBLE_EQ(m.accuracy_1px, 0.5);
  EXPECT_DOUBLE_EQ(m.fl_all,
                   0.25);  // only err 5 at |gt| 10 (4 % of 100 is not)

  // The mask removes the last pixel.
  const cv::Mat valid = (cv::Mat_<uint8_t>(2, 2) << 255, 1, 255, 0);
  const FlowMetrics masked = EvaluateFlow(pred, gt, valid);
  EXPECT_EQ(masked.count, 3);
  EXPECT_DOUBLE_EQ(masked.epe, 5.5 / 3);
  EXPECT_DOUBLE_EQ(masked.fl_all, 1.0 / 3);
}

TEST(FlowMetrics, KittiFlThresholdBoundaries) {
  // Outlier iff err > 3 px AND err / |gt| > 5 %.
  const cv::Mat gt = FlowRow({{0, 0},
                              {0, 0},
                              {100, 0},
                              {100, 0},
                              {100, 0},
                              {10, 0},
                              {60, 80},
                              {60, 80}});
  const cv::Mat pred = FlowRow({{3, 0},         // err 3: not > 3
                                {3.5f, 0},      // err 3.5, |gt| 0: outlier
                                {105, 0},       // err 5 = exactly 5 %: not
                                {105.5f, 0},    // 5.5 %: outlier
                                {104, 0},       // > 3 px but 4 %: not
                                {13, 0},        // 30 % but err 3: not
                                {63, 84},       // err 5 of |gt| 100: not
                                {63.5f, 84}});  // err > 5 of 100: outlier
  const FlowMetrics m = EvaluateFlow(pred, gt);
  EXPECT_EQ(m.count, 8);
  EXPECT_DOUBLE_EQ(m.fl_all, 3.0 / 8);
  EXPECT_DOUBLE_EQ(m.outlier_3px,
                   6.0 / 8);  // all but the two errors of exactly 3
  EXPECT_DOUBLE_EQ(m.outlier_5px, 2.0 / 8);  // 5.5 and |(3.5, 4)|
}

TEST(FlowMetrics, AccuracyAndOutlierAtOnePixel) {
  const cv::Mat gt = FlowRow({{0, 0}, {0, 0}, {0, 0}});
  const cv::Mat pred = FlowRow({{1, 0}, {0.5f, 0}, {0, 2}});
  const FlowMetrics m = EvaluateFlow(pred, gt);
  EXPECT_DOUBLE_EQ(m.accuracy_1px, 1.0 / 3);  // err < 1
  EXPECT_DOUBLE_EQ(m.outlier_1px, 1.0 / 3);   // err > 1
}

TEST(FlowMetrics, EmptyMaskGivesZeroCountAndNaN) {
  const cv::Mat flow(2, 2, CV_32FC2, cv::Scalar(1, 1));
  const cv::Mat none(2, 2, CV_8UC1, cv::Scalar(0));
  const FlowMetrics m = EvaluateFlow(flow, flow, none);
  EXPECT_EQ(m.count, 0);
  EXPECT_TRUE(std::isnan(m.epe));
  EXPECT_TRUE(std::isnan(m.outlier_1px));
  EXPECT_TRUE(std::isnan(m.accuracy_1px));
  EXPECT_TRUE(std::isnan(m.fl_all));
  EXPECT_EQ(FlowMetricsAccumulator().Result().count, 0);
  EXPECT_TRUE(std::isnan(FlowMetricsAccumulator().Result().epe));
}

TEST(FlowMetrics, NonFiniteValues) {
  // NaN GT is skipped; a NaN prediction is an infinite error.
  const cv::Mat gt = FlowRow({{kNaN, 0}, {1, 1}, {1, 1}});
  const cv::Mat pred = FlowRow({{0, 0}, {kNaN, 1}, {1, 1}});
  const FlowMetrics m = EvaluateFlow(pred, gt);
  EXPECT_EQ(m.count, 2);
  EXPECT_TRUE(std::isinf(m.epe));
  EXPECT_DOUBLE_EQ(m.outlier_5px, 0.5);
  EXPECT_DOUBLE_EQ(m.fl_all, 0.5);
  EXPECT_DOUBLE_EQ(m.accuracy_1px, 0.5);
}

TEST(FlowMetrics, MergeEqualsOneAccumulator) {
  const cv::Mat gt = FlowRow({{0, 0}, {10, 0}, {2, 2}, {100, 0}, {-5, 3}});
  const cv::Mat pred =
      FlowRow({{0.25f, 0}, {14, 0}, {2, 2}, {107, 0}, {-5, 6.5f}});
  FlowMetricsAccumulator all;
  all.Add(pred, gt);
  FlowMetricsAccumulator left;
  FlowMetricsAccumulator right;
  left.Add(pred.colRange(0, 2), gt.colRange(0, 2));
  right.Add(pred.colRange(2, 5), gt.colRange(2, 5));
  left.Merge(right);
  const FlowMetrics a = all.Result();
  const FlowMetrics b = left.Result();
  EXPECT_EQ(a.count, 5);
  EXPECT_EQ(b.count, a.count);
  EXPECT_DOUBLE_EQ(b.epe, a.epe);
  EXPECT_EQ(b.outlier_1px, a.outlier_1px);
  EXPECT_EQ(b.outlier_3px, a.outlier_3px);
  EXPECT_EQ(b.fl_all, a.fl_all);
  EXPECT_DOUBLE_EQ(a.fl_all, 3.0 / 5);  // 4 of 10, 7 of 100, 3.5 of 5.8
}

TEST(FlowMetrics, RejectsBadArguments) {
  const cv::Mat flow(2, 2, CV_32FC2, cv::Scalar(0, 0));
  FlowMetricsAccumulator accumulator;
  EXPECT_THROW(accumulator.Add(flow, cv::Mat()), std::invalid_argument);
  EXPECT_THROW(accumulator.Add(cv::Mat(), flow), std::invalid_argument);
  EXPECT_THROW(accumulator.Add(flow, cv::Mat(2, 3, CV_32FC2)),
               std::invalid_argument);
  EXPECT_THROW(accumulator.Add(flow, cv::Mat(2, 2, CV_32FC1)),
               std::invalid_argument);
  EXPECT_THROW(accumulator.Add(flow, flow, cv::Mat(2, 2, CV_32FC1)),
               std::invalid_argument);
  EXPECT_THROW(accumulator.Add(flow, flow, cv::Mat(3, 2, CV_8UC1)),
               std::invalid_argument);
  EXPECT_EQ(accumulator.count(), 0);
}

TEST(DisparityMetrics, HandComputedTwoByTwo) {
  // Errors 1, 3, 4, 0.5.
  const cv::Mat gt = (cv::Mat_<float>(2, 2) << 10, 50, 100, 0);
  const cv::Mat pred = (cv::Mat_<float>(2, 2) << 11, 53, 104, 0.5f);
  const DisparityMetrics m = EvaluateDisparity(pred, gt);
  EXPECT_EQ(m.count, 4);
  EXPECT_DOUBLE_EQ(m.epe, 8.5 / 4);
  EXPECT_DOUBLE_EQ(m.bad_1, 0.5);  // 1 is not > 1
  EXPECT_DOUBLE_EQ(m.bad_2, 0.5);
  EXPECT_DOUBLE_EQ(m.bad_3, 0.25);
  EXPECT_DOUBLE_EQ(m.d1, 0.0);  // 4 px of 100 is 4 %
}

TEST(DisparityMetrics, KittiD1ThresholdBoundaries) {
  const cv::Mat gt = ScalarRow({20, 60, 80, 80, 0});
  const cv::Mat pred = ScalarRow({24,       // 4 px, 20 %: outlier
                                  63,       // 3 px: not
                                  84,       // exactly 5 %: not
                                  84.5f,    // 5.6 %: outlier
                                  3.25f});  // gt 0, 3.25 px: outlier
  const DisparityMetrics m = EvaluateDisparity(pred, gt);
  EXPECT_EQ(m.count, 5);
  EXPECT_DOUBLE_EQ(m.d1, 3.0 / 5);
  EXPECT_DOUBLE_EQ(m.bad_3, 4.0 / 5);
}

TEST(DisparityMetrics, MaskNaNAndMerge) {
  const cv::Mat gt = ScalarRow({10, kNaN, 10, 10});
  const cv::Mat pred = ScalarRow({12, 10, kInf, 10});
  const cv::Mat valid = (cv::Mat_<uint8_t>(1, 4) << 255, 255, 255, 0);
  DisparityMetricsAccumulator accumulator;
  accumulator.Add(pred, gt, valid);
  EXPECT_EQ(accumulator.count(), 2);  // NaN gt and masked pixel skipped
  DisparityMetricsAccumulator other;
  other.Add(ScalarRow({1}), ScalarRow({1}));
  accumulator.Merge(other);
  const DisparityMetrics m = accumulator.Result();
  EXPECT_EQ(m.count, 3);
  EXPECT_TRUE(std::isinf(m.epe));
  EXPECT_DOUBLE_EQ(m.bad_1, 2.0 / 3);
  EXPECT_DOUBLE_EQ(m.bad_3, 1.0 / 3);

  const DisparityMetrics none =
      EvaluateDisparity(ScalarRow({1, 2}),
                        ScalarRow({1, 2}),
                        cv::Mat(1, 2, CV_8UC1, cv::Scalar(0)));
  EXPECT_EQ(none.count, 0);
  EXPECT_TRUE(std::isnan(none.epe));
  EXPECT_TRUE(std::isnan(none.d1));
  EXPECT_THROW(EvaluateDisparity(ScalarRow({1}), ScalarRow({1, 2})),
               std::invalid_argument);
  EXPECT_THROW(EvaluateDisparity(FlowRow({{1, 0}}), FlowRow({{1, 0}})),
               std::invalid_argument);
}

TEST(DepthMetrics, HandComputedTwoByTwo) {
  // (p, g): (1.5, 1), (2, 2), (2, 4); gt 0 is skipped.
  const cv::Mat gt = (cv::Mat_<float>(2, 2) << 1, 2, 4, 0);
  const cv::Mat pred = (cv::Mat_<float>(2, 2) << 1.5f, 2, 2, 5);
  const DepthMetrics m = EvaluateDepth(pred, gt);
  EXPECT_EQ(m.count, 3);
  EXPECT_DOUBLE_EQ(m.abs_rel, (0.5 + 0.0 + 0.5) / 3);
  EXPECT_DOUBLE_EQ(m.sq_rel, (0.25 + 0.0 + 1.0) / 3);
  EXPECT_DOUBLE_EQ(m.rmse, std::sqrt((0.25 + 0.0 + 4.0) / 3));
  const double l1 = std::log(1.5);
  const double l3 = std::log(0.5);
  EXPECT_DOUBLE_EQ(m.rmse_log, std::sqrt((l1 * l1 + l3 * l3) / 3));
  EXPECT_DOUBLE_EQ(m.delta_1, 1.0 / 3);  // ratios 1.5, 1, 2
  EXPECT_DOUBLE_EQ(m.delta_2, 2.0 / 3);  // 1.5 < 1.5625
  EXPECT_DOUBLE_EQ(m.delta_3, 2.0 / 3);  // 2 > 1.953125
}

TEST(DepthMetrics, NonPositivePredictionIsClampedToMinDepth) {
  // pred -1, 0 and NaN all count as min_depth = 1e-3.
  const cv::Mat gt = ScalarRow({2, 2, 2});
  const cv::Mat pred = ScalarRow({-1, 0, kNaN});
  const DepthMetrics m = EvaluateDepth(pred, gt);
  EXPECT_EQ(m.count, 3);
  EXPECT_DOUBLE_EQ(m.abs_rel, (2.0 - 1e-3) / 2.0);
  EXPECT_DOUBLE_EQ(m.rmse, 2.0 - 1e-3);
  EXPECT_NEAR(m.rmse_log, std::log(2.0 / 1e-3), 1e-12);
  EXPECT_EQ(m.delta_3, 0.0);
}

TEST(DepthMetrics, DepthRange) {
  DepthMetricsOptions kitti;
  kitti.max_depth = 80.0;
  // gt 5e-4 (below min), 80 (not < max), inf, NaN, -3 are skipped;
  // pred 100 at gt 79 is clamped to 80.
  const cv::Mat gt = ScalarRow({5e-4f, 80, kInf, kNaN, -3, 79});
  const cv::Mat pred = ScalarRow({1, 1, 1, 1, 1, 100});
  const DepthMetrics m = EvaluateDepth(pred, gt, cv::Mat(), kitti);
  EXPECT_EQ(m.count, 1);
  EXPECT_DOUBLE_EQ(m.rmse, 1.0);
  EXPECT_DOUBLE_EQ(m.abs_rel, 1.0 / 79);
  // Without a maximum, the prediction is used as is.
  EXPECT_DOUBLE_EQ(EvaluateDepth(pred, gt).rmse,
                   std::sqrt((79.0 * 79.0 + 21.0 * 21.0) / 2));
}

TEST(DepthMetrics, MergeAndEmpty) {
  const cv::Mat gt = ScalarRow({1, 2, 4, 8});
  const cv::Mat pred = ScalarRow({1.1f, 2.5f, 3, 8});
  DepthMetricsAccumulator all;
  all.Add(pred, gt);
  DepthMetricsAccumulator part;
  DepthMetricsAccumulator rest;
  part.Add(pred.colRange(0, 1), gt.colRange(0, 1));
  rest.Add(pred.colRange(1, 4), gt.colRange(1, 4));
  part.Merge(rest);
  EXPECT_EQ(part.Result().count, 4);
  EXPECT_DOUBLE_EQ(part.Result().abs_rel, all.Result().abs_rel);
  EXPECT_DOUBLE_EQ(part.Result().rmse_log, all.Result().rmse_log);
  EXPECT_EQ(part.Result().delta_1, all.Result().delta_1);

  const DepthMetrics none =
      EvaluateDepth(pred, gt, cv::Mat(1, 4, CV_8UC1, cv::Scalar(0)));
  EXPECT_EQ(none.count, 0);
  EXPECT_TRUE(std::isnan(none.abs_rel));
  EXPECT_TRUE(std::isnan(none.rmse));
  EXPECT_TRUE(std::isnan(none.delta_1));

  DepthMetricsOptions other_range;
  other_range.max_depth = 80.0;
  DepthMetricsAccumulator other(other_range);
  EXPECT_THROW(all.Merge(other), std::invalid_argument);
}

TEST(DepthMetrics, RejectsBadOptionsAndInputs) {
  EXPECT_THROW(DepthMetricsAccumulator({0.0, 80.0}), std::invalid_argument);
  EXPECT_THROW(DepthMetricsAccumulator({-1.0, 80.0}), std::invalid_argument);
  EXPECT_THROW(DepthMetricsAccumulator({1.0, 1.0}), std::invalid_argument);
  EXPECT_THROW(DepthMetricsAccumulator({1.0, std::nan("")}),
               std::invalid_argument);
  EXPECT_THROW(DepthMetricsAccumulator({std::nan(""), 10.0}),
               std::invalid_argument);
  EXPECT_THROW(EvaluateDepth(ScalarRow({1}), cv::Mat()), std::invalid_argument);
  EXPECT_THROW(EvaluateDepth(cv::Mat(1, 1, CV_64FC1), cv::Mat(1, 1, CV_64FC1)),
               std::invalid_argument);
}

}  // namespace
}  // namespace panconvert
