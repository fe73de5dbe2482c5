#include "core/metrics.h"

#include "core/check.h"

#include <algorithm>
#include <cmath>

namespace panconvert {
namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();

// KITTI outlier thresholds (Fl and D1): absolute 3 px and relative 5 %.
constexpr double kKittiAbsoluteThreshold = 3.0;
constexpr double kKittiRelativeThreshold = 0.05;

void CheckInputs(const cv::Mat& pred,
                 const cv::Mat& gt,
                 const cv::Mat& valid,
                 int type,
                 const char* what) {
  PANCONVERT_CHECK_MSG(!gt.empty(), what << ": gt is empty");
  PANCONVERT_CHECK_MSG(pred.type() == type && gt.type() == type &&
                           pred.dims == 2 && gt.dims == 2,
                       what << ": pred and gt must be "
                            << cv::typeToString(type) << " matrices, got "
                            << cv::typeToString(pred.type()) << " and "
                            << cv::typeToString(gt.type()));
  PANCONVERT_CHECK_MSG(pred.size() == gt.size(),
                       what << ": pred " << pred.cols << "x" << pred.rows
                            << " and gt " << gt.cols << "x" << gt.rows
                            << " differ in size");
  PANCONVERT_CHECK_MSG(
      valid.empty() || (valid.type() == CV_8UC1 && valid.size() == gt.size()),
      what << ": valid must be empty or CV_8UC1 of gt's size " << gt.cols << "x"
           << gt.rows << ", got " << cv::typeToString(valid.type()) << " "
           << valid.cols << "x" << valid.rows);
}

bool IsSelected(const cv::Mat& valid, int y, int x) {
  return valid.empty() || valid.at<uint8_t>(y, x) != 0;
}

// KITTI Fl / D1 outlier test on an error and the GT magnitude.
bool IsKittiOutlier(double error, double gt_magnitude) {
  return error > kKittiAbsoluteThreshold &&
         (gt_magnitude == 0.0 ||
          error / gt_magnitude > kKittiRelativeThreshold);
}

double Fraction(int64_t part, int64_t count) {
  return static_cast<double>(part) / static_cast<double>(count);
}

}  // namespace

void FlowMetricsAccumulator::Add(const cv::Mat& pred,
                                 const cv::Mat& gt,
                                 const cv::Mat& valid) {
  CheckInputs(pred, gt, valid, CV_32FC2, "FlowMetricsAccumulator::Add");
  for (int y = 0; y < gt.rows; ++y) {
    const cv::Vec2f* pred_row = pred.ptr<cv::Vec2f>(y);
    const cv::Vec2f* gt_row = gt.ptr<cv::Vec2f>(y);
    for (int x = 0; x < gt.cols; ++x) {
      const double gu = gt_row[x][0];
      const double gv = gt_row[x][1];
      if (!IsSelected(valid, y, x) || !std::isfinite(gu) ||
          !std::isfinite(gv)) {
        continue;
      }
      double error = std::hypot(pred_row[x][0] - gu, pred_row[x][1] - gv);
      if (!std::isfinite(error)) error = kInfinity;
      ++count_;
      sum_error_ += error;
      outliers_1px_ += error > 1.0;
      outliers_3px_ += error > 3.0;
      outliers_5px_ += error > 5.0;
      accurate_1px_ += error < 1.0;
      fl_outliers_ += IsKittiOutlier(error, std::hypot(gu, gv));
    }
  }
}

void FlowMetricsAccumulator::Merge(const FlowMetricsAccumulator& other) {
  count_ += other.count_;
  sum_error_ += other.sum_error_;
  outliers_1px_ += other.outliers_1px_;
  outliers_3px_ += other.outliers_3px_;
  outliers_5px_ += other.outliers_5px_;
  accurate_1px_ += other.accurate_1px_;
  fl_outliers_ += other.fl_outliers_;
}

FlowMetrics FlowMetricsAccumulator::Result() const {
  FlowMetrics metrics;
  metrics.count = count_;
  if (count_ == 0) return metrics;
  metrics.epe = sum_error_ / static_cast<double>(count_);
  metrics.outlier_1px = Fraction(outliers_1px_, count_);
  metrics.outlier_3px = Fraction(outliers_3px_, count_);
  metrics.outlier_5px = Fraction(outliers_5px_, count_);
  metrics.accuracy_1px = Fraction(accurate_1px_, count_);
  metrics.fl_all = Fraction(fl_outliers_, count_);
  return metrics;
}

