#pragma once

// Project-wide aliases and the dense ground-truth containers.
//
// Conventions (docs/conventions.md, DESIGN.md §2): pixel (row i, column j) has
// its centre at (x, y) = (j, i); flow F(x, y) = (u, v) maps img0 pixel (x, y)
// to (x + u, y + v) in img1; invalid pixels hold flow (0, 0), never NaN.

#include <Eigen/Core>
#include <opencv2/core.hpp>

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

  int width() const { return flow.cols; }
  int height() const { return flow.rows; }
};

// Mask value used for valid pixels everywhere (matches KEY.valid.png).
inline constexpr uint8_t kValid = 255;
inline constexpr uint8_t kInvalid = 0;

// Flow components at or beyond this many pixels are invalid in every sample,
// as RAFT drops |flow| >= 1000 (FinalizeFlowField, DisparityToFlow).
inline constexpr float kMaxFlowComponent = 1000.0f;

}  // namespace panconvert
