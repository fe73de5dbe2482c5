#pragma once

// The dense flow of rendered optical-flow datasets (FlyingChairs, AutoFlow):
// their renderers give every pixel whose point lies in front of the second
// camera a flow vector, occluded and out-of-view pixels included.

#include "core/types.h"
#include "synth/ray_caster.h"

namespace panconvert {

// The geometric flow of `match` wherever its status is kValid, kOutOfView or
// kOccluded (float32); elsewhere (no surface, behind the target camera) the
// pixel is invalid with flow (0, 0), a Middlebury unknown once written.
FlowField DenseRenderedFlow(const CorrespondenceResult& match);

}  // namespace panconvert
