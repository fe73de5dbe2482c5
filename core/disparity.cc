#include "core/disparity.h"

#include "core/check.h"
#include "core/float_image.h"

#include <cmath>

namespace panconvert {
FlowField DisparityToFlow(const cv::Mat& disparity,
                          StereoReference reference,
                          const DisparityToFlowOptions& options) {
  const cv::Mat d = SingleChannelAsFloat32(disparity, "disparity");
  const float sign = reference == StereoReference::kLeft ? -1.0f : 1.0f;
  const float max_disparity = static_cast<float>(options.max_disparity);
  FlowField out{cv::Mat(d.size(), CV_32FC2), cv::Mat(d.size(), CV_8UC1)};
  for (int y = 0; y < d.rows; ++y) {
    const float* src = d.ptr<float>(y);
    cv::Vec2f* flow = out.flow.ptr<cv::Vec2f>(y);
    uint8_t* valid = out.valid.ptr<uint8_t>(y);
    for (int x = 0; x < d.cols; ++x) {
      const float value = src[x];
      // NaN fails every comparison, so it lands in the invalid branch.
      const bool ok = (options.zero_is_valid ? value >= 0.0f : value > 0.0f) &&
                      value < max_disparity;
      flow[x] = ok ? cv::Vec2f(sign * value, 0.0f) : cv::Vec2f(0.0f, 0.0f);
      valid[x] = ok ? kValid : kInvalid;
    }
  }
  return out;
}

cv::Mat FlowToDisparity(const cv::Mat& flow, StereoReference reference) {
  PANCONVERT_CHECK_MSG(!flow.empty() && flow.type() == CV_32FC2,
                       "flow must be a non-empty CV_32FC2 matrix");
  const float sign = reference == StereoReference::kLeft ? -1.0f : 1.0f;
  cv::Mat disparity(flow.size(), CV_32FC1);
  for (int y = 0; y < flow.rows; ++y) {
    const cv::Vec2f* src = flow.ptr<cv::Vec2f>(y);
    float* dst = disparity.ptr<float>(y);
    for (int x = 0; x < flow.cols; ++x) dst[x] = sign * src[x][0];
  }
  return disparity;
}

}  // namespace panconvert
