#include "synth/tartanair.h"

#include "core/pose.h"
#include "formats/array.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/npy.h"
#include "synth/ray_caster.h"

#include <Eigen/Geometry>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

namespace panconvert {

namespace fs = std::filesystem;

namespace {

// castacks/tartanair_tools data_type.md: one pinhole camera, fx = fy = 320,
// cx = 320, cy = 240, 640 x 480, stereo baseline 0.25 m. Stated here apart
// from the reader: the generator is its oracle.
constexpr int kWidth = 640;
constexpr int kHeight = 480;
constexpr double kFocal = 320.0;
constexpr double kCx = 320.0;
constexpr double kCy = 240.0;
constexpr double kBaseline = 0.25;

// Mask codes of flow/<a>_<b>_mask.npy (tartanair_tools
// flow_and_warping_error.py: CROSS_OCC = 1, OUT_OF_FOV = 100, 0 elsewhere).
constexpr uint8_t kMaskValid = 0;
constexpr uint8_t kMaskCrossOcclusion = 1;
constexpr uint8_t kMaskOutOfView = 100;

// Rendered depth without a hit is written as this (finite) value, as
// Unreal's sky in TartanAir (data_type.md: "e.g. 10000").
constexpr float kSkyDepth = 10000.0f;

// One pose line: position and scalar-last orientation of the camera in the
// world frame (c2w) with NED camera axes, printed as numpy.savetxt does.
std::string PoseLine(const Rigid3d& cam_from_world) {
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  // X_opencv = S X_ned, so world_from_ned = world_from_opencv * S.
  const Matrix3d rotation =
      world_from_cam.rotation * OpenCVFromCameraAxes(CameraAxes::kNED);
  const Eigen::Quaterniond q(rotation);
  const double values[7] = {world_from_cam.translation.x(),
                            world_from_cam.translation.y(),
                            world_from_cam.translation.z(),
                            q.x(),
                            q.y(),
                            q.z(),
                            q.w()};
  std::string line;
  char buffer[64];
  for (int i = 0; i < 7; ++i) {
    std::snprintf(buffer, sizeof(buffer), "%.18e", values[i]);
    if (i > 0) line += ' ';
    line += buffer;
  }
  return line + "\n";
}

void WriteText(const fs::path& path, const std::string& text) {
  WriteFileBytes(path, AsBytes(text));
}

void WriteDepth(const fs::path& path, const cv::Mat& rendered_depth) {
  cv::Mat depth = rendered_depth.clone();
  for (int y = 0; y < depth.rows; ++y) {
    float* z = depth.ptr<float>(y);
    for (int x = 0; x < depth.cols; ++x) {
      if (!std::isfinite(z[x])) z[x] = kSkyDepth;
    }
  }
  WriteNpy(path, ArrayFromMat(depth));
}

std::string Frame(int f) {
  char buffer[16];
  std::snprintf(buffer, sizeof(buffer), "%06d", f);
  return buffer;
}

}  // namespace

SynthTrajectoryOptions TartanAirSynthMotion() {
  SynthTrajectoryOptions motion;
  motion.step = 0.25;
  motion.turn_degrees = 2.0;
  return motion;
}

namespace {

// Dense geometric flow wherever the surface point lies in front of camera 1
// (TartanAir computes it from depth and pose everywhere), and the mask codes
// of the authors' generator for what it marks.
void WriteFlowPair(const Scene& scene,
                   const RayCastCamera& view0,
                   const RayCastCamera& view1,
                   const fs::path& flow_dir,
                   const std::string& base) {
  const CorrespondenceResult gt = Correspondence(scene, view0, view1);
  cv::Mat flow;
  gt.flow.convertTo(flow, CV_32FC2);
  cv::Mat mask(flow.size(), CV_8UC1);
  for (int y = 0; y < mask.rows; ++y) {
    const uint8_t* status = gt.status.ptr<uint8_t>(y);
    uint8_t* code = mask.ptr<uint8_t>(y);
    for (int x = 0; x < mask.cols; ++x) {
      switch (static_cast<CorrespondenceStatus>(status[x])) {
        case CorrespondenceStatus::kValid:
          code[x] = kMaskValid;
          break;
        case CorrespondenceStatus::kOccluded:
          code[x] = kMaskCrossOcclusion;
          break;
        default:  // out of view, behind camera 1, no surface
          code[x] = kMaskOutOfView;
          break;
      }
    }
  }
  WriteNpy(flow_dir / (base + "_flow.npy"), ArrayFromMat(flow));
  WriteNpy(flow_dir / (base + "_mask.npy"), ArrayFromMat(mask));
}

}  // namespace

void SynthTartanAir(const SynthOptions& options) {
  // Flow pairs need two frames; Reader::Synth checks the rest.
  if (options.frames < 2) {
    throw std::invalid_argument("synth tartanair needs at least 2 frames");
  }
  const Scene scene = MakeSynthScene(options.seed);
  const PinholeCamera camera =
      PinholeCamera::SquarePixels(kWidth, kHeight, kFocal, kCx, kCy);
  SynthFrames frames_written = SynthSequenceFrames(options);
  for (int s = 0; s < options.sequences; ++s) {
    // Even sequences go to Easy/, odd ones to Hard/, so both splits exist.
    const fs::path dir = options.out / "raycastdemo" /
                         (s % 2 == 0 ? "Easy" : "Hard") /
                         ("P" + Frame(s / 2).substr(3));
    for (const char* sub :
         {"image_left", "image_right", "depth_left", "depth_right", "flow"}) {
      fs::create_directories(dir / sub);
    }
    // Steps of 0.25 m and 2 degrees: flows of tens of pixels as in
    // TartanAir, and frames far enough apart that posed pairs have
    // covisibility inside the default range [0.4, 0.95].
    const std::vector<Rigid3d> poses = SynthTrajectory(
        options.seed, s, options.frames, TartanAirSynthMotion());
    std::string pose_left, pose_right;
    std::vector<RayCastCamera> lefts;
    for (int f = 0; f < options.frames; ++f) {
      const StereoRig rig = SynthStereoRig(camera, poses[f], kBaseline);
      const RayCastCamera left = rig.Left();
      const RayCastCamera right = rig.Right();
      const RenderResult left_render = Render(scene, left);
      const RenderResult right_render = Render(scene, right);
      const std::string name = Frame(f);
      WriteFileBytes(dir / "image_left" / (name + "_left.png"),
                     EncodePng(left_render.image));
      WriteFileBytes(dir / "image_right" / (name + "_right.png"),
                     EncodePng(right_render.image));
      WriteDepth(dir / "depth_left" / (name + "_left_depth.npy"),
                 left_render.depth);
      WriteDepth(dir / "depth_right" / (name + "_right_depth.npy"),
                 right_render.depth);
      pose_left += PoseLine(left.cam_from_world());
      pose_right += PoseLine(right.cam_from_world());
      lefts.push_back(left);
      frames_written.Written();
    }
    WriteText(dir / "pose_left.txt", pose_left);
    WriteText(dir / "pose_right.txt", pose_right);
    // Flow i -> i + 1 of the left camera.
    for (int f = 0; f + 1 < options.frames; ++f) {
      WriteFlowPair(scene,
                    lefts[f],
                    lefts[f + 1],
                    dir / "flow",
                    Frame(f) + "_" + Frame(f + 1));
    }
  }
}

}  // namespace panconvert
