#pragma once

// FlyingChairs (Dosovitskiy et al. 2015): reader of the native layout and its
// synthetic generator (docs/datasets/flyingchairs.md).
//
//   FlyingChairs_release/data/NNNNN_img1.ppm, NNNNN_img2.ppm, NNNNN_flow.flo
//   FlyingChairs_release/FlyingChairs_train_val.txt   (1 = train, 2 = val)
//
// --root is the FlyingChairs_release folder or its parent; the reader finds
// data/ by content. One forward flow sample per pair (img1 -> img2, dense);
// PPM images are encoded once to PNG.

#include "readers/legacy_reader.h"

#include <filesystem>

namespace panconvert {

const DatasetReader& FlyingChairsReader();

// The FlyingChairs_release folder under `root`: root itself when it holds
// data/*_flow.flo, else root/FlyingChairs_release when that does. Throws
// FileError naming root when neither does.
std::filesystem::path FindFlyingChairsRelease(
    const std::filesystem::path& root);

}  // namespace panconvert
