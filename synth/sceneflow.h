#pragma once

// The synthetic SceneFlow layouts (readers/sceneflow.h): rendered stereo
// sequences with clean and final passes, disparity and optical flow PFMs in
// both directions and camera_data.txt, nested as FlyingThings3D
// (TRAIN/A/NNNN, frames from 0006) or Monkaa (<scene>, frames from 0000).

#include "synth/generator.h"

namespace panconvert {

void SynthFlyingThings3D(const SynthOptions& options);
void SynthMonkaa(const SynthOptions& options);

}  // namespace panconvert
