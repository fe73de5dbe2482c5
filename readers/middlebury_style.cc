#include "readers/middlebury_style.h"

#include "formats/camera_text.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/pfm.h"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

namespace panconvert {

std::vector<std::string> MiddleburyStyleSourcePaths(
    const std::filesystem::path& root, const MiddleburyStylePair& pair) {
  return RootRelativeSourcePaths(
      root, {pair.image0, pair.image1, pair.disparity, pair.calib, pair.mask});
}

SampleParts ConvertMiddleburyStylePair(const MiddleburyStylePair& pair,
                                       const std::string& key,
                                       const MaskCount& count) {
  const PfmImage disparity = ReadPfm(pair.disparity);
  if (disparity.header.channels != 1) {
    throw FileError(pair.disparity,
                    "has " + std::to_string(disparity.header.channels) +
                        " channels, expected a 1-channel disparity (Pf)");
  }
  const MiddleburyCalib calib = ReadMiddleburyCalib(pair.calib);
  SampleParts parts;
  // Unknown = +inf: DisparityToFlow marks non-finite and d <= 0 invalid and
  // holds FinalizeFlowField's rules.
  parts.flow = DisparityToFlow(disparity.data, pair.reference);
  parts.flow_final = true;
  int64_t counted = -1;
  if (!pair.mask.empty()) {
    const cv::Mat mask = ReadImage(pair.mask, cv::IMREAD_GRAYSCALE);
    CheckSameSize(mask.size(), parts.flow.flow.size(), key + " mask");
    counted = cv::countNonZero(mask == count.value);
  }
  parts.image0 = ReadSampleImage(pair.image0);
  parts.image1 = ReadSampleImage(pair.image1);
  parts.split = "training";
  const bool left = pair.reference == StereoReference::kLeft;
  const Matrix3d& k0 = left ? calib.cam0 : calib.cam1;
  const Matrix3d& k1 = left ? calib.cam1 : calib.cam0;
  nlohmann::json& meta = parts.meta;
  meta["role"] = "evaluation";
  meta["camera"] = left ? "left" : "right";
  meta["reference"] = left ? "left" : "right";
  meta["disparity_source"] = "disparity";
  meta["camera_model"] = "pinhole";
  // calib.txt as stored (Middlebury's pixel origin is not stated; the
  // principal points are copied unchanged).
  meta["K0"] = CameraMatrixJson(k0(0, 0), k0(1, 1), k0(0, 2), k0(1, 2));
  meta["K1"] = CameraMatrixJson(k1(0, 0), k1(1, 1), k1(0, 2), k1(1, 2));
  meta["focal_px"] = calib.cam0(0, 0);
  meta["baseline"] = calib.baseline / 1000.0;  // mm -> m
  meta["baseline_unit"] = "m";
  // Z = baseline f / (d + doffs): doffs matters for depth only; the flow
  // between the rectified images is (-d, 0) / (+d, 0).
  meta["doffs"] = calib.doffs;
  if (counted >= 0) meta[std::string(count.meta_name)] = counted;
  return parts;
}

}  // namespace panconvert
