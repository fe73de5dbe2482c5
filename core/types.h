#pragma once

// Project-wide aliases and the dense ground-truth containers.
//
// Conventions (docs/conventions.md, DESIGN.md §2): pixel (row i, column j) has
// its centre at (x, y) = (j, i); flow F(x, y) = (u, v) maps img0 pixel (x, y)
// to (x + u, y + v) in img1; invalid pixels hold flow (0, 0), never NaN.

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <cstdint>

namespace panconvert {

using Eigen::Matrix3d;
using Eigen::Matrix4d;
using Eigen::Vector2d;
using Eigen::Vector3d;
using Eigen::Vector4d;
using Matrix3x4d = Eigen::Matrix<double, 3, 4>;

// A dense displacement field with its validity mask.
//   flow:  CV_32FC2, (u, v) per pixel, img0's shape.
//   valid: CV_8UC1, 255 = valid, 0 = invalid (flow is (0, 0) there).
struct FlowField {
  cv::Mat flow;
  cv::Mat valid;
  // Pixels that were valid by every other rule and that the flow validity
  // bound (FlowValidityBound) invalidated, as FinalizeFlowField and
  // DisparityToFlow count them; recorded per sample and summed per run.
  uint64_t bound_invalidated = 0;

  int width() const { return flow.cols; }
  int height() const { return flow.rows; }
};

// Mask value used for valid pixels everywhere (matches KEY.valid.png).
inline constexpr uint8_t kValid = 255;
inline constexpr uint8_t kInvalid = 0;

// The flow validity bound of a sample whose img0 is width x height pixels:
// flow components (and disparities) at or beyond it are invalid. RAFT's
// fixed |flow| < 1000 would drop legitimate close-range disparities of
// large images (Booster's 4112x3008, CREStereo's 1920x1080), while a
// displacement more than twice the image's extent is never usable ground
// truth; so the bound is 2 max(W, H) (docs/conventions.md).
inline float FlowValidityBound(int width, int height) {
  return 2.0f * static_cast<float>(width > height ? width : height);
}

}  // namespace panconvert
