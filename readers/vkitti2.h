#pragma once

// Virtual KITTI 2: reader of the native layout and its synthetic generator
// (docs/datasets/vkitti2.md).

#include "readers/legacy_reader.h"
#include "synth/synth_scene.h"

namespace panconvert {

const DatasetReader& Vkitti2Reader();

// The camera motion `synth vkitti2` uses between frames (0.25 m and 2
// degrees per frame), for tests that recompute the exact trajectory.
SynthTrajectoryOptions Vkitti2SynthMotion();

}  // namespace panconvert
