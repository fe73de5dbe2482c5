#pragma once

// What the readers of Middlebury-style stereo pairs share (Middlebury 2014,
// ETH3D two-view): a disparity PFM with +inf = unknown, a non-occlusion
// mask PNG and a calib.txt (cam0, cam1, doffs, baseline in mm) per scene.

#include "core/disparity.h"
#include "readers/reader.h"

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace panconvert {

// The files of one rectified pair, as seen from its reference camera.
struct MiddleburyStylePair {
  SourcePath image0, image1, disparity, calib;
  SourcePath mask;  // empty when not shipped
  StereoReference reference = StereoReference::kLeft;
};

// image0, image1, disparity, calib and (when present) mask relative to
// `root`: a planned sample's source paths.
std::vector<std::string> MiddleburyStyleSourcePaths(
    const std::filesystem::path& root, const MiddleburyStylePair& pair);

// How a reader counts its mask: the pixels equal to `value`, recorded as
// meta[`meta_name`] (omitted without a mask).
struct MaskCount {
  uint8_t value = 255;
  std::string_view meta_name;
};

// Reads and converts the pair of sample `key`: the flow from the disparity
// (DisparityToFlow: final), both images, split "training" and the metadata
// of the calibration (role, camera, reference, K0 / K1 seen from the
// reference, focal_px, baseline in m, doffs) and the mask count. Throws
// FileError for a disparity that is not 1-channel, an unreadable calib.txt
// or mask, SampleError for a mask of another size. The caller adds its
// valid rule and fields.
SampleParts ConvertMiddleburyStylePair(const MiddleburyStylePair& pair,
                                       const std::string& key,
                                       const MaskCount& count);

}  // namespace panconvert
