#pragma once

// CREStereo synthetic stereo dataset (Li et al., CVPR 2022): reader of the
// native layout and its synthetic generator (docs/datasets/crestereo.md).
//
//   stereo_trainset/crestereo/{tree,shapenet,reflective,hole}/
//       <prefix>_left.jpg, <prefix>_right.jpg,
//       <prefix>_left.disp.png, <prefix>_right.disp.png
//
// Disparity: uint16 PNG, d = value / 32 px, 0 = no disparity; both views'
// maps are positive. --root is the crestereo folder (or stereo_trainset
// above it); --split is a subset name; --camera left|right picks the
// reference view (img0). Stereo both directions.

#include "readers/legacy_reader.h"

#include <filesystem>

namespace panconvert {

const DatasetReader& CreStereoReader();

// The folder that holds the subset folders: root itself, else root/crestereo.
// Throws FileError naming root when neither holds any subset folder.
std::filesystem::path FindCreStereoFolder(const std::filesystem::path& root);

}  // namespace panconvert
