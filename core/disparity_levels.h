#pragma once

// The row-function levels of DisparityToFlow (core/disparity.h) and an entry
// point that takes the level, for the tests that compare the levels' bytes.
// DisparityToFlow itself runs the widest level the processor has; nothing
// else chooses a level.

#include "core/disparity.h"

namespace panconvert {
namespace internal {

// Both levels give byte-identical results.
constexpr int kPortableDisparityKernel = 0;  // the portable reference
constexpr int kAvx2DisparityKernel = 1;

// The widest level the processor (and the build) can run.
int WidestDisparityKernelLevel();

// DisparityToFlow with the row function of level
// min(max_level, WidestDisparityKernelLevel()).
FlowField DisparityToFlowAtKernelLevel(
    int max_level,
    const cv::Mat& disparity,
    StereoReference reference,
    const DisparityToFlowOptions& options = {});

}  // namespace internal
}  // namespace panconvert
