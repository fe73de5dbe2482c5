#include "synth/spring.h"

#include "formats/array.h"
#include "formats/camera_text.h"
#include "formats/file_error.h"
#include "formats/hdf5_dataset.h"
#include "formats/image.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

// cv-stuttgart/springwebsite faq.html: "The baseline distance between the
// cameras is 0.065m" (orthoparallel rig).
constexpr double kBaseline = 0.065;

// Spring's four-digit frame and scene numbers, from 0001.
std::string Frame4(int frame) {
  char text[16];
  std::snprintf(text, sizeof(text), "%04d", frame);
  return text;
}

void CreateFolder(const fs::path& dir) {
  std::error_code error;
  fs::create_directories(dir, error);
  if (error) throw FileError(dir, "cannot create folder: " + error.message());
}

// The synth rig at image resolution (a small stand-in for Spring's 1920x1080;
// the reader takes the intrinsics from intrinsics.txt).
PinholeCamera SynthImageCamera() {
  return PinholeCamera::SquarePixels(160, 120, 150.0, 79.5, 59.5);
}

// The same camera sampled at twice the resolution: image position u
// (integer-centre) is GT position 2u + 0.5.
PinholeCamera GroundTruthCamera(const PinholeCamera& image) {
  PinholeCamera camera = image;
  camera.width = 2 * image.width;
  camera.height = 2 * image.height;
  camera.fx = 2.0 * image.fx;
  camera.fy = 2.0 * image.fy;
  camera.cx = 2.0 * image.cx + 0.5;
  camera.cy = 2.0 * image.cy + 0.5;
  return camera;
}

// Spring's flow GT is dense: every pixel whose point lies in front of the
// target camera has its flow (occluded and out-of-view included). Sky (no
// hit) is at infinite distance: its flow is the rotation's, from the ray
// direction. Returns the 2x flow in IMAGE pixel units (GT pixels / 2), NaN
// where the point is behind the target camera.
cv::Mat DenseFlowGroundTruth(const Scene& scene,
                             const RayCastCamera& camera0,
                             const RayCastCamera& camera1,
                             const PinholeCamera& k1) {
  const CorrespondenceResult result = Correspondence(scene, camera0, camera1);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  cv::Mat flow(result.flow.size(), CV_32FC2, cv::Scalar(nan, nan));
  for (int y = 0; y < flow.rows; ++y) {
    for (int x = 0; x < flow.cols; ++x) {
      const auto status =
          static_cast<CorrespondenceStatus>(result.status.at<uint8_t>(y, x));
      cv::Vec2d f;
      if (status == CorrespondenceStatus::kValid ||
          status == CorrespondenceStatus::kOutOfView ||
          status == CorrespondenceStatus::kOccluded) {
        f = result.flow.at<cv::Vec2d>(y, x);
      } else if (status == CorrespondenceStatus::kNoDepth) {
        const Vector3d d =
            camera1.cam_from_world().rotation * camera0.Ray(x, y).world;
        if (!(d.z() > 0.0)) continue;
        f = cv::Vec2d(k1.fx * d.x() / d.z() + k1.cx - x,
                      k1.fy * d.y() / d.z() + k1.cy - y);
      } else {
        continue;
      }
      flow.at<cv::Vec2f>(y, x) = cv::Vec2f(static_cast<float>(f[0] / 2.0),
                                           static_cast<float>(f[1] / 2.0));
    }
  }
  return flow;
}

// disp1 of one view at 2x: d in image pixels wherever the ray hits (occluded
// and out-of-view included), 0 for sky (infinite depth), as Spring stores.
cv::Mat DisparityGroundTruth(const Scene& scene,
                             const StereoRig& rig,
                             StereoReference reference) {
  // GT pixels are half image pixels.
  return HitDisparity(StereoDisparity(scene, rig, reference), reference, 0.5);
}

