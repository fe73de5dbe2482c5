#pragma once

// Sparse matches -> relative pose by essential-matrix RANSAC, and the pose
// error of the SuperGlue / LoFTR evaluation (DESIGN.md §6, docs/inference.md).
//
// Matches are normalised through each camera's model (the ray of the pixel,
// divided by its z: K^-1 [x, y, 1] for pinholes), so projective cameras work
// too. cv::findEssentialMat (RANSAC) runs on the normalised points with the
// identity camera matrix and a threshold of ransac_threshold_px divided by the
// mean focal length of the two cameras (RoMa / PanMatch convention, peers.md
// §1.1: 0.5 px, confidence 0.99999); cv::recoverPose picks the decomposition
// with the points in front of both cameras. The result is cam1_from_cam0 with
// a unit-norm translation (the scale is not observable).

#include "core/camera.h"
#include "core/pose.h"
#include "core/sparse_matches.h"

#include <vector>

namespace panconvert {

struct RelativePoseOptions {
  double ransac_threshold_px = 0.5;  // > 0
  double confidence = 0.99999;       // in (0, 1)
  int max_iterations = 10000;        // >= 1
};

struct RelativePoseResult {
  bool success = false;    // false: too few matches or no essential matrix
  Rigid3d cam1_from_cam0;  // |translation| = 1 when success
  int num_inliers = 0;     // matches that pass RANSAC and the cheirality test
  std::vector<uint8_t> inlier_mask;  // per match, 1 = inlier (when success)
};

// points0 in camera0's pixels, points1 in camera1's. Matches whose pixel ray
// is not in front of its camera are ignored. Fewer than 5 usable matches give
// success = false. Throws std::invalid_argument on bad cameras or options.
RelativePoseResult EstimateRelativePose(
    const SparseMatches& matches,
    const Camera& camera0,
    const Camera& camera1,
    const RelativePoseOptions& options = {});

// Angular pose errors in degrees (SuperGlue's compute_pose_error):
// rotation = angle of R_est^T R_true; translation = angle between the two
// translation directions, folded to min(a, 180 - a) because an essential
// matrix leaves the sign of t ambiguous. Pose error = max of the two.
struct RelativePoseError {
  double rotation_deg = 0.0;
  double translation_deg = 0.0;
  double max_deg() const {
    return rotation_deg > translation_deg ? rotation_deg : translation_deg;
  }
};

// Throws std::invalid_argument when a translation has zero norm (its
// direction, hence the error, is undefined) or a rotation is not proper.
RelativePoseError ComputeRelativePoseError(const Rigid3d& estimate,
                                           const Rigid3d& truth);

}  // namespace panconvert