void DisparityMetricsAccumulator::Add(const cv::Mat& pred,
                                      const cv::Mat& gt,
                                      const cv::Mat& valid) {
  CheckInputs(pred, gt, valid, CV_32FC1, "DisparityMetricsAccumulator::Add");
  for (int y = 0; y < gt.rows; ++y) {
    const float* pred_row = pred.ptr<float>(y);
    const float* gt_row = gt.ptr<float>(y);
    for (int x = 0; x < gt.cols; ++x) {
      const double g = gt_row[x];
      if (!IsSelected(valid, y, x) || !std::isfinite(g)) continue;
      double error = std::abs(pred_row[x] - g);
      if (!std::isfinite(error)) error = kInfinity;
      ++count_;
      sum_error_ += error;
      d1_outliers_ += IsKittiOutlier(error, std::abs(g));
      bad_1_ += error > 1.0;
      bad_2_ += error > 2.0;
      bad_3_ += error > 3.0;
    }
  }
}

void DisparityMetricsAccumulator::Merge(
    const DisparityMetricsAccumulator& other) {
  count_ += other.count_;
  sum_error_ += other.sum_error_;
  d1_outliers_ += other.d1_outliers_;
  bad_1_ += other.bad_1_;
  bad_2_ += other.bad_2_;
  bad_3_ += other.bad_3_;
}

DisparityMetrics DisparityMetricsAccumulator::Result() const {
  DisparityMetrics metrics;
  metrics.count = count_;
  if (count_ == 0) return metrics;
  metrics.epe = sum_error_ / static_cast<double>(count_);
  metrics.d1 = Fraction(d1_outliers_, count_);
  metrics.bad_1 = Fraction(bad_1_, count_);
  metrics.bad_2 = Fraction(bad_2_, count_);
  metrics.bad_3 = Fraction(bad_3_, count_);
  return metrics;
}

DepthMetricsAccumulator::DepthMetricsAccumulator(
    const DepthMetricsOptions& options)
    : options_(options) {
  PANCONVERT_CHECK_MSG(
      std::isfinite(options.min_depth) && options.min_depth > 0.0,
      "DepthMetricsOptions: min_depth must be finite and > 0, got "
          << options.min_depth);
  PANCONVERT_CHECK_MSG(options.max_depth > options.min_depth,
                       "DepthMetricsOptions: max_depth must be > min_depth "
                           << options.min_depth << ", got "
                           << options.max_depth);
}

void DepthMetricsAccumulator::Add(const cv::Mat& pred,
                                  const cv::Mat& gt,
                                  const cv::Mat& valid) {
  CheckInputs(pred, gt, valid, CV_32FC1, "DepthMetricsAccumulator::Add");
  const double min_depth = options_.min_depth;
  const double max_depth = options_.max_depth;
  for (int y = 0; y < gt.rows; ++y) {
    const float* pred_row = pred.ptr<float>(y);
    const float* gt_row = gt.ptr<float>(y);
    for (int x = 0; x < gt.cols; ++x) {
      const double g = gt_row[x];
      if (!IsSelected(valid, y, x) || !std::isfinite(g) || !(g > min_depth) ||
          !(g < max_depth)) {
        continue;
      }
      const double raw = pred_row[x];
      const double p =
          std::isnan(raw) ? min_depth : std::clamp(raw, min_depth, max_depth);
      const double difference = p - g;
      const double log_difference = std::log(p) - std::log(g);
      const double ratio = std::max(p / g, g / p);
      ++count_;
      sum_abs_rel_ += std::abs(difference) / g;
      sum_sq_rel_ += difference * difference / g;
      sum_sq_ += difference * difference;
      sum_sq_log_ += log_difference * log_difference;
      delta_1_ += ratio < 1.25;
      delta_2_ += ratio < 1.25 * 1.25;
      delta_3_ += ratio < 1.25 * 1.25 * 1.25;
    }
  }
}

