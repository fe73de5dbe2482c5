#pragma once

// The embedded main job until the dataset converters exist: a synthetic scene
// is rendered by the ray caster, converted by the core kernels (depth + pose
// -> flow, disparity -> flow, flow -> depth) and checked against the exact
// correspondences that the ray caster computes by its own route.

#include "core/types.h"

#include <string>
#include <vector>

namespace panconvert {

struct SyntheticCheckOptions {
  // At 640x480 validity disagreements (only at depth discontinuities) stay
  // well under the 0.5 % bar; at 160x120 they approach it.
  int width = 640;
  int height = 480;
  // Relative depth tolerance of the occlusion test on rendered depth.
  double occlusion_threshold = 0.01;
  // Pass bars (DESIGN.md §7).
  double max_flow_error_px = 1e-4;
  double max_relative_depth_error = 1e-4;
  double min_status_agreement = 0.995;
};

// One conversion checked against the ray-cast ground truth.
struct SyntheticCheckCase {
  std::string name;        // e.g. "posed/pinhole/forward"
  std::string conversion;  // which core function was checked
  int pixels = 0;          // img0 pixels
  int valid_both = 0;      // valid in the conversion and the ground truth
  std::string unit;        // "px" or "relative depth"
  // Max error on valid_both pixels against the ground truth computed from the
  // values actually stored (float32 depth / disparity): the 1e-4 px bar.
  double max_error = 0.0;
  // Max error against the exact geometry (before float32 storage).
  double max_error_exact = 0.0;
  double status_agreement = 1.0;  // fraction of pixels whose validity agrees
  bool passed = false;
};

struct SyntheticCheckSummary {
  std::vector<SyntheticCheckCase> cases;
  // Images and fields of the first posed case, for pictures.
  cv::Mat image0, image1;
  FlowField flow;

  bool AllPassed() const;
  std::string BriefReport() const;
};

// Throws std::invalid_argument on bad options.
SyntheticCheckSummary RunSyntheticCheck(const SyntheticCheckOptions& options);

}  // namespace panconvert
