#pragma once

// A dense scalar map (disparity or depth) with its validity mask.

#include <opencv2/core.hpp>

namespace panconvert {

struct ScalarField {
  cv::Mat values;  // CV_32FC1; 0 where invalid
  cv::Mat valid;   // CV_8UC1, 255 valid / 0 invalid
};

}  // namespace panconvert
