#pragma once

// Falling Things (NVIDIA FAT, Tremblay et al. 2018): reader of the native
// layout and its synthetic generator (docs/datasets/fallingthings.md).
//
//   fat/mixed/<scene>_<k>/NNNNNN.{left,right}.jpg, .{left,right}.depth.png
//   fat/single/<object>/<scene>_<k>/...   and _camera_settings.json per folder
//
// No disparity is shipped: stereo GT is d = fx * B / Z from the uint16 depth
// (unit 1e-4 m) with the 6 cm baseline, both directions (the right view from
// the right depth). --root is the fat folder (or its parent); --split is
// mixed|single; --camera left|right picks the reference view (img0).

#include "readers/legacy_reader.h"

#include <filesystem>

namespace panconvert {

const DatasetReader& FallingThingsReader();

// Baseline of the FAT stereo pair (readme; RAFT-Stereo's loader) and the
// depth unit of the uint16 PNGs.
inline constexpr double kFallingThingsBaselineM = 0.06;
inline constexpr double kFallingThingsDepthUnitM = 1e-4;

// The folder holding mixed/ and single/: root itself, else root/fat. Throws
// FileError naming root when neither does.
std::filesystem::path FindFallingThingsFolder(
    const std::filesystem::path& root);

}  // namespace panconvert
