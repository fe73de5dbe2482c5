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

void CheckRelativePoseInputs(const SparseMatches& matches,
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
}

// Matches as points on the z = 1 plane of each camera, so that one
// essential-matrix solve covers any pair of projective cameras. Matches whose
// rays do not point forward are dropped; `index` maps back to the input.
struct NormalisedMatches {
  std::vector<cv::Point2d> points0;
  std::vector<cv::Point2d> points1;
  std::vector<size_t> index;
};

NormalisedMatches NormaliseMatches(const SparseMatches& matches,
                                   const Camera& camera0,
                                   const Camera& camera1) {
  const Matrix3d ray0_from_pixel = RayFromPixelMatrix(camera0);
  const Matrix3d ray1_from_pixel = RayFromPixelMatrix(camera1);
  NormalisedMatches out;
  for (size_t i = 0; i < matches.size(); ++i) {
    const Vector2d& p0 = matches.points0[i];
    const Vector2d& p1 = matches.points1[i];
    const Vector3d r0 = ray0_from_pixel * Vector3d(p0.x(), p0.y(), 1.0);
    const Vector3d r1 = ray1_from_pixel * Vector3d(p1.x(), p1.y(), 1.0);
    if (!(r0.z() > 0.0 && r1.z() > 0.0) || !r0.allFinite() || !r1.allFinite()) {
      continue;
    }
    out.points0.emplace_back(r0.x() / r0.z(), r0.y() / r0.z());
    out.points1.emplace_back(r1.x() / r1.z(), r1.y() / r1.z());
    out.index.push_back(i);
  }
  return out;
}

// RANSAC essential matrix and its decomposition. Returns the number of
// inliers of the recovered pose (0 when OpenCV finds none); `pose_mask`
// marks them per normalised match.
int RecoverPose(const NormalisedMatches& normalised,
                double threshold,
                const RelativePoseOptions& options,
                cv::Mat* rotation,
                cv::Mat* translation,
                cv::Mat* pose_mask) {
  try {
    // points2^T E points1 = 0 with points1 in camera 0: E = [t]x R for
    // X1 = R X0 + t, so R, t from recoverPose are cam1_from_cam0.
    cv::Mat ransac_mask;
    const cv::Mat essential = cv::findEssentialMat(normalised.points0,
                                                   normalised.points1,
                                                   cv::Mat::eye(3, 3, CV_64F),
                                                   cv::RANSAC,
                                                   options.confidence,
                                                   threshold,
                                                   options.max_iterations,
                                                   ransac_mask);
    // findEssentialMat may stack several 3x3 solutions; the first has the
    // most RANSAC inliers.
    if (essential.rows < 3 || essential.cols != 3) return 0;
    *pose_mask = ransac_mask.clone();
    return cv::recoverPose(essential.rowRange(0, 3),
                           normalised.points0,
                           normalised.points1,
                           cv::Mat::eye(3, 3, CV_64F),
                           *rotation,
                           *translation,
                           *pose_mask);
  } catch (const cv::Exception&) {
    // Degenerate configurations (e.g. all matches identical) make OpenCV
    // give up: no pose, as when RANSAC finds none.
    return 0;
  }
}

}  // namespace

RelativePoseResult EstimateRelativePose(const SparseMatches& matches,
                                        const Camera& camera0,
                                        const Camera& camera1,
                                        const RelativePoseOptions& options) {
  CheckRelativePoseInputs(matches, camera0, camera1, options);
  const NormalisedMatches normalised =
      NormaliseMatches(matches, camera0, camera1);

  RelativePoseResult result;
  if (normalised.points0.size() < 5) return result;
  // The pixel threshold on the z = 1 plane, through the mean focal length.
  const double threshold = options.ransac_threshold_px /
                           (0.5 * (MeanFocal(camera0) + MeanFocal(camera1)));
  cv::Mat rotation;
  cv::Mat translation;
  cv::Mat pose_mask;
  const int inliers = RecoverPose(
      normalised, threshold, options, &rotation, &translation, &pose_mask);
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
  for (size_t k = 0; k < normalised.index.size(); ++k) {
    if (pose_mask.at<uint8_t>(static_cast<int>(k)) != 0) {
      result.inlier_mask[normalised.index[k]] = 1;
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
