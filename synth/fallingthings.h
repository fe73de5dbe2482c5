#pragma once

// The synthetic Falling Things (FAT) layout (readers/fallingthings.h):
// mixed/<scene>_<k>/ and single/<object>/<scene>_<k>/ folders of
// NNNNNN.{left,right}.jpg with uint16 depth PNGs (1e-4 m) of both views and
// the NDDS _camera_settings.json of each folder.

#include "synth/generator.h"

namespace panconvert {

void SynthFallingThings(const SynthOptions& options);

}  // namespace panconvert
