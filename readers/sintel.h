#pragma once

// MPI Sintel optical flow, training split, as an evaluation reader
// (docs/datasets/sintel.md).
//
// Native layout under the root (MPI-Sintel-complete.zip):
//   training/{clean,final}/<scene>/frame_NNNN.png   (frames from 0001)
//   training/flow/<scene>/frame_NNNN.flo            (frame NNNN -> NNNN+1)
//   training/occlusions/<scene>/frame_NNNN.png      (255 = occluded / leaves
//                                                    the frame, 0 = visible)
//   training/invalid/<scene>/frame_NNNN.png         (nonzero = invalid)
// One forward-flow sample per .flo (Sintel ships no backward flow); --pass
// clean (default) or final picks the images. Valid: the .flo value is known
// and |u|, |v| < 1000, minus the invalid mask where it is shipped. Occluded
// pixels stay valid (Sintel's "all" EPE counts them); their count and the
// mask path are recorded in the sample's JSON.

#include "readers/reader.h"

namespace panconvert {

const Reader& SintelReader();

}  // namespace panconvert