void DepthMetricsAccumulator::Merge(const DepthMetricsAccumulator& other) {
  PANCONVERT_CHECK_MSG(options_.min_depth == other.options_.min_depth &&
                           options_.max_depth == other.options_.max_depth,
                       "DepthMetricsAccumulator::Merge: depth ranges differ ("
                           << options_.min_depth << ", " << options_.max_depth
                           << ") vs (" << other.options_.min_depth << ", "
                           << other.options_.max_depth << ")");
  count_ += other.count_;
  sum_abs_rel_ += other.sum_abs_rel_;
  sum_sq_rel_ += other.sum_sq_rel_;
  sum_sq_ += other.sum_sq_;
  sum_sq_log_ += other.sum_sq_log_;
  delta_1_ += other.delta_1_;
  delta_2_ += other.delta_2_;
  delta_3_ += other.delta_3_;
}

DepthMetrics DepthMetricsAccumulator::Result() const {
  DepthMetrics metrics;
  metrics.count = count_;
  if (count_ == 0) return metrics;
  const double n = static_cast<double>(count_);
  metrics.abs_rel = sum_abs_rel_ / n;
  metrics.sq_rel = sum_sq_rel_ / n;
  metrics.rmse = std::sqrt(sum_sq_ / n);
  metrics.rmse_log = std::sqrt(sum_sq_log_ / n);
  metrics.delta_1 = Fraction(delta_1_, count_);
  metrics.delta_2 = Fraction(delta_2_, count_);
  metrics.delta_3 = Fraction(delta_3_, count_);
  return metrics;
}

FlowMetrics EvaluateFlow(const cv::Mat& pred,
                         const cv::Mat& gt,
                         const cv::Mat& valid) {
  FlowMetricsAccumulator accumulator;
  accumulator.Add(pred, gt, valid);
  return accumulator.Result();
}

DisparityMetrics EvaluateDisparity(const cv::Mat& pred,
                                   const cv::Mat& gt,
                                   const cv::Mat& valid) {
  DisparityMetricsAccumulator accumulator;
  accumulator.Add(pred, gt, valid);
  return accumulator.Result();
}

DepthMetrics EvaluateDepth(const cv::Mat& pred,
                           const cv::Mat& gt,
                           const cv::Mat& valid,
                           const DepthMetricsOptions& options) {
  DepthMetricsAccumulator accumulator(options);
  accumulator.Add(pred, gt, valid);
  return accumulator.Result();
}

double PoseAuc(const std::vector<double>& pose_errors_deg,
               double threshold_deg) {
  PANCONVERT_CHECK_MSG(
      std::isfinite(threshold_deg) && threshold_deg > 0.0,
      "pose AUC threshold must be finite and > 0, got " << threshold_deg);
  if (pose_errors_deg.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::vector<double> errors;
  errors.reserve(pose_errors_deg.size());
  for (double e : pose_errors_deg) {
    PANCONVERT_CHECK_MSG(!(e < 0.0), "pose errors must be >= 0, got " << e);
    errors.push_back(std::isnan(e) ? kInfinity : e);
  }
  std::sort(errors.begin(), errors.end());
  const double n = static_cast<double>(errors.size());
  double area = 0.0;
  double previous_error = 0.0;
  double previous_recall = 0.0;
  for (size_t k = 0; k < errors.size() && errors[k] < threshold_deg; ++k) {
    const double recall = static_cast<double>(k + 1) / n;
    area += 0.5 * (previous_recall + recall) * (errors[k] - previous_error);
    previous_error = errors[k];
    previous_recall = recall;
  }
  area += previous_recall * (threshold_deg - previous_error);
  return area / threshold_deg;
}

PoseAucMetrics EvaluatePoseAuc(const std::vector<double>& pose_errors_deg) {
  PoseAucMetrics metrics;
  metrics.count = static_cast<int64_t>(pose_errors_deg.size());
  metrics.auc_5 = PoseAuc(pose_errors_deg, 5.0);
  metrics.auc_10 = PoseAuc(pose_errors_deg, 10.0);
  metrics.auc_20 = PoseAuc(pose_errors_deg, 20.0);
  return metrics;
}

}  // namespace panconvert
