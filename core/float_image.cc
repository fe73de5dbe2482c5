#include "core/float_image.h"

#include "core/check.h"

namespace panconvert {

cv::Mat SingleChannelAsFloat32(const cv::Mat& values, const char* what) {
  PANCONVERT_CHECK_MSG(!values.empty(), what << " is empty");
  PANCONVERT_CHECK_MSG(
      values.channels() == 1,
      what << " must have one channel, has " << values.channels());
  const int depth = values.depth();
  PANCONVERT_CHECK_MSG(depth == CV_32F || depth == CV_64F || depth == CV_16F,
                       what << " must be floating point (CV_16F/32F/64F)");
  if (depth == CV_32F) return values;
  cv::Mat converted;
  values.convertTo(converted, CV_32F);
  return converted;
}

}  // namespace panconvert
