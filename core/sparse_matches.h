#pragma once

// Forward-backward consistency -> confidence -> sparse matches (DESIGN.md §6,
// docs/inference.md; the pose step of PanMatch's public code, peers.md §1.1).
//
// Confidence of a forward match p -> q = p + F(p): c = 1 - tanh(k e) with the
// forward-backward error e = |F(p) + B(q)| (core/warp.h, B sampled bilinearly
// at q; k = 0.1 as PanMatch uses for pose). c = 0 where F(p) is invalid, q is
// out of view of img1 (DESIGN.md §2 in-view rule) or any of the (up to four)
// pixels of B around q is invalid.
//
// Sampling rule (deterministic, replaces PanMatch's random RoMa-style
// "balanced" draw, whose KDE step exists to spread the matches over the image):
// img0 is cut into grid_step x grid_step cells (the last row / column of cells
// may be smaller); each cell contributes its most confident pixel (ties: the
// first in row-major order) if its confidence is >= min_confidence. When more
// than max_matches cells qualify, the max_matches most confident are kept
// (ties: cell order, row-major). The default min_confidence 0.95 keeps
// e < atanh(0.05) / 0.1 = 0.50 px, the constant term of the UnFlow test.

#include "core/types.h"

#include <cstddef>
#include <vector>

namespace panconvert {

struct SparseMatchOptions {
  double confidence_coefficient = 0.1;  // k in 1 - tanh(k e); finite, > 0
  double min_confidence = 0.95;         // in [0, 1]
  int grid_step = 8;                    // >= 1
  int max_matches = 10000;              // >= 1
};

// Matches p0[i] (img0 pixels) <-> p1[i] = p0[i] + F(p0[i]) (img1 pixels).
struct SparseMatches {
  std::vector<Vector2d> points0;
  std::vector<Vector2d> points1;
  std::vector<double> confidence;

  size_t size() const { return points0.size(); }
};

// The per-pixel confidence above (CV_32FC1, forward's shape, in [0, 1]).
// forward: img0 -> img1; backward: img1 -> img0 (its own shape). Throws
// std::invalid_argument on malformed fields (types, mask sizes).
cv::Mat ForwardBackwardConfidence(const FlowField& forward,
                                  const FlowField& backward,
                                  double coefficient = 0.1);

// Matches sampled from the confidence by the rule above. Throws
// std::invalid_argument on malformed fields or options.
SparseMatches ExtractSparseMatches(const FlowField& forward,
                                   const FlowField& backward,
                                   const SparseMatchOptions& options = {});

}  // namespace panconvert
