#include "synth/dense_flow.h"

namespace panconvert {

FlowField DenseRenderedFlow(const CorrespondenceResult& match) {
  const int rows = match.flow.rows;
  const int cols = match.flow.cols;
  FlowField flo;
  flo.flow.create(rows, cols, CV_32FC2);
  flo.valid.create(rows, cols, CV_8UC1);
  for (int y = 0; y < rows; ++y) {
    for (int x = 0; x < cols; ++x) {
      const auto status =
          static_cast<CorrespondenceStatus>(match.status.at<uint8_t>(y, x));
      const bool defined = status == CorrespondenceStatus::kValid ||
                           status == CorrespondenceStatus::kOutOfView ||
                           status == CorrespondenceStatus::kOccluded;
      const cv::Vec2d f = match.flow.at<cv::Vec2d>(y, x);
      flo.flow.at<cv::Vec2f>(y, x) =
          defined
              ? cv::Vec2f(static_cast<float>(f[0]), static_cast<float>(f[1]))
              : cv::Vec2f(0.0f, 0.0f);
      flo.valid.at<uint8_t>(y, x) = defined ? kValid : kInvalid;
    }
  }
  return flo;
}

}  // namespace panconvert
