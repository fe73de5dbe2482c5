#pragma once

// Rectified stereo: disparity <-> flow (DESIGN.md §2).
//
//   Left reference, disparity d >= 0:  x_right = x_left - d,  F = (-d, 0), d =
//   -u. Right reference, positive right disparity: x_left = x_right + d,
//                                      F = (+d, 0), d = +u.

#include "core/types.h"

namespace panconvert {

enum class StereoReference {
  kLeft,   // img0 = left image, img1 = right image
  kRight,  // img0 = right image, img1 = left image
};

struct DisparityToFlowOptions {
  // Datasets where d = 0 is a real measurement (Spring: sky at infinity) set
  // this; elsewhere 0 marks "no disparity" (KITTI, CREStereo, FallingThings).
  bool zero_is_valid = false;
  // Disparities >= this are invalid; 0 = the flow validity bound of the
  // map's size (FlowValidityBound, core/types.h). A reader's own lower
  // ceiling (Dynamic Replica stereo: 512) replaces it.
  double max_disparity = 0.0;
};

// disparity: CV_32FC1 or CV_64FC1 (or CV_16FC1), one value per img0 pixel.
// Valid where finite, > 0 (>= 0 with zero_is_valid) and < max_disparity.
// Negative disparities are invalid: they contradict the reference side.
// Throws std::invalid_argument on an empty or multi-channel input.
// The result holds a 0/255 mask, finite flow, (0, 0) at invalid pixels and
// |u| < max_disparity (the test is on the float32 value that u negates), so
// with max_disparity <= the flow validity bound it already is what
// FinalizeFlowField makes of it: readers need no second pass over it. Its
// bound_invalidated counts the finite disparities > 0 (>= 0) that were
// invalid for being >= max_disparity alone.
FlowField DisparityToFlow(const cv::Mat& disparity,
                          StereoReference reference,
                          const DisparityToFlowOptions& options = {});

// Disparity (CV_32FC1) from the u component of a flow field: d = -u for a left
// reference, d = +u for a right one. The v component is ignored.
cv::Mat FlowToDisparity(const cv::Mat& flow, StereoReference reference);

}  // namespace panconvert
