#pragma once

// The row-kernel levels of DepthPoseToFlow (core/depth_flow.h) and an entry
// point that takes the level: the tests compare the levels' bytes with it and
// the depth-flow benchmark their speed. DepthPoseToFlow itself runs the
// widest level the processor has; nothing else chooses a level.

#include "core/depth_flow.h"

namespace panconvert {
namespace internal {

// All levels give byte-identical results.
constexpr int kScalarDepthFlowKernel = 0;  // the portable reference
constexpr int kAvx2DepthFlowKernel = 1;
constexpr int kAvx512DepthFlowKernel = 2;  // AVX-512 F, VL, DQ and BW

// The widest level the processor (and the build: sanitizer builds run the
// scalar kernel only) can run.
int WidestDepthFlowKernelLevel();

// DepthPoseToFlow with the row kernels of level
// min(max_level, WidestDepthFlowKernelLevel()).
DepthToFlowResult DepthPoseToFlowAtKernelLevel(
    int max_level,
    const Camera& camera0,
    const cv::Mat& depth0,
    const Camera& camera1,
    const Rigid3d& cam1_from_cam0,
    DepthKind kind,
    const cv::Mat& depth1 = cv::Mat(),
    const DepthToFlowOptions& options = {});

}  // namespace internal
}  // namespace panconvert
