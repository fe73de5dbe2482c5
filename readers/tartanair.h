#pragma once

// TartanAir: reader of the native layout and its synthetic generator
// (docs/datasets/tartanair.md).

#include "readers/legacy_reader.h"
#include "synth/synth_scene.h"

namespace panconvert {

const DatasetReader& TartanAirReader();

// The camera motion `synth tartanair` uses between frames (0.25 m and 2
// degrees per frame), for tests that recompute the exact trajectory.
SynthTrajectoryOptions TartanAirSynthMotion();

}  // namespace panconvert
