#pragma once

// One picture of a sample for people (`panconvert show`, the validation
// report): img0, img1, the flow in Middlebury colours (core/flow_color.h),
// img1 warped into img0 with the flow, the census error map and the valid
// mask, each tile captioned, with a legend strip (colour wheel, error colour
// bar, the sample's verdict and ratios). For a predicted flow with its
// ground truth, a third row shows the end-point error map.

#include "core/convention_check.h"
#include "core/types.h"

#include <opencv2/core.hpp>

#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <vector>

namespace panconvert {

struct PanelOptions {
  int tile_width = 480;  // each tile is scaled to this width (aspect kept)
  // The flow is a matcher's prediction (KEY.json "prediction"), not ground
  // truth: the captions say "predicted flow".
  bool predicted_flow = false;
  // When set (the ground truth of a predicted sample, on img0's grid), a
  // third row shows the end-point error of the flow against it, with a
  // colour bar in px and the mean.
  std::optional<FlowField> ground_truth;
};

// Per-pixel end-point error |flow - gt| of a flow against a ground truth.
struct EndPointError {
  cv::Mat map;            // CV_32FC1, NaN where not compared
  int64_t pixels = 0;     // compared: GT valid and flow valid
  int64_t gt_pixels = 0;  // GT valid
  double mean = std::numeric_limits<double>::quiet_NaN();  // as infer's EPE
  double scale_px = 1.0;  // top of the colour bar: the 95th percentile
                          // rounded up to 1, 2 or 5 x 10^k, >= 1 px
};
// Throws std::invalid_argument when the two fields differ in size.
EndPointError ComputeEndPointError(const FlowField& flow,
                                   const FlowField& ground_truth);

// The captions of the panel's tiles, in drawing order (row by row).
std::vector<std::string> SamplePanelTiles(const PanelOptions& options);

// BGR CV_8UC3 panel. image0/image1: decoded sample images (8-bit BGR or
// gray); check: CheckConventions of the sample; title: first legend line
// (e.g. the key and dataset). Throws std::invalid_argument on bad inputs.
cv::Mat MakeSamplePanel(const cv::Mat& image0,
                        const cv::Mat& image1,
                        const FlowField& flow,
                        const ConventionCheck& check,
                        const std::string& title,
                        const PanelOptions& options = {});

// The error colour map used by the panel: census distance 0 -> dark blue,
// >= max_error -> yellow/white (OpenCV's inferno-like COLORMAP_INFERNO),
// NaN (untested) -> mid gray. CV_8UC3.
cv::Mat ErrorToColor(const cv::Mat& error, double max_error);

}  // namespace panconvert