// The FW and BW flow of frame f (0-based) of both cameras, as far as the
// sequence has the frame after / before.
void WriteFlowGroundTruth(const Scene& scene,
                          const std::vector<StereoRig>& gt_rigs,
                          const fs::path& dir,
                          int f) {
  const std::string frame = Frame4(f + 1);
  const int frames = static_cast<int>(gt_rigs.size());
  for (int side = 0; side < 2; ++side) {
    const std::string cam = side == 0 ? "left" : "right";
    auto view = [&](int g) {
      return side == 0 ? gt_rigs[g].Left() : gt_rigs[g].Right();
    };
    const PinholeCamera& k = gt_rigs[f].camera;
    // The authors write gzip level 5 (flow_IO.py writeFlo5File).
    if (f + 1 < frames) {
      const std::string name = "flow_FW_" + cam;
      WriteHdf5Dataset(
          dir / name / (name + "_" + frame + ".flo5"),
          "flow",
          ArrayFromMat(DenseFlowGroundTruth(scene, view(f), view(f + 1), k)),
          5);
    }
    if (f > 0) {
      const std::string name = "flow_BW_" + cam;
      WriteHdf5Dataset(
          dir / name / (name + "_" + frame + ".flo5"),
          "flow",
          ArrayFromMat(DenseFlowGroundTruth(scene, view(f), view(f - 1), k)),
          5);
    }
  }
}

// Frame f (0-based) of one sequence: both images and both disparities.
void WriteFrame(const Scene& scene,
                const StereoRig& image,
                const StereoRig& gt,
                const fs::path& dir,
                int f) {
  const std::string frame = Frame4(f + 1);
  WritePng(dir / "frame_left" / ("frame_left_" + frame + ".png"),
           Render(scene, image.Left()).image);
  WritePng(dir / "frame_right" / ("frame_right_" + frame + ".png"),
           Render(scene, image.Right()).image);
  WriteHdf5Dataset(
      dir / "disp1_left" / ("disp1_left_" + frame + ".dsp5"),
      "disparity",
      ArrayFromMat(DisparityGroundTruth(scene, gt, StereoReference::kLeft)),
      5);
  WriteHdf5Dataset(
      dir / "disp1_right" / ("disp1_right_" + frame + ".dsp5"),
      "disparity",
      ArrayFromMat(DisparityGroundTruth(scene, gt, StereoReference::kRight)),
      5);
}

}  // namespace

void SynthSpring(const SynthOptions& options) {
  if (options.frames < 2 || options.frames > 9999 || options.sequences > 9999) {
    throw std::invalid_argument(
        "synth spring needs 1..9999 sequences and 2..9999 frames");
  }
  const Scene scene = MakeSynthScene(options.seed);
  const PinholeCamera image_camera = SynthImageCamera();
  StereoRig image_rig, gt_rig;
  image_rig.camera = image_camera;
  image_rig.baseline = kBaseline;
  gt_rig.camera = GroundTruthCamera(image_camera);
  gt_rig.baseline = kBaseline;
  SynthFrames frames_written = SynthSequenceFrames(options);
  for (int s = 0; s < options.sequences; ++s) {
    const fs::path dir = options.out / "train" / Frame4(s + 1);
    const std::vector<Rigid3d> poses =
        SynthTrajectory(options.seed, s, options.frames);
    for (const std::string cam : {"left", "right"}) {
      for (const std::string& folder : {"frame_" + cam,
                                        "flow_FW_" + cam,
                                        "flow_BW_" + cam,
                                        "disp1_" + cam}) {
        CreateFolder(dir / folder);
      }
    }
    CreateFolder(dir / "cam_data");
    std::vector<StereoRig> gt_rigs(options.frames, gt_rig);
    for (int f = 0; f < options.frames; ++f) {
      gt_rigs[f].left_from_world = poses[f];
    }
    for (int f = 0; f < options.frames; ++f) {
      StereoRig image = image_rig;
      image.left_from_world = poses[f];
      WriteFrame(scene, image, gt_rigs[f], dir, f);
      WriteFlowGroundTruth(scene, gt_rigs, dir, f);
      frames_written.Written();
    }
    const std::vector<SpringIntrinsics> rows(
        options.frames,
        {image_camera.fx, image_camera.fy, image_camera.cx, image_camera.cy});
    const fs::path intrinsics = dir / "cam_data" / "intrinsics.txt";
    std::ofstream out(intrinsics);
    WriteSpringIntrinsics(out, rows);
    if (!out) throw FileError(intrinsics, "cannot write");
  }
}

}  // namespace panconvert
