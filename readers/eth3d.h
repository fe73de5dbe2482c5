#pragma once

// ETH3D low-res two-view stereo, training split, as an evaluation reader
// (docs/datasets/eth3d.md).
//
// Native layout under the root (two_view_training.7z +
// two_view_training_gt.7z):
//   two_view_training/<scene>/im0.png, im1.png   left / right, grey, rectified
//                            calib.txt           Middlebury-style
//   two_view_training_gt/<scene>/disp0GT.pfm     left disparity, inf = unknown
//                               mask0nocc.png    255 = non-occluded
// (GT files beside the images are accepted too.) Stereo l2r only: no right
// disparity is shipped.

#include "readers/reader.h"

namespace panconvert {

const Reader& Eth3dReader();

}  // namespace panconvert
