#pragma once

// Dense evaluation metrics for flow, disparity and depth (DESIGN.md §6).
//
// Every metric is pixel-weighted: an accumulator sums over all evaluated
// pixels of all samples it was given (Add one sample at a time, Merge partial
// accumulators from other threads or workers, then Result). This is how the
// KITTI devkit aggregates Fl-all and D1; for a per-image average, take Result
// per sample and average those. Sums are kept in double precision and
// thresholds are evaluated in double precision. With no evaluated pixel,
// count is 0 and every other field is NaN.
//
// A pixel is evaluated where the mask is nonzero (an empty mask selects every
// pixel) and the GT is finite (and, for depth, inside the depth range). A
// non-finite prediction at an evaluated pixel counts as an infinite error: it
// is an outlier for every threshold and makes the mean errors infinite.
// Fractions are in [0, 1], not percent.

#include <opencv2/core.hpp>

#include <cstdint>
#include <limits>
#include <vector>

namespace panconvert {

// Optical-flow metrics over the evaluated pixels (errors in pixels).
struct FlowMetrics {
  int64_t count = 0;                                      // evaluated pixels
  double epe = std::numeric_limits<double>::quiet_NaN();  // mean |pred - gt|
  double outlier_1px = std::numeric_limits<double>::quiet_NaN();  // err > 1
  double outlier_3px = std::numeric_limits<double>::quiet_NaN();  // err > 3
  double outlier_5px = std::numeric_limits<double>::quiet_NaN();  // err > 5
  // err < 1, RAFT's "1px" accuracy (so 1 - outlier_1px except at err == 1).
  double accuracy_1px = std::numeric_limits<double>::quiet_NaN();
  // KITTI Fl-all: err > 3 px and err / |gt| > 0.05.
  double fl_all = std::numeric_limits<double>::quiet_NaN();
};

// Accumulates FlowMetrics over many samples.
class FlowMetricsAccumulator {
 public:
  // pred, gt: CV_32FC2 (u, v) of the same size; valid: empty or CV_8UC1 of
  // that size. Throws std::invalid_argument otherwise.
  void Add(const cv::Mat& pred,
           const cv::Mat& gt,
           const cv::Mat& valid = cv::Mat());
  // Adds the pixels counted by `other`.
  void Merge(const FlowMetricsAccumulator& other);
  // Metrics over every pixel added so far.
  FlowMetrics Result() const;
  // Number of evaluated pixels so far.
  int64_t count() const { return count_; }

 private:
  int64_t count_ = 0;
  double sum_error_ = 0.0;
  int64_t outliers_1px_ = 0;
  int64_t outliers_3px_ = 0;
  int64_t outliers_5px_ = 0;
  int64_t accurate_1px_ = 0;
  int64_t fl_outliers_ = 0;
};

// Disparity metrics over the evaluated pixels (errors in pixels).
struct DisparityMetrics {
  int64_t count = 0;                                      // evaluated pixels
  double epe = std::numeric_limits<double>::quiet_NaN();  // mean |pred - gt|
  // KITTI D1: err > 3 px and err / |gt| > 0.05.
  double d1 = std::numeric_limits<double>::quiet_NaN();
  double bad_1 = std::numeric_limits<double>::quiet_NaN();  // err > 1
  double bad_2 = std::numeric_limits<double>::quiet_NaN();  // err > 2
  double bad_3 = std::numeric_limits<double>::quiet_NaN();  // err > 3
};

// Accumulates DisparityMetrics over many samples.
class DisparityMetricsAccumulator {
 public:
  // pred, gt: CV_32FC1 disparities of the same size; valid: empty (every pixel
  // with finite gt) or CV_8UC1 of that size. Throws std::invalid_argument
  // otherwise.
  void Add(const cv::Mat& pred,
           const cv::Mat& gt,
           const cv::Mat& valid = cv::Mat());
  // Adds the pixels counted by `other`.
  void Merge(const DisparityMetricsAccumulator& other);
  // Metrics over every pixel added so far.
  DisparityMetrics Result() const;
  // Number of evaluated pixels so far.
  int64_t count() const { return count_; }

