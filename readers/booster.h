#pragma once

// Booster (CVLAB-Unibo) as an evaluation reader: the train/balanced stereo
// scenes, every illumination image im<k> of a scene paired with the scene's
// one ground truth (disp_00.npy for left -> right, disp_02.npy for right ->
// left where shipped), calibration from calib_00-02.xml. See
// docs/datasets/booster.md.

#include "readers/reader.h"

namespace panconvert {

const Reader& BoosterReader();

}  // namespace panconvert
