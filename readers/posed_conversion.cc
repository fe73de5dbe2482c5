#include "readers/posed_conversion.h"

#include "core/depth_flow.h"

#include <algorithm>

namespace panconvert {

void ReprojectPosedPair(const PosedPairCameras& cameras,
                        const cv::Mat& depth0,
                        const cv::Mat& depth1,
                        const PosedFlowRule& rule,
                        SampleParts& parts) {
  DepthToFlowOptions options;
  options.occlusion_threshold = rule.occlusion_threshold;
  parts.flow = DepthPoseToFlow(cameras.camera0,
                               depth0,
                               cameras.camera1,
                               cameras.cam1_from_cam0,
                               rule.depth_kind,
                               depth1,
                               options)
                   .flow;
  // DepthPoseToFlow zeroes the flow of every invalid pixel, and a valid one
  // moves a pixel of img0 onto img1, so |u| <= max(W0, W1) - 1 and
  // |v| <= max(H0, H1) - 1. Within img0's validity bound, 2 max(W0, H0),
  // FinalizeFlowField would change nothing; only an img1 over twice img0's
  // larger side can move a pixel beyond it.
  const int side0 = std::max(Width(cameras.camera0), Height(cameras.camera0));
  const int side1 = std::max(Width(cameras.camera1), Height(cameras.camera1));
  parts.flow_final = side1 <= 2 * side0;
  parts.valid_rule = rule.valid_rule;
  nlohmann::json& meta = parts.meta;
  meta["T_10"] = PoseMatrixJson(cameras.cam1_from_cam0);
  meta["depth_kind"] =
      rule.depth_kind == DepthKind::kPlanarZ ? "planar_z" : "ray_distance";
  meta["depth_unit"] = rule.depth_unit;
  if (!rule.pose_unit.empty()) meta["pose_unit"] = rule.pose_unit;
  meta["occlusion_threshold"] = rule.occlusion_threshold;
}

std::vector<PosedDirection> PosedDirections(const PosedPairSelection& selection,
                                            const PosedSequence& sequence) {
  std::vector<PosedDirection> directions;
  for (const ScoredPair& pair : selection.pairs) {
    const std::string a = sequence.view_name(pair.frame0);
    const std::string b = sequence.view_name(pair.frame1);
    const std::string key_ab = MakeSampleKey(sequence.key_prefix + a + "_" + b);
    const std::string key_ba = MakeSampleKey(sequence.key_prefix + b + "_" + a);
    directions.push_back(
        {pair.frame0, pair.frame1, key_ab, key_ba, pair.covisibility});
    directions.push_back(
        {pair.frame1, pair.frame0, key_ba, key_ab, pair.covisibility});
  }
  return directions;
}

}  // namespace panconvert
