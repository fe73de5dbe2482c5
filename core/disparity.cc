#include "core/disparity.h"

#include "core/check.h"
#include "core/float_image.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cmath>

namespace panconvert {
namespace {

// One row: flow (sign * d, 0) and mask 255 where d is valid, else (0, 0) and
// 0. Cloned for AVX-512 and AVX2: the kernel reads 4 bytes and writes 9 per
// pixel, so wider stores are what helps; every clone computes the same
// values (compares and a sign flip).
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
__attribute__((target_clones("avx512f", "avx2", "default")))
#endif
void DisparityRow(const float* src,
                  float* flow,
                  uint8_t* valid,
                  int n,
                  float sign,
                  float max_disparity,
                  bool zero_is_valid) {
  const float lowest = zero_is_valid ? 0.0f : std::nextafter(0.0f, 1.0f);
  for (int x = 0; x < n; ++x) {
    const float value = src[x];
    // NaN fails every comparison, so it lands in the invalid branch; d >=
    // lowest is d > 0 (or d >= 0 with zero_is_valid) without a branch.
    const bool ok = value >= lowest && value < max_disparity;
    flow[2 * x] = ok ? sign * value : 0.0f;
    flow[2 * x + 1] = 0.0f;
    valid[x] = ok ? kValid : kInvalid;
  }
}

}  // namespace

FlowField DisparityToFlow(const cv::Mat& disparity,
                          StereoReference reference,
                          const DisparityToFlowOptions& options) {
  const cv::Mat d = SingleChannelAsFloat32(disparity, "disparity");
  const float sign = reference == StereoReference::kLeft ? -1.0f : 1.0f;
  const float max_disparity = static_cast<float>(options.max_disparity);
  FlowField out{cv::Mat(d.size(), CV_32FC2), cv::Mat(d.size(), CV_8UC1)};
  // Rows in parallel (memory-bound).
  tbb::parallel_for(tbb::blocked_range<int>(0, d.rows, 16),
                    [&](const tbb::blocked_range<int>& rows) {
                      for (int y = rows.begin(); y < rows.end(); ++y) {
                        DisparityRow(d.ptr<float>(y),
                                     out.flow.ptr<float>(y),
                                     out.valid.ptr<uint8_t>(y),
                                     d.cols,
                                     sign,
                                     max_disparity,
                                     options.zero_is_valid);
                      }
                    });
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
