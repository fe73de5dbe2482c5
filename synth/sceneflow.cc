#include "synth/sceneflow.h"

#include "formats/camera_text.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/pfm.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <opencv2/imgproc.hpp>

#include <cstdio>
#include <filesystem>
#include <limits>
#include <sstream>
#include <string>
#include <system_error>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

// The SceneFlow renders: 960x540, fx = fy = 1050 px, principal point
// (479.5, 269.5), stereo baseline 1 scene unit (docs/datasets/
// flyingthings3d.md). Stated here apart from the reader: the generator is
// its oracle.
constexpr double kFocalPx = 1050.0;
constexpr double kCx = 479.5;
constexpr double kCy = 269.5;
constexpr double kBaseline = 1.0;
constexpr int kWidth = 960;
constexpr int kHeight = 540;

struct SynthLayout {
  // FlyingThings3D nests scenes as TRAIN/A/NNNN, Monkaa as <scene>.
  bool split_letter_sequence;
  // FlyingThings3D ships frames 0006-0015, Monkaa starts at 0000.
  int first_frame;
};

// The demo scene spans ~4 units; at fx = 1050 and baseline 1 its disparities
// from the demo view would be 250-500 px (most of the left image would see
// beyond the right one). Moving the cameras back 3x gives 60-130 px, the
// range of real FlyingThings3D frames (the real sample A-0032-0006: 1.2-130).
constexpr double kSynthDistanceScale = 3.0;
// Per-frame camera motion, larger than the demo default so that flows at
// the larger distance are tens of pixels and consecutive frames overlap by
// less than the pair selection's upper covisibility bound (0.95: a step of
// 0.3 gave 0.967), so posed pairs exist between neighbouring frames.
constexpr double kSynthStep = 1.3;
constexpr double kSynthTurnDegrees = 2.0;

std::string FrameName(int frame) {
  char text[16];
  std::snprintf(text, sizeof(text), "%04d", frame);
  return text;
}

void CreateDirectories(const fs::path& dir) {
  std::error_code error;
  fs::create_directories(dir, error);
  if (error) throw FileError(dir, "cannot create folder: " + error.message());
}

// Float32 map of the geometric flow (or disparity via `sign` * u) wherever
// the point projects in front of the other camera; NaN where it does not
// (no hit, behind): the dense convention of the real data, whose NaNs mark
// undefined values (MaskFlownet#39).
cv::Mat GeometricFlow(const CorrespondenceResult& c) {
  cv::Mat flow(c.flow.size(), CV_32FC2);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int y = 0; y < flow.rows; ++y) {
    const cv::Vec2d* src = c.flow.ptr<cv::Vec2d>(y);
    const uint8_t* status = c.status.ptr<uint8_t>(y);
    cv::Vec2f* dst = flow.ptr<cv::Vec2f>(y);
    for (int x = 0; x < flow.cols; ++x) {
      const auto s = static_cast<CorrespondenceStatus>(status[x]);
      const bool defined = s == CorrespondenceStatus::kValid ||
                           s == CorrespondenceStatus::kOutOfView ||
                           s == CorrespondenceStatus::kOccluded;
      dst[x] = defined ? cv::Vec2f(static_cast<float>(src[x][0]),
                                   static_cast<float>(src[x][1]))
                       : cv::Vec2f(nan, nan);
    }
  }
  return flow;
}

cv::Mat GeometricDisparity(const StereoResult& stereo, StereoReference ref) {
  const cv::Mat flow = GeometricFlow(stereo.correspondence);
  cv::Mat disparity(flow.size(), CV_32FC1);
  for (int y = 0; y < flow.rows; ++y) {
    const cv::Vec2f* src = flow.ptr<cv::Vec2f>(y);
    float* dst = disparity.ptr<float>(y);
    for (int x = 0; x < flow.cols; ++x) {
      dst[x] = ref == StereoReference::kLeft ? -src[x][0] : src[x][0];
    }
  }
  return disparity;
}

void CreateSceneFolders(const fs::path& out, const std::string& scene_dir) {
  for (const std::string camera_name : {"left", "right"}) {
    for (const std::string pass : {"cleanpass", "finalpass"}) {
      CreateDirectories(out / ("frames_" + pass) / scene_dir / camera_name);
    }
    CreateDirectories(out / "disparity" / scene_dir / camera_name);
    for (const std::string direction : {"into_future", "into_past"}) {
      CreateDirectories(out / "optical_flow" / scene_dir / direction /
                        camera_name);
    }
  }
}

