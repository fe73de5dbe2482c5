#pragma once

// Falling Things (NVIDIA FAT, Tremblay et al. 2018): reader of the native
// layout (docs/datasets/fallingthings.md); its generator is
// synth/fallingthings.h.
//
//   fat/mixed/<scene>_<k>/NNNNNN.{left,right}.jpg, .{left,right}.depth.png
//   fat/single/<object>/<scene>_<k>/...   and _camera_settings.json per folder
//
// No disparity is shipped: stereo GT is d = fx * B / Z from the uint16 depth
// (unit 1e-4 m) with the 6 cm baseline, both directions (the right view from
// the right depth). --root is the fat folder (or its parent); --split is
// mixed|single; --camera left|right picks the reference view (img0).

#include "readers/reader.h"

namespace panconvert {

const Reader& FallingThingsReader();

}  // namespace panconvert
