#include "synth/vkitti2.h"

#include "formats/camera_text.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/png16.h"
#include "synth/ray_caster.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

// The layout the generator writes, stated independently of the reader (it
// is the reader's test oracle).
constexpr const char* kVersionedPrefix = "vkitti_2.0.3_";
const char* const kScenes[] = {
    "Scene01", "Scene02", "Scene06", "Scene18", "Scene20"};
const char* const kVariations[] = {"clone",
                                   "15-deg-left",
                                   "15-deg-right",
                                   "30-deg-left",
                                   "30-deg-right",
                                   "fog",
                                   "morning",
                                   "overcast",
                                   "rain",
                                   "sunset"};
// Camera_1 is Camera_0 translated by 0.532725 m to the right.
constexpr double kBaseline = 0.532725;
// Native image size and intrinsics (intrinsic.txt rows of every scene).
constexpr int kWidth = 1242;
constexpr int kHeight = 375;
constexpr double kFocal = 725.0087;
constexpr double kCx = 620.5;
constexpr double kCy = 187.0;
// Depth PNG: uint16 centimetres of planar depth, 65535 = sky / far clip.
constexpr uint16_t kSkyRaw = 65535;
constexpr double kMetresPerRaw = 0.01;

std::string Number(int value, int width) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%0*d", width, value);
  return buffer;
}

// Planar depth in centimetres, clipped to the sky code as the renderer's far
// plane at 655.35 m does.
Bytes EncodeDepthPng(const cv::Mat& depth) {
  cv::Mat raw(depth.size(), CV_16UC1);
  for (int y = 0; y < depth.rows; ++y) {
    const float* z = depth.ptr<float>(y);
    uint16_t* r = raw.ptr<uint16_t>(y);
    for (int x = 0; x < depth.cols; ++x) {
      const double cm = static_cast<double>(z[x]) / kMetresPerRaw;
      r[x] = std::isfinite(cm) && cm < kSkyRaw
                 ? static_cast<uint16_t>(std::lround(std::max(cm, 1.0)))
                 : kSkyRaw;
    }
  }
  return EncodePng(raw);
}

// Flow where the surface point lies in front of camera 1 (dense, as Virtual
// KITTI 2 ships it, out-of-view and occluded targets included); B = 0 only
// where the flow is undefined.
Bytes EncodeFlow(const CorrespondenceResult& gt) {
  FlowField field;
  gt.flow.convertTo(field.flow, CV_32FC2);
  field.valid.create(gt.flow.size(), CV_8UC1);
  for (int y = 0; y < field.valid.rows; ++y) {
    const uint8_t* status = gt.status.ptr<uint8_t>(y);
    uint8_t* valid = field.valid.ptr<uint8_t>(y);
    for (int x = 0; x < field.valid.cols; ++x) {
      const auto s = static_cast<CorrespondenceStatus>(status[x]);
      const bool defined = s != CorrespondenceStatus::kNoDepth &&
                           s != CorrespondenceStatus::kBehindTarget;
      valid[x] = defined ? kValid : kInvalid;
      if (!defined) field.flow.at<cv::Vec2f>(y, x) = cv::Vec2f(0, 0);
    }
  }
  return EncodeVkitti2FlowPng(field);
}

void WriteFile(const fs::path& path, const Bytes& bytes) {
  fs::create_directories(path.parent_path());
  WriteFileBytes(path, bytes);
}

}  // namespace

SynthTrajectoryOptions Vkitti2SynthMotion() {
  return {.step = 0.25, .turn_degrees = 2.0, .distance_scale = 1.0};
}

