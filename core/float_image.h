#pragma once

// Argument checks shared by the dense kernels.

#include <opencv2/core.hpp>

namespace panconvert {

// `values` as a CV_32FC1 matrix (float16 and float64 inputs are converted, a
// float32 input is returned without a copy). Throws std::invalid_argument,
// naming `what`, when it is empty, has several channels or is not floating
// point.
cv::Mat SingleChannelAsFloat32(const cv::Mat& values, const char* what);

}  // namespace panconvert
