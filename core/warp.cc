#include "core/warp.h"

#include "core/camera.h"
#include "core/check.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cmath>
#include <cstdint>
#include <limits>

namespace panconvert {
namespace {

// Bilinear sample of a C-channel image of element type T at (x, y), which must
// satisfy the in-view rule. Taps with zero weight are not read, so x = W - 1
// and y = H - 1 never touch memory past the last column or row.
template <typename T, int C>
void SampleBilinear(const cv::Mat& image, double x, double y, double* out) {
  // The in-view rule gives x, y >= 0, where truncation is floor (std::floor
  // is a libm call without SSE4.1, two per pixel were most of the warp).
  const int x0 = static_cast<int>(x);
  const int y0 = static_cast<int>(y);
  const double ax = x - x0;
  const double ay = y - y0;
  // ax > 0 implies x0 < x <= W - 1, so column x0 + 1 exists (same for rows).
  const auto row_value = [&](int row, int c) {
    const T* p = image.ptr<T>(row) + static_cast<ptrdiff_t>(x0) * C;
    double v = static_cast<double>(p[c]);
    if (ax > 0.0) {
      v = (1.0 - ax) * v + ax * static_cast<double>(p[C + c]);
    }
    return v;
  };
  for (int c = 0; c < C; ++c) {
    double v = row_value(y0, c);
    if (ay > 0.0) {
      v = (1.0 - ay) * v + ay * row_value(y0 + 1, c);
    }
    out[c] = v;
  }
}

template <typename T, int C>
void BackwardWarpTyped(const cv::Mat& image1,
                       const cv::Mat& flow,
                       WarpResult& result) {
  const int width1 = image1.cols;
  const int height1 = image1.rows;
  tbb::parallel_for(
      tbb::blocked_range<int>(0, flow.rows),
      [&](const tbb::blocked_range<int>& rows) {
        double sample[C];
        for (int y = rows.begin(); y < rows.end(); ++y) {
          const cv::Vec2f* flow_row = flow.ptr<cv::Vec2f>(y);
          float* out_row = result.image.ptr<float>(y);
          uint8_t* in_view_row = result.in_view.ptr<uint8_t>(y);
          for (int x = 0; x < flow.cols; ++x) {
            const double tx = x + static_cast<double>(flow_row[x][0]);
            const double ty = y + static_cast<double>(flow_row[x][1]);
            float* out = out_row + static_cast<ptrdiff_t>(x) * C;
            if (!InView(width1, height1, tx, ty)) {
              for (int c = 0; c < C; ++c) out[c] = 0.0f;
              in_view_row[x] = 0;
              continue;
            }
            SampleBilinear<T, C>(image1, tx, ty, sample);
            for (int c = 0; c < C; ++c) out[c] = static_cast<float>(sample[c]);
            in_view_row[x] = 255;
          }
        }
      });
}

void CheckFlow(const cv::Mat& flow, const char* name) {
  PANCONVERT_CHECK_MSG(!flow.empty(), name << " is empty");
  PANCONVERT_CHECK_MSG(flow.type() == CV_32FC2,
                       name << " must be CV_32FC2 (u, v), got type "
                            << cv::typeToString(flow.type()));
  PANCONVERT_CHECK_MSG(
      flow.dims == 2,
      name << " must be a 2-D matrix, got " << flow.dims << " dimensions");
}

}  // namespace

WarpResult BackwardWarp(const cv::Mat& image1, const cv::Mat& flow) {
  CheckFlow(flow, "BackwardWarp: flow");
  PANCONVERT_CHECK_MSG(!image1.empty(), "BackwardWarp: image1 is empty");
  PANCONVERT_CHECK_MSG(image1.dims == 2,
                       "BackwardWarp: image1 must be a 2-D matrix");
  const int type = image1.type();
  PANCONVERT_CHECK_MSG(
      type == CV_8UC1 || type == CV_8UC3 || type == CV_32FC1 ||
          type == CV_32FC3,
      "BackwardWarp: image1 must be CV_8UC1, CV_8UC3, CV_32FC1 "
      "or CV_32FC3, got "
          << cv::typeToString(type));
  WarpResult result;
  result.image.create(
      flow.rows, flow.cols, CV_MAKETYPE(CV_32F, image1.channels()));
  result.in_view.create(flow.rows, flow.cols, CV_8UC1);
  switch (type) {
    case CV_8UC1:
      BackwardWarpTyped<uint8_t, 1>(image1, flow, result);
      break;
    case CV_8UC3:
      BackwardWarpTyped<uint8_t, 3>(image1, flow, result);
      break;
    case CV_32FC1:
      BackwardWarpTyped<float, 1>(image1, flow, result);
      break;
    default:  // CV_32FC3
      BackwardWarpTyped<float, 3>(image1, flow, result);
      break;
  }
  return result;
}

ForwardBackwardResult ForwardBackwardError(const cv::Mat& flow_fwd,
                                           const cv::Mat& flow_bwd) {
  CheckFlow(flow_fwd, "ForwardBackwardError: flow_fwd");
  CheckFlow(flow_bwd, "ForwardBackwardError: flow_bwd");
  ForwardBackwardResult result;
  result.error.create(flow_fwd.rows, flow_fwd.cols, CV_32FC1);
  result.in_view.create(flow_fwd.rows, flow_fwd.cols, CV_8UC1);
  const int width1 = flow_bwd.cols;
  const int height1 = flow_bwd.rows;
  constexpr float kInfinity = std::numeric_limits<float>::infinity();
  tbb::parallel_for(tbb::blocked_range<int>(0, flow_fwd.rows),
                    [&](const tbb::blocked_range<int>& rows) {
                      double backward[2];
                      for (int y = rows.begin(); y < rows.end(); ++y) {
                        const cv::Vec2f* fwd_row = flow_fwd.ptr<cv::Vec2f>(y);
                        float* error_row = result.error.ptr<float>(y);
                        uint8_t* in_view_row = result.in_view.ptr<uint8_t>(y);
                        for (int x = 0; x < flow_fwd.cols; ++x) {
                          const double u = fwd_row[x][0];
                          const double v = fwd_row[x][1];
                          const double tx = x + u;
                          const double ty = y + v;
                          if (!InView(width1, height1, tx, ty)) {
                            error_row[x] = kInfinity;
                            in_view_row[x] = 0;
                            continue;
                          }
                          SampleBilinear<float, 2>(flow_bwd, tx, ty, backward);
                          error_row[x] = static_cast<float>(
                              std::hypot(u + backward[0], v + backward[1]));
                          in_view_row[x] = 255;
                        }
                      }
                    });
  return result;
}

cv::Mat ConsistencyConfidence(const cv::Mat& error, double coefficient) {
  PANCONVERT_CHECK_MSG(!error.empty(), "ConsistencyConfidence: error is empty");
  PANCONVERT_CHECK_MSG(error.type() == CV_32FC1,
                       "ConsistencyConfidence: error must be CV_32FC1, got "
                           << cv::typeToString(error.type()));
  PANCONVERT_CHECK_MSG(std::isfinite(coefficient) && coefficient > 0.0,
                       "ConsistencyConfidence: coefficient must be finite and "
                       "> 0, got "
                           << coefficient);
  cv::Mat confidence(error.rows, error.cols, CV_32FC1);
  for (int y = 0; y < error.rows; ++y) {
    const float* error_row = error.ptr<float>(y);
    float* out_row = confidence.ptr<float>(y);
    for (int x = 0; x < error.cols; ++x) {
      const double e = error_row[x];
      out_row[x] = std::isnan(e)
                       ? 0.0f
                       : static_cast<float>(1.0 - std::tanh(coefficient * e));
    }
  }
  return confidence;
}

}  // namespace panconvert