namespace {

// Forward and backward flow PNGs between the neighbouring frames of each
// camera; `frames_dir(kind)` is the sequence's frames/<kind> folder.
template <typename FramesDir>
void WriteFlows(const Scene& scene,
                const std::vector<std::vector<RayCastCamera>>& cameras,
                const FramesDir& frames_dir) {
  for (int k = 0; k < 2; ++k) {
    const std::string folder = "Camera_" + std::to_string(k);
    const int frames = static_cast<int>(cameras[k].size());
    for (int f = 0; f + 1 < frames; ++f) {
      WriteFile(
          frames_dir("forwardFlow") / folder /
              ("flow_" + Number(f, 5) + ".png"),
          EncodeFlow(Correspondence(scene, cameras[k][f], cameras[k][f + 1])));
      WriteFile(
          frames_dir("backwardFlow") / folder /
              ("backwardFlow_" + Number(f + 1, 5) + ".png"),
          EncodeFlow(Correspondence(scene, cameras[k][f + 1], cameras[k][f])));
    }
  }
}

// Sequence `s` (scene s % 5, variation s / 5): images, depth, flows and
// the textgt files.
void WriteSequence(const SynthOptions& options,
                   const Scene& scene,
                   const PinholeCamera& camera,
                   int s,
                   SynthFrames& frames_written) {
  const fs::path sequence =
      fs::path(kScenes[s % 5]) / kVariations[(s / 5) % 10];
  auto frames_dir = [&](const std::string& kind) {
    return options.out / (kVersionedPrefix + kind) / sequence / "frames" / kind;
  };
  // Steps of 0.25 m and 2 degrees: flows of tens of pixels, and frames far
  // enough apart that posed pairs have covisibility inside the default
  // selection range [0.4, 0.95].
  const std::vector<Rigid3d> poses =
      SynthTrajectory(options.seed, s, options.frames, Vkitti2SynthMotion());
  std::vector<std::vector<RayCastCamera>> cameras(2);  // [Camera_k][frame]
  std::vector<Vkitti2Intrinsics> intrinsic_rows;
  std::vector<Vkitti2Extrinsics> extrinsic_rows;
  for (int f = 0; f < options.frames; ++f) {
    const StereoRig rig = SynthStereoRig(camera, poses[f], kBaseline);
    cameras[0].push_back(rig.Left());
    cameras[1].push_back(rig.Right());
    for (int k = 0; k < 2; ++k) {
      const RayCastCamera& cam = cameras[k].back();
      const RenderResult render = Render(scene, cam);
      const std::string folder = "Camera_" + std::to_string(k);
      const std::string number = Number(f, 5);
      WriteFile(frames_dir("rgb") / folder / ("rgb_" + number + ".jpg"),
                EncodeJpeg(render.image));
      WriteFile(frames_dir("depth") / folder / ("depth_" + number + ".png"),
                EncodeDepthPng(render.depth));
      intrinsic_rows.push_back({f, k, kFocal, kFocal, kCx, kCy});
      extrinsic_rows.push_back({f, k, cam.cam_from_world().ToMatrix()});
    }
    frames_written.Written();
  }
  WriteFlows(scene, cameras, frames_dir);
  // Rows ordered by frame, then camera, as the shipped files.
  const fs::path textgt =
      options.out / (std::string(kVersionedPrefix) + "textgt") / sequence;
  fs::create_directories(textgt);
  std::ostringstream intrinsic;
  WriteVkitti2Intrinsics(intrinsic, intrinsic_rows);
  WriteFileBytes(textgt / "intrinsic.txt", AsBytes(intrinsic.str()));
  std::ostringstream extrinsic;
  WriteVkitti2Extrinsics(extrinsic, extrinsic_rows);
  WriteFileBytes(textgt / "extrinsic.txt", AsBytes(extrinsic.str()));
}

}  // namespace

void SynthVkitti2(const SynthOptions& options) {
  if (options.frames < 2) {
    throw std::invalid_argument("synth vkitti2 needs at least 2 frames");
  }
  if (options.sequences > 50) {
    throw std::invalid_argument(
        "synth vkitti2 has 5 scenes x 10 variations (at most 50 sequences)");
  }
  const Scene scene = MakeSynthScene(options.seed);
  const PinholeCamera camera{.width = kWidth,
                             .height = kHeight,
                             .fx = kFocal,
                             .fy = kFocal,
                             .cx = kCx,
                             .cy = kCy};
  SynthFrames frames_written = SynthSequenceFrames(options);
  for (int s = 0; s < options.sequences; ++s) {
    WriteSequence(options, scene, camera, s, frames_written);
  }
}

}  // namespace panconvert
