#include "core/sparse_matches.h"

#include "core/check.h"
#include "core/warp.h"

#include <algorithm>
#include <cmath>

namespace panconvert {
namespace {

void CheckFlowField(const FlowField& field, const char* what) {
  PANCONVERT_CHECK_MSG(!field.flow.empty() && field.flow.type() == CV_32FC2,
                       what << " flow must be a non-empty CV_32FC2 matrix");
  PANCONVERT_CHECK_MSG(
      field.valid.empty() || (field.valid.type() == CV_8UC1 &&
                              field.valid.size() == field.flow.size()),
      what << " valid mask must be empty or CV_8UC1 of the flow's size");
}

bool IsValid(const cv::Mat& valid, int x, int y) {
  return valid.empty() || valid.at<uint8_t>(y, x) != 0;
}

}  // namespace

cv::Mat ForwardBackwardConfidence(const FlowField& forward,
                                  const FlowField& backward,
                                  double coefficient) {
  CheckFlowField(forward, "forward");
  CheckFlowField(backward, "backward");
  const ForwardBackwardResult fb =
      ForwardBackwardError(forward.flow, backward.flow);
  cv::Mat confidence = ConsistencyConfidence(fb.error, coefficient);
  const int w1 = backward.flow.cols;
  const int h1 = backward.flow.rows;
  for (int y = 0; y < confidence.rows; ++y) {
    const cv::Vec2f* f = forward.flow.ptr<cv::Vec2f>(y);
    float* c = confidence.ptr<float>(y);
    for (int x = 0; x < confidence.cols; ++x) {
      if (c[x] == 0.0f) continue;
      bool ok =
          IsValid(forward.valid, x, y) && fb.in_view.at<uint8_t>(y, x) != 0;
      if (ok && !backward.valid.empty()) {
        // The pixels of B that bilinear sampling at q reads.
        const double qx = x + static_cast<double>(f[x][0]);
        const double qy = y + static_cast<double>(f[x][1]);
        const int x0 = static_cast<int>(std::floor(qx));
        const int y0 = static_cast<int>(std::floor(qy));
        const int x1 = std::min(x0 + 1, w1 - 1);
        const int y1 = std::min(y0 + 1, h1 - 1);
        ok = IsValid(backward.valid, x0, y0) &&
             IsValid(backward.valid, x1, y0) &&
             IsValid(backward.valid, x0, y1) && IsValid(backward.valid, x1, y1);
      }
      if (!ok) c[x] = 0.0f;
    }
  }
  return confidence;
}

SparseMatches ExtractSparseMatches(const FlowField& forward,
                                   const FlowField& backward,
                                   const SparseMatchOptions& options) {
  PANCONVERT_CHECK_MSG(options.grid_step >= 1,
                       "grid_step must be >= 1, got " << options.grid_step);
  PANCONVERT_CHECK_MSG(options.max_matches >= 1,
                       "max_matches must be >= 1, got " << options.max_matches);
  PANCONVERT_CHECK_MSG(
      options.min_confidence >= 0.0 && options.min_confidence <= 1.0,
      "min_confidence must be in [0, 1], got " << options.min_confidence);
  const cv::Mat confidence = ForwardBackwardConfidence(
      forward, backward, options.confidence_coefficient);

  struct Candidate {
    int x;
    int y;
    float confidence;
  };
  std::vector<Candidate> candidates;
  const int step = options.grid_step;
  for (int cy = 0; cy < confidence.rows; cy += step) {
    for (int cx = 0; cx < confidence.cols; cx += step) {
      Candidate best{-1, -1, -1.0f};
      const int y_end = std::min(cy + step, confidence.rows);
      const int x_end = std::min(cx + step, confidence.cols);
      for (int y = cy; y < y_end; ++y) {
        const float* c = confidence.ptr<float>(y);
        for (int x = cx; x < x_end; ++x) {
          if (c[x] > best.confidence) best = {x, y, c[x]};
        }
      }
      // A zero confidence is never a match, whatever min_confidence says.
      if (best.confidence > 0.0f &&
          static_cast<double>(best.confidence) >= options.min_confidence) {
        candidates.push_back(best);
      }
    }
  }
  if (candidates.size() > static_cast<size_t>(options.max_matches)) {
    std::stable_sort(candidates.begin(),
                     candidates.end(),
                     [](const Candidate& a, const Candidate& b) {
                       return a.confidence > b.confidence;
                     });
    candidates.resize(static_cast<size_t>(options.max_matches));
  }

  SparseMatches matches;
  matches.points0.reserve(candidates.size());
  matches.points1.reserve(candidates.size());
  matches.confidence.reserve(candidates.size());
  for (const Candidate& c : candidates) {
    const cv::Vec2f f = forward.flow.at<cv::Vec2f>(c.y, c.x);
    matches.points0.emplace_back(c.x, c.y);
    matches.points1.emplace_back(c.x + static_cast<double>(f[0]),
                                 c.y + static_cast<double>(f[1]));
    matches.confidence.push_back(c.confidence);
  }
  return matches;
}

}  // namespace panconvert
