#include "synth/dynamic_replica.h"

#include "core/camera.h"
#include "core/pose.h"
#include "formats/binary_io.h"
#include "formats/dynamic_replica_annotations.h"
#include "formats/image.h"
#include "formats/png16.h"
#include "synth/ray_caster.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// The layout's names, stated independently of the reader (the generator is
// its test oracle).
std::string Frame(int f) {
  char buffer[16];
  std::snprintf(buffer, sizeof(buffer), "%04d", f);
  return buffer;
}

fs::path IndexPath(const fs::path& root, const std::string& split) {
  return root / split / ("frame_annotations_" + split + ".jgz");
}

// Half the native 1280 x 720 (the reader takes every intrinsic from the
// records, so the size only sets the cost); a principal point off the centre
// so that a sign error in the NDC conversion shows.
constexpr int kSynthWidth = 640;
constexpr int kSynthHeight = 360;
constexpr double kSynthFocalPx = 480.0;
constexpr double kSynthPrincipalNdcX = 0.02;
constexpr double kSynthPrincipalNdcY = -0.03;
constexpr double kSynthBaseline = 0.1;
constexpr double kSynthFps = 30.0;

json Vector3Json(const Vector3d& v) { return json::array({v[0], v[1], v[2]}); }

// The PyTorch3D viewpoint of an OpenCV camera: the inverse of the reader's
// conversion (R_p3d = R_cv^T S, T_p3d = S t_cv, S = diag(-1, -1, 1); f_ndc =
// f_px / s, p_ndc = (W/2 - (c + 0.5)) / s).
json ViewpointJson(const PinholeCamera& camera, const Rigid3d& cam_from_world) {
  const Matrix3d s = OpenCVFromCameraAxes(CameraAxes::kPyTorch3D);
  const Matrix3d r = cam_from_world.rotation.transpose() * s;
  const Vector3d t = s * cam_from_world.translation;
  const double scale = std::min(camera.width, camera.height) / 2.0;
  json rows = json::array();
  for (int i = 0; i < 3; ++i) {
    rows.push_back(json::array({r(i, 0), r(i, 1), r(i, 2)}));
  }
  return {
      {"R", rows},
      {"T", Vector3Json(t)},
      {"focal_length", json::array({camera.fx / scale, camera.fy / scale})},
      {"principal_point",
       json::array({(camera.width / 2.0 - (camera.cx + 0.5)) / scale,
                    (camera.height / 2.0 - (camera.cy + 0.5)) / scale})},
      {"intrinsics_format", "ndc_isotropic"},
  };
}

Bytes EncodeFlowMask(const CorrespondenceResult& gt) {
  cv::Mat mask(gt.status.size(), CV_8UC1);
  for (int y = 0; y < mask.rows; ++y) {
    for (int x = 0; x < mask.cols; ++x) {
      mask.at<uint8_t>(y, x) =
          static_cast<CorrespondenceStatus>(gt.status.at<uint8_t>(y, x)) ==
                  CorrespondenceStatus::kValid
              ? 255
              : 0;
    }
  }
  return EncodePng(mask);
}

Bytes EncodeFlow(const CorrespondenceResult& gt) {
  cv::Mat flow;
  gt.flow.convertTo(flow, CV_32FC2);
  return EncodeDynamicReplicaFlowPng(flow);
}

}  // namespace

SynthTrajectoryOptions DynamicReplicaSynthMotion() {
  return {.step = 0.2, .turn_degrees = 2.0, .distance_scale = 1.0};
}