 private:
  int64_t count_ = 0;
  double sum_error_ = 0.0;
  int64_t d1_outliers_ = 0;
  int64_t bad_1_ = 0;
  int64_t bad_2_ = 0;
  int64_t bad_3_ = 0;
};

// Depth range of the evaluation, in the depth unit of the data.
//
// As in the standard KITTI depth evaluation (Eigen et al. 2014, as coded in
// monodepth2's evaluate_depth.py): a pixel is evaluated iff its GT is finite
// and min_depth < gt < max_depth (so gt <= 0 is never evaluated), and the
// prediction is clamped to [min_depth, max_depth] before the errors are taken,
// so pred <= 0 counts as min_depth. A NaN prediction is treated the same way
// (as a missing, non-positive prediction). KITTI uses min 1e-3, max 80 m.
struct DepthMetricsOptions {
  double min_depth = 1e-3;                                     // > 0, finite
  double max_depth = std::numeric_limits<double>::infinity();  // > min_depth
};

// Depth metrics over the evaluated pixels (p = clamped prediction, g = GT).
struct DepthMetrics {
  int64_t count = 0;  // evaluated pixels
  double abs_rel =
      std::numeric_limits<double>::quiet_NaN();  // mean |p - g| / g
  double sq_rel =
      std::numeric_limits<double>::quiet_NaN();  // mean (p - g)^2 / g
  double rmse =
      std::numeric_limits<double>::quiet_NaN();  // sqrt mean (p - g)^2
  double rmse_log =
      std::numeric_limits<double>::quiet_NaN();  // sqrt mean (ln p - ln g)^2
  // Fraction with max(p / g, g / p) < 1.25, 1.25^2, 1.25^3.
  double delta_1 = std::numeric_limits<double>::quiet_NaN();
  double delta_2 = std::numeric_limits<double>::quiet_NaN();
  double delta_3 = std::numeric_limits<double>::quiet_NaN();
};

// Accumulates DepthMetrics over many samples with one depth range.
class DepthMetricsAccumulator {
 public:
  // Throws std::invalid_argument unless 0 < min_depth < max_depth and
  // min_depth is finite.
  explicit DepthMetricsAccumulator(const DepthMetricsOptions& options = {});
  // pred, gt: CV_32FC1 depths of the same size; valid: empty or CV_8UC1 of
  // that size. Throws std::invalid_argument otherwise.
  void Add(const cv::Mat& pred,
           const cv::Mat& gt,
           const cv::Mat& valid = cv::Mat());
  // Adds the pixels counted by `other`; throws std::invalid_argument when its
  // options differ.
  void Merge(const DepthMetricsAccumulator& other);
  // Metrics over every pixel added so far.
  DepthMetrics Result() const;
  // Number of evaluated pixels so far.
  int64_t count() const { return count_; }
  // The depth range this accumulator evaluates.
  const DepthMetricsOptions& options() const { return options_; }

 private:
  DepthMetricsOptions options_;
  int64_t count_ = 0;
  double sum_abs_rel_ = 0.0;
  double sum_sq_rel_ = 0.0;
  double sum_sq_ = 0.0;
  double sum_sq_log_ = 0.0;
  int64_t delta_1_ = 0;
  int64_t delta_2_ = 0;
  int64_t delta_3_ = 0;
};

// Metrics of one sample (a one-sample accumulator's Result).
FlowMetrics EvaluateFlow(const cv::Mat& pred,
                         const cv::Mat& gt,
                         const cv::Mat& valid = cv::Mat());
DisparityMetrics EvaluateDisparity(const cv::Mat& pred,
                                   const cv::Mat& gt,
                                   const cv::Mat& valid = cv::Mat());
DepthMetrics EvaluateDepth(const cv::Mat& pred,
                           const cv::Mat& gt,
                           const cv::Mat& valid = cv::Mat(),
                           const DepthMetricsOptions& options = {});

// Pose AUC (SuperGlue / LoFTR relative-pose evaluation): the area under the
// recall-vs-error curve up to `threshold_deg`, divided by the threshold, in
// [0, 1]. With the n pose errors (degrees; one per pair, e.g.
// RelativePoseError::max_deg) sorted, e_1 <= ... <= e_n, the curve runs
// through (0, 0) and (e_k, k / n) for every e_k below the threshold, linear in
// between (trapezoids), then flat at the last recall up to the threshold. A
// perfect estimator gives 1. A failed estimate counts as an infinite (or NaN)
// error. Empty input gives NaN.
// Throws std::invalid_argument for a negative error or a threshold that is not
// finite and > 0.
double PoseAuc(const std::vector<double>& pose_errors_deg,
               double threshold_deg);

// AUC at the customary thresholds 5, 10 and 20 degrees.
struct PoseAucMetrics {
  int64_t count = 0;  // pairs
  double auc_5 = std::numeric_limits<double>::quiet_NaN();
  double auc_10 = std::numeric_limits<double>::quiet_NaN();
  double auc_20 = std::numeric_limits<double>::quiet_NaN();
};
PoseAucMetrics EvaluatePoseAuc(const std::vector<double>& pose_errors_deg);

}  // namespace panconvert
