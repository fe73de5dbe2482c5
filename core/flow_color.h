#pragma once

// Flow visualisation with the Middlebury colour wheel (Baker et al., "A
// Database and Evaluation Methodology for Optical Flow", IJCV 2011).
//
// The wheel has 55 colours in six ramps: red-yellow 15, yellow-green 6,
// green-cyan 4, cyan-blue 11, blue-magenta 13, magenta-red 6. A flow vector
// (u, v), divided by the normalisation radius, gets the hue
// atan2(-v, -u) / pi in [-1, 1], mapped linearly onto wheel positions 0..54
// and interpolated between neighbours; its saturation fades to white at zero
// magnitude (colour = 1 - r (1 - wheel)) for r <= 1 and is darkened by 0.75
// beyond. Channel values are truncated to 0..255 as in the reference code.
// Image convention: x right, y down, so +u (right) is red, +v (down) is
// yellow, -u (left) is light blue and -v (up) is violet.
//
// Output images are CV_8UC3 in BGR order (OpenCV's convention: write them
// with cv::imwrite, or reverse the channels for RGB consumers).

#include <opencv2/core.hpp>

namespace panconvert {

// Number of colours on the Middlebury wheel.
inline constexpr int kFlowColorWheelSize = 55;

// Wheel colour `index` (0..54) as (r, g, b) in 0..255; 0 is pure red.
cv::Vec3b FlowColorWheel(int index);

// BGR colour image of `flow` (CV_32FC2, pixels). `valid` is empty (all valid)
// or CV_8UC1 of flow's size (nonzero = valid). max_radius (pixels) is the
// magnitude shown at full saturation; <= 0 picks the largest valid magnitude
// (1 if all valid flow is zero). Invalid and non-finite pixels are black.
// Throws std::invalid_argument on other types, sizes or a non-finite radius.
cv::Mat FlowToColor(const cv::Mat& flow,
                    const cv::Mat& valid = cv::Mat(),
                    double max_radius = 0.0);

// A size x size BGR legend: the colour of flow (x - c, y - c), c = (size - 1)
// / 2, with radius c, so the inscribed disc is the wheel (corners show the
// darkened colours beyond the radius). 2 <= size <= 16384.
cv::Mat FlowColorLegend(int size);

}  // namespace panconvert
