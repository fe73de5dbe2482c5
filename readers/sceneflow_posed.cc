#include "readers/sceneflow_posed.h"

#include "core/depth_flow.h"
#include "core/pair_selection.h"
#include "formats/file_error.h"
#include "readers/sceneflow.h"

#include <cmath>
#include <string>
#include <vector>

namespace panconvert::sceneflow {

namespace fs = std::filesystem;

namespace {

constexpr std::string_view kCameraDataFolder = "camera_data";
constexpr std::string_view kCameraDataName = "camera_data.txt";

PinholeCamera SceneFlowCamera() {
  return PinholeCamera::SquarePixels(kSceneFlowWidth,
                                     kSceneFlowHeight,
                                     kSceneFlowFocalPx,
                                     kSceneFlowCx,
                                     kSceneFlowCy);
}

// Planar depth (CV_32F, scene units) Z = f B / d from a disparity PFM; 0
// (no depth) where d is not finite or <= 0. The posed pairs rely on the
// fixed intrinsics, so the map must have the native size.
cv::Mat ReadDepthFromDisparity(const fs::path& path) {
  const cv::Mat disparity = ReadDisparityPfm(path);
  if (disparity.size() != cv::Size(kSceneFlowWidth, kSceneFlowHeight)) {
    throw FileError(path,
                    "disparity is " + std::to_string(disparity.cols) + "x" +
                        std::to_string(disparity.rows) +
                        "; posed pairs use the fixed intrinsics of the "
                        "960x540 renders");
  }
  cv::Mat depth(disparity.size(), CV_32FC1);
  const double focal_baseline = kSceneFlowFocalPx * kSceneFlowBaseline;
  for (int y = 0; y < depth.rows; ++y) {
    const float* d = disparity.ptr<float>(y);
    float* z = depth.ptr<float>(y);
    for (int x = 0; x < depth.cols; ++x) {
      z[x] = std::isfinite(d[x]) && d[x] > 0.0f
                 ? static_cast<float>(focal_baseline / d[x])
                 : 0.0f;
    }
  }
  return depth;
}

}  // namespace

FlowField PosedFlow(const SceneFlowEntry& entry) {
  const cv::Mat depth0 = ReadDepthFromDisparity(entry.ground_truth);
  const cv::Mat depth1 = ReadDepthFromDisparity(entry.ground_truth1);
  DepthToFlowOptions flow_options;
  flow_options.occlusion_threshold = kPosedOcclusionThreshold;
  const PinholeCamera camera = SceneFlowCamera();
  return DepthPoseToFlow(camera,
                         depth0,
                         camera,
                         entry.cam1_from_cam0,
                         DepthKind::kPlanarZ,
                         depth1,
                         flow_options)
      .flow;
}

// Posed pairs of each camera: depth from the disparity of both frames +
// camera_data.txt, chosen by covisibility (core/pair_selection.h defaults,
// DESIGN.md §5). Frames missing from camera_data.txt (some FlyingThings3D
// sequences) and excluded images take no part.
void SceneEnumeration::AddPosed() {
  const fs::path camera_data = root_ / std::string(kCameraDataFolder) /
                               scene_.relative / std::string(kCameraDataName);
  if (!IsRegularFile(camera_data)) return;
  PlannedSample base;
  base.task = TaskKind::kPosed;
  base.group = scene_.split;
  std::map<int, SceneFlowCameraFrame> poses;
  try {
    for (const SceneFlowCameraFrame& f : ReadSceneFlowCameraData(camera_data))
      poses.emplace(f.frame, f);
  } catch (const FileError& e) {
    // No pose, no posed pair of this scene: one reject stands for them.
    AppendPlanningRejects(
        entries_,
        {PosesUnreadableReject(base,
                               key_prefix_ + "posed_unreadable",
                               root_,
                               camera_data,
                               e,
                               scene_.relative)});
  }
  for (const std::string& camera : selection_.cameras) {
    AddPosedOfCamera(camera, camera_data, poses, base);
  }
}

void SceneEnumeration::AddPosedOfCamera(
    const std::string& camera,
    const fs::path& camera_data,
    const std::map<int, SceneFlowCameraFrame>& poses,
    const PlannedSample& base) {
  std::vector<std::string> views;
  std::vector<Rigid3d> cam_from_world;
  for (const std::string& frame : frames_) {
    const auto pose = poses.find(std::stoi(frame));
    if (pose == poses.end() || !IsRegularFile(DisparityPath(camera, frame))) {
      continue;
    }
    if (Excluded(camera, frame)) continue;
    views.push_back(frame);
    cam_from_world.push_back(camera == "left"
                                 ? pose->second.LeftCamFromWorld()
                                 : pose->second.RightCamFromWorld());
  }
  const PinholeCamera view_camera = SceneFlowCamera();
  const PosedPairSelection selection = SelectPosedPairsOfReadableViews(
      static_cast<int>(views.size()), [&](int i) {
        return PosedView{
            view_camera,
            cam_from_world[i],
            ReadDepthFromDisparity(DisparityPath(camera, views[i])),
            DepthKind::kPlanarZ};
      });
  for (const ScoredPair& pair : selection.pairs) {
    for (const bool forward : {true, false}) {
      const int i0 = forward ? pair.frame0 : pair.frame1;
      const int i1 = forward ? pair.frame1 : pair.frame0;
      SceneFlowEntry entry;
      entry.planned.task = TaskKind::kPosed;
      entry.kind = SampleKind::kPosed;
      entry.camera = camera;
      entry.frame0 = views[i0];
      entry.frame1 = views[i1];
      entry.image0 = ImagePath(camera, views[i0]);
      entry.image1 = ImagePath(camera, views[i1]);
      entry.ground_truth = DisparityPath(camera, views[i0]);
      entry.ground_truth1 = DisparityPath(camera, views[i1]);
      entry.camera_data = camera_data;
      entry.cam1_from_cam0 = cam_from_world[i1] * cam_from_world[i0].Inverse();
      entry.covisibility = pair.covisibility;
      Add(std::move(entry), camera + "_posed_" + views[i0] + "_" + views[i1]);
    }
  }
  AppendPlanningRejects(entries_,
                        DroppedViewRejects(selection,
                                           base,
                                           root_,
                                           key_prefix_ + camera + "_posed_",
                                           static_cast<int>(views.size()),
                                           [&](int i) { return views[i]; }));
}

}  // namespace panconvert::sceneflow
