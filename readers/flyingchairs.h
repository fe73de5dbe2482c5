#pragma once

// FlyingChairs (Dosovitskiy et al. 2015): reader of the native layout
// (docs/datasets/flyingchairs.md); its generator is synth/flyingchairs.h.
//
//   FlyingChairs_release/data/NNNNN_img1.ppm, NNNNN_img2.ppm, NNNNN_flow.flo
//   FlyingChairs_release/FlyingChairs_train_val.txt   (1 = train, 2 = val)
//
// --root is the FlyingChairs_release folder or its parent; the reader finds
// data/ by content. One forward flow sample per pair (img1 -> img2, dense);
// the PPM images are stored as they are (KEY.img0.ppm, KEY.img1.ppm).

#include "readers/reader.h"

namespace panconvert {

const Reader& FlyingChairsReader();

}  // namespace panconvert
