#pragma once

// Spring (cv-stuttgart) as an evaluation reader: the train split's temporal
// flow (FW: frame F -> F+1, BW: F -> F-1) of both cameras and its stereo
// pairs from disp1_left / disp1_right. The ground truth is stored at twice the
// image resolution with vectors in image pixels; the reader takes GT pixel
// (2x, 2y) for image pixel (x, y) as the authors' data loader does. See
// docs/datasets/spring.md.

#include "readers/reader.h"

namespace panconvert {

const Reader& SpringReader();

}  // namespace panconvert