namespace {

// Writes frame `f` of one side (image, depth, foreground mask, flows to the
// neighbouring frames with their masks) and returns its FrameAnnotation.
json WriteFrame(const Scene& scene,
                const PinholeCamera& camera,
                const fs::path& split_dir,
                const std::string& sequence,
                const std::string& side,
                const std::vector<RayCastCamera>& views,
                int f) {
  const std::string dir_name = sequence + "_source_" + side;
  const std::string frame = Frame(f);
  const RenderResult render = Render(scene, views[f]);
  const std::string image =
      dir_name + "/images/" + dir_name + "-" + frame + ".png";
  const std::string depth =
      dir_name + "/depths/" + dir_name + "_" + frame + ".geometric.png";
  const std::string mask =
      dir_name + "/masks/" + dir_name + "-" + frame + ".png";
  WriteFileBytes(split_dir / image, EncodePng(render.image));
  WriteFileBytes(split_dir / depth, EncodeDynamicReplicaDepthPng(render.depth));
  // Foreground masks: the synthetic scene has no moving object.
  WriteFileBytes(split_dir / mask,
                 EncodePng(cv::Mat::zeros(kSynthHeight, kSynthWidth, CV_8UC1)));
  json record = {
      {"sequence_name", sequence},
      {"frame_number", f},
      {"frame_timestamp", f / kSynthFps},
      {"image",
       {{"path", image}, {"size", json::array({kSynthHeight, kSynthWidth})}}},
      {"depth",
       {{"path", depth}, {"scale_adjustment", 1.0}, {"mask_path", nullptr}}},
      {"mask", {{"path", mask}, {"mass", 0.0}}},
      {"viewpoint", ViewpointJson(camera, views[f].cam_from_world())},
      {"meta", nullptr},
      {"camera_name", side},
      {"instance_id_map_path", nullptr},
      {"flow_forward", nullptr},
      {"flow_forward_mask", nullptr},
      {"flow_backward", nullptr},
      {"flow_backward_mask", nullptr},
      // Long-range trajectories (torch files, left view only) are not
      // written: the reader does not use them.
      {"trajectories", nullptr},
  };
  const std::string flow_name = dir_name + "_" + frame + ".png";
  const int frames = static_cast<int>(views.size());
  for (const bool forward : {true, false}) {
    const int other = forward ? f + 1 : f - 1;
    if (other < 0 || other >= frames) continue;
    const CorrespondenceResult gt =
        Correspondence(scene, views[f], views[other]);
    const std::string folder = forward ? "flow_forward" : "flow_backward";
    const std::string flow = dir_name + "/" + folder + "/" + flow_name;
    const std::string flow_mask =
        dir_name + "/" + folder + "_mask/" + flow_name;
    WriteFileBytes(split_dir / flow, EncodeFlow(gt));
    WriteFileBytes(split_dir / flow_mask, EncodeFlowMask(gt));
    record[folder] = {{"path", flow}};
    record[folder + "_mask"] = {{"path", flow_mask}};
  }
  return record;
}

}  // namespace

void SynthDynamicReplica(const SynthOptions& options) {
  if (options.frames < 2) {
    throw std::invalid_argument(
        "synth dynamic_replica needs at least 2 frames");
  }
  const Scene scene = MakeSynthScene(options.seed);
  const double scale = std::min(kSynthWidth, kSynthHeight) / 2.0;
  const PinholeCamera camera{
      .width = kSynthWidth,
      .height = kSynthHeight,
      .fx = kSynthFocalPx,
      .fy = kSynthFocalPx,
      .cx = kSynthWidth / 2.0 - kSynthPrincipalNdcX * scale - 0.5,
      .cy = kSynthHeight / 2.0 - kSynthPrincipalNdcY * scale - 0.5};
  const std::string split = "valid";
  const fs::path split_dir = options.out / split;
  json records = json::array();
  SynthFrames frames_written(options,
                             2 * static_cast<uint64_t>(options.sequences) *
                                 static_cast<uint64_t>(options.frames));
  for (int s = 0; s < options.sequences; ++s) {
    char name[32];
    std::snprintf(name, sizeof(name), "raycast%03d-3_obj", s);
    const std::string sequence = name;
    const std::vector<Rigid3d> poses = SynthTrajectory(
        options.seed, s, options.frames, DynamicReplicaSynthMotion());
    std::map<std::string, std::vector<RayCastCamera>> cameras;
    for (int f = 0; f < options.frames; ++f) {
      const StereoRig rig = SynthStereoRig(camera, poses[f], kSynthBaseline);
      cameras["left"].push_back(rig.Left());
      cameras["right"].push_back(rig.Right());
    }
    // The index lists all left frames of a sequence, then all right frames
    // (the notebook: record 0 is left frame 0, record 300 right frame 0).
    for (const std::string side : {"left", "right"}) {
      const fs::path dir = split_dir / (sequence + "_source_" + side);
      for (const char* sub : {"images",
                              "depths",
                              "masks",
                              "flow_forward",
                              "flow_forward_mask",
                              "flow_backward",
                              "flow_backward_mask"}) {
        fs::create_directories(dir / sub);
      }
      for (int f = 0; f < options.frames; ++f) {
        records.push_back(WriteFrame(
            scene, camera, split_dir, sequence, side, cameras[side], f));
        frames_written.Written();
      }
    }
  }
  WriteFileBytes(IndexPath(options.out, split), GzipText(records.dump()));
}

}  // namespace panconvert
