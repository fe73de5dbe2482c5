#pragma once

// KITTI 2012 and KITTI 2015 (the stereo / flow benchmarks' training split) as
// evaluation readers (docs/datasets/kitti.md).
//
// Native layout under the root (as data_stereo_flow.zip / data_scene_flow.zip
// unpack):
//   KITTI 2015: training/image_2/NNNNNN_{10,11}.png (left colour camera),
//               image_3/ (right), flow_occ/ and flow_noc/NNNNNN_10.png,
//               disp_occ_0/ and disp_noc_0/NNNNNN_10.png.
//   KITTI 2012: training/colored_0/ (left colour), colored_1/ (right),
//               flow_occ/, flow_noc/, disp_occ/, disp_noc/.
// Flow: frame 10 -> 11 of the left camera (KITTI 16-bit flow PNG, valid where
// B != 0). Stereo: left -> right of frame 10 from the left disparity (uint16 /
// 256, 0 = no ground truth). KITTI ships no right-view disparity, so there is
// no right -> left sample. --pass occ (default: every pixel with ground truth)
// or noc (non-occluded pixels only) picks the ground-truth folders.

#include "readers/reader.h"

namespace panconvert {

const Reader& Kitti2012Reader();
const Reader& Kitti2015Reader();

}  // namespace panconvert