// camera_data.txt: c2w with Blender camera axes for each shipped frame
// (X_opencv = S X_blender, so world_from_blender = world_from_opencv S).
void WriteCameraData(const fs::path& camera_dir,
                     int first_frame,
                     const std::vector<StereoRig>& rigs) {
  const Matrix3d opencv_from_blender =
      OpenCVFromCameraAxes(CameraAxes::kOpenGL);
  auto blender_c2w = [&](const RayCastCamera& view) {
    const Rigid3d world_from_cam = view.cam_from_world().Inverse();
    Matrix4d m = Matrix4d::Identity();
    m.topLeftCorner<3, 3>() = world_from_cam.rotation * opencv_from_blender;
    m.topRightCorner<3, 1>() = world_from_cam.translation;
    return m;
  };
  std::vector<SceneFlowCameraFrame> camera_frames;
  for (size_t i = 0; i < rigs.size(); ++i) {
    SceneFlowCameraFrame f;
    f.frame = first_frame + static_cast<int>(i);
    f.left = blender_c2w(rigs[i].Left());
    f.right = blender_c2w(rigs[i].Right());
    camera_frames.push_back(f);
  }
  CreateDirectories(camera_dir);
  std::ostringstream text;
  WriteSceneFlowCameraData(text, camera_frames);
  const std::string bytes = text.str();
  WriteFileBytes(camera_dir / "camera_data.txt", AsBytes(bytes));
}

// One view of one frame: both passes, its disparity and its flows into the
// previous and next rigs' views.
void WriteView(const Scene& scene,
               const fs::path& out,
               const std::string& scene_dir,
               const std::string& frame,
               bool left,
               const StereoRig& previous,
               const StereoRig& rig,
               const StereoRig& next) {
  const std::string camera_name = left ? "left" : "right";
  const RayCastCamera view = left ? rig.Left() : rig.Right();
  const cv::Mat image = Render(scene, view).image;
  WritePng(
      out / "frames_cleanpass" / scene_dir / camera_name / (frame + ".png"),
      image);
  // The final pass adds blur and other effects to the same render; a light
  // blur stands in for them.
  cv::Mat final_image;
  cv::GaussianBlur(image, final_image, cv::Size(3, 3), 0.8);
  WritePng(
      out / "frames_finalpass" / scene_dir / camera_name / (frame + ".png"),
      final_image);

  const StereoReference reference =
      left ? StereoReference::kLeft : StereoReference::kRight;
  const StereoResult stereo = StereoDisparity(scene, rig, reference);
  WritePfm(out / "disparity" / scene_dir / camera_name / (frame + ".pfm"),
           GeometricDisparity(stereo, reference));

  for (const bool future : {true, false}) {
    const StereoRig& target_rig = future ? next : previous;
    const RayCastCamera target = left ? target_rig.Left() : target_rig.Right();
    const std::string name = std::string(future ? "OpticalFlowIntoFuture_"
                                                : "OpticalFlowIntoPast_") +
                             frame + "_" + (left ? "L" : "R") + ".pfm";
    WritePfm(out / "optical_flow" / scene_dir /
                 (future ? "into_future" : "into_past") / camera_name / name,
             GeometricFlow(Correspondence(scene, view, target)));
  }
}

void SynthSceneFlow(const SynthLayout& layout, const SynthOptions& options) {
  const Scene scene = MakeSynthScene(options.seed);
  const PinholeCamera camera =
      PinholeCamera::SquarePixels(kWidth, kHeight, kFocalPx, kCx, kCy);
  SynthTrajectoryOptions trajectory;
  trajectory.distance_scale = kSynthDistanceScale;
  trajectory.step = kSynthStep;
  trajectory.turn_degrees = kSynthTurnDegrees;
  const fs::path& out = options.out;
  SynthFrames frames_written = SynthSequenceFrames(options);
  for (int s = 0; s < options.sequences; ++s) {
    const std::string scene_dir =
        layout.split_letter_sequence
            ? "TRAIN/A/" + FrameName(s)
            : "synth_scene_" + std::to_string(s) + "_x2";
    // One pose before the first shipped frame and one after the last: the
    // real data ships the edge flows into the unshipped frames 0005 / 0016.
    const std::vector<Rigid3d> poses =
        SynthTrajectory(options.seed, s, options.frames + 2, trajectory);
    std::vector<StereoRig> rigs;  // rigs[i + 1] = frame i's
    for (const Rigid3d& pose : poses) {
      rigs.push_back(StereoRig{camera, pose, kBaseline});
    }
    CreateSceneFolders(out, scene_dir);
    WriteCameraData(out / "camera_data" / scene_dir,
                    layout.first_frame,
                    {rigs.begin() + 1, rigs.end() - 1});
    for (int i = 0; i < options.frames; ++i) {
      const std::string frame = FrameName(layout.first_frame + i);
      for (const bool left : {true, false}) {
        WriteView(scene,
                  out,
                  scene_dir,
                  frame,
                  left,
                  rigs[i],
                  rigs[i + 1],
                  rigs[i + 2]);
      }
      frames_written.Written();
    }
  }
}

}  // namespace

void SynthFlyingThings3D(const SynthOptions& options) {
  SynthSceneFlow({.split_letter_sequence = true, .first_frame = 6}, options);
}

void SynthMonkaa(const SynthOptions& options) {
  SynthSceneFlow({.split_letter_sequence = false, .first_frame = 0}, options);
}

}  // namespace panconvert
