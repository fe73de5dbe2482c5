#pragma once

// Middlebury 2014 stereo, MiddEval3 training sets, as an evaluation reader
// (docs/datasets/middlebury2014.md).
//
// Native layout under the root (MiddEval3-data-*.zip, MiddEval3-GT0-*.zip):
//   training{Q,H,F}/<Scene>/im0.png, im1.png   left / right, rectified
//                          disp0GT.pfm          left disparity, inf = unknown
//                          disp1GT.pfm          right disparity (optional)
//                          mask0nocc.png        255 non-occluded, 128
//                                               occluded, 0 no ground truth
//                          calib.txt            cam0, cam1, doffs, baseline
// --pass Q (default), H or F picks the resolution. Stereo l2r from disp0GT
// (F = (-d, 0)); r2l from disp1GT where it is shipped (F = (+d, 0)).

#include "readers/reader.h"

namespace panconvert {

const Reader& Middlebury2014Reader();

}  // namespace panconvert
