#pragma once

// Backward warping and forward-backward consistency (DESIGN.md §2, §6).
//
// Conventions: pixel (row i, column j) has its centre at (x, y) = (j, i); flow
// F(x, y) = (u, v) maps img0 pixel (x, y) to (x + u, y + v) in img1. A target
// (x, y) is in view of an image of size W x H iff 0 <= x <= W - 1 and
// 0 <= y <= H - 1 (so x = W - 0.7 is out; x = W - 1 is in and is sampled
// without reading past the last column).
//
// Sampling is bilinear in double precision with exact weights (no fixed-point
// weights as in cv::remap), so linear functions of (x, y) are reproduced
// exactly up to the final float32 rounding.

#include <opencv2/core.hpp>

namespace panconvert {

// The result of BackwardWarp.
//   image:   CV_32FC1 or CV_32FC3 (channels of image1), flow's shape; 0 where
//            the target is out of view.
//   in_view: CV_8UC1, 255 where (x + u, y + v) is in view of image1, else 0.
struct WarpResult {
  cv::Mat image;
  cv::Mat in_view;
};

// image1 sampled at (x + u, y + v) for every pixel (x, y) of `flow` (CV_32FC2,
// img0's shape); image1 is CV_8UC1/3 or CV_32FC1/3 of any size. Values keep
// image1's scale (0-255 for 8-bit input). Non-finite flow is out of view.
// Throws std::invalid_argument on empty inputs or other types.
WarpResult BackwardWarp(const cv::Mat& image1, const cv::Mat& flow);

// The result of ForwardBackwardError.
//   error:   CV_32FC1, |F(p) + B(p + F(p))| in pixels, flow_fwd's shape;
//            +infinity where p + F(p) is out of view of flow_bwd (so that
//            ConsistencyConfidence gives 0 there, as in PanMatch).
//   in_view: CV_8UC1, 255 where p + F(p) is in view of flow_bwd, else 0.
struct ForwardBackwardResult {
  cv::Mat error;
  cv::Mat in_view;
};

// Forward-backward error of flow_fwd (img0 -> img1, img0's shape) against
// flow_bwd (img1 -> img0, img1's shape), B sampled bilinearly at p + F(p).
// Both CV_32FC2; sizes may differ. Throws std::invalid_argument otherwise.
ForwardBackwardResult ForwardBackwardError(const cv::Mat& flow_fwd,
                                           const cv::Mat& flow_bwd);

// Soft certainty 1 - tanh(coefficient * e) of a CV_32FC1 error map (PanMatch's
// public code: coefficient 0.1 for pose estimation, 0.5 for visualisation).
// Infinite error gives 0, NaN error gives 0. coefficient must be finite and
// > 0. Returns CV_32FC1 in [0, 1].
cv::Mat ConsistencyConfidence(const cv::Mat& error, double coefficient = 0.1);

}  // namespace panconvert
