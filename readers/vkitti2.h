#pragma once

// Virtual KITTI 2 (docs/datasets/vkitti2.md): the per-tarball layout
// vkitti_2.0.3_<kind>/SceneXX/<variation>/frames/... (rgb JPG, depth PNG in
// cm, forward / backward flow PNG) with intrinsic.txt and extrinsic.txt in
// vkitti_2.0.3_textgt, or the tarballs merged under the root. Flow pairs,
// stereo pairs (disparity from depth) and posed pairs of one camera.

#include "readers/reader.h"

namespace panconvert {

const Reader& Vkitti2Reader();

}  // namespace panconvert
