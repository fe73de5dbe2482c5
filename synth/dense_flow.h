#pragma once

// The independent pairs of rendered optical-flow datasets (FlyingChairs,
// AutoFlow): two views of the synthetic scene a short camera move apart,
// with the dense flow their renderers give, every pixel whose point lies in
// front of the second camera holding a vector (occluded and out-of-view
// pixels included).

#include "core/types.h"
#include "synth/generator.h"
#include "synth/ray_caster.h"

#include <cstdint>
#include <functional>

namespace panconvert {

// The geometric flow of `match` wherever its status is kValid, kOutOfView or
// kOccluded (float32); elsewhere (no surface, behind the target camera) the
// pixel is invalid with flow (0, 0), a Middlebury unknown once written.
FlowField DenseRenderedFlow(const CorrespondenceResult& match);

struct RenderedFlowPair {
  cv::Mat image0, image1;  // CV_8UC3 renders
  FlowField flow;          // DenseRenderedFlow of image0 -> image1
};

// Pair `index` of `scene` (MakeSynthScene(seed)): its own two-pose camera
// move, larger than the trajectory default as the objects of these datasets
// move several pixels, seen by a centred pinhole of the given size and focal
// length (these datasets ship no intrinsics).
RenderedFlowPair RenderFlowPair(const Scene& scene,
                                uint64_t seed,
                                int index,
                                int width,
                                int height,
                                double focal_px);

// Pairs 0 .. options.sequences x options.frames - 1 of
// MakeSynthScene(options.seed), rendered in order (RenderFlowPair) and each
// handed to `write`, then counted as a written frame (SynthFrames).
void RenderFlowPairs(
    const SynthOptions& options,
    int width,
    int height,
    double focal_px,
    const std::function<void(int index, const RenderedFlowPair& pair)>& write);

}  // namespace panconvert
