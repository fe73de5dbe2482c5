#include "core/relative_pose.h"

#include "core/check.h"

#include <Eigen/Geometry>
#include <opencv2/calib3d.hpp>

#include <algorithm>
#include <cmath>
#include <numbers>

namespace panconvert {
namespace {

// Mean focal length in pixels (fx and fy for pinholes).
double MeanFocal(const Camera& camera) {
  return std::visit(Overloaded{[](const PinholeCamera& c) {
                                 return 0.5 * (std::abs(c.fx) + std::abs(c.fy));
                               },
                               [&](const HypersimCamera&) {
                                 return std::abs(FocalLengthX(camera));
                               }},
                    camera);
}

double Degrees(double radians) { return radians * 180.0 / std::numbers::pi; }

}  // namespace

RelativePoseResult EstimateRelativePose(const SparseMatches& matches,
                                        const Camera& camera0,
                                        const Camera& camera1,
                                        const RelativePoseOptions& options) {
  CheckCamera(camera0);
  CheckCamera(camera1);
  PANCONVERT_CHECK_MSG(matches.points1.size() == matches.points0.size(),
                       "matches have " << matches.points0.size()
                                       << " points0 but "
                                       << matches.points1.size() << " points1");
  PANCONVERT_CHECK_MSG(std::isfinite(options.ransac_threshold_px) &&
                           options.ransac_threshold_px > 0.0,
                       "ransac_threshold_px must be finite and > 0");
  PANCONVERT_CHECK_MSG(options.confidence > 0.0 && options.confidence < 1.0,
                       "confidence must be in (0, 1)");
  PANCONVERT_CHECK_MSG(options.max_iterations >= 1,
                       "max_iterations must be >= 1");

  const Matrix3d ray0_from_pixel = RayFromPixelMatrix(camera0);
  const Matrix3d ray1_from_pixel = RayFromPixelMatrix(camera1);
  std::vector<cv::Point2d> normalised0;
  std::vector<cv::Point2d> normalised1;
  std::vector<size_t> index;  // into matches
  for (size_t i = 0; i < matches.size(); ++i) {
    const Vector2d& p0 = matches.points0[i];
    const Vector2d& p1 = matches.points1[i];
    const Vector3d r0 = ray0_from_pixel * Vector3d(p0.x(), p0.y(), 1.0);
    const Vector3d r1 = ray1_from_pixel * Vector3d(p1.x(), p1.y(), 1.0);
    if (!(r0.z() > 0.0 && r1.z() > 0.0) || !r0.allFinite() || !r1.allFinite()) {
      continue;
    }
    normalised0.emplace_back(r0.x() / r0.z(), r0.y() / r0.z());
    normalised1.emplace_back(r1.x() / r1.z(), r1.y() / r1.z());
    index.push_back(i);
  }

  RelativePoseResult result;
  if (normalised0.size() < 5) return result;
  const double threshold = options.ransac_threshold_px /
                           (0.5 * (MeanFocal(camera0) + MeanFocal(camera1)));
  cv::Mat rotation;
  cv::Mat translation;
  cv::Mat pose_mask;
  int inliers = 0;
  try {
    // points2^T E points1 = 0 with points1 in camera 0: E = [t]x R for
    // X1 = R X0 + t, so R, t from recoverPose are cam1_from_cam0.
    cv::Mat ransac_mask;
    const cv::Mat essential = cv::findEssentialMat(normalised0,
                                                   normalised1,
                                                   cv::Mat::eye(3, 3, CV_64F),
                                                   cv::RANSAC,
                                                   options.confidence,
                                                   threshold,
                                                   options.max_iterations,
                                                   ransac_mask);
    // findEssentialMat may stack several 3x3 solutions; the first has the
    // most RANSAC inliers.
    if (essential.rows < 3 || essential.cols != 3) return result;
    pose_mask = ransac_mask.clone();
    inliers = cv::recoverPose(essential.rowRange(0, 3),
                              normalised0,
                              normalised1,
                              cv::Mat::eye(3, 3, CV_64F),
                              rotation,
                              translation,
                              pose_mask);
  } catch (const cv::Exception&) {
    // Degenerate configurations (e.g. all matches identical) make OpenCV
    // give up: no pose, as when RANSAC finds none.
    return result;
  }
  if (inliers < 5) return result;

  Matrix3d r;
  Vector3d t;
  for (int i = 0; i < 3; ++i) {
    t(i) = translation.at<double>(i);
    for (int j = 0; j < 3; ++j) r(i, j) = rotation.at<double>(i, j);
  }
  if (!r.allFinite() || !t.allFinite() || t.norm() == 0.0) return result;
  result.success = true;
  result.cam1_from_cam0 = Rigid3d{r, t.normalized()};
  result.num_inliers = inliers;
  result.inlier_mask.assign(matches.size(), 0);
  for (size_t k = 0; k < index.size(); ++k) {
    if (pose_mask.at<uint8_t>(static_cast<int>(k)) != 0) {
      result.inlier_mask[index[k]] = 1;
    }
  }
  return result;
}

RelativePoseError ComputeRelativePoseError(const Rigid3d& estimate,
                                           const Rigid3d& truth) {
  CheckRotation(estimate.rotation);
  CheckRotation(truth.rotation);
  const double n_est = estimate.translation.norm();
  const double n_true = truth.translation.norm();
  PANCONVERT_CHECK_MSG(n_est > 0.0 && std::isfinite(n_est) && n_true > 0.0 &&
                           std::isfinite(n_true),
                       "pose error needs finite nonzero translations, got |t| "
                           << n_est << " (estimate) and " << n_true
                           << " (truth)");
  RelativePoseError error;
  const Eigen::AngleAxisd delta(estimate.rotation.transpose() * truth.rotation);
  error.rotation_deg = Degrees(std::abs(delta.angle()));
  const double angle =
      Degrees(std::atan2(estimate.translation.cross(truth.translation).norm(),
                         estimate.translation.dot(truth.translation)));
  error.translation_deg = std::min(angle, 180.0 - angle);
  return error;
}

}  // namespace panconvert
