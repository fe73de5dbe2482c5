#include "synth/booster.h"

#include "formats/array.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/npy.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <opencv2/core/persistence.hpp>

#include <algorithm>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <system_error>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

void CreateFolder(const fs::path& dir) {
  std::error_code error;
  fs::create_directories(dir, error);
  if (error) throw FileError(dir, "cannot create folder: " + error.message());
}

// float32 disparity of one view where the ray hits (occluded and out of view
// included), 0 = no ground truth elsewhere (d <= 0 included).
cv::Mat BoosterDisparity(const StereoResult& stereo,
                         StereoReference reference) {
  cv::Mat disparity = HitDisparity(stereo, reference);
  disparity.setTo(0.0f, disparity <= 0.0f);
  return disparity;
}

}  // namespace

void SynthBooster(const SynthOptions& options) {
  if (options.frames > 100) {
    throw std::invalid_argument(
        "synth booster needs sequences >= 1 and 1..100 frames (scenes x "
        "illuminations: frames - 1 scenes of 2 illuminations, at least 1)");
  }
  // Scenes = sequences * max(1, frames - 1), each with two illuminations (the
  // real scenes have several lighting conditions of one static view).
  const int scenes = options.sequences * std::max(1, options.frames - 1);
  StereoRig rig;
  rig.camera.width = 64;
  rig.camera.height = 48;
  rig.camera.fx = rig.camera.fy = 60.0;
  rig.camera.cx = 31.5;
  rig.camera.cy = 23.5;
  rig.baseline = 0.08;
  const Scene scene = MakeSynthScene(options.seed);
  SynthFrames frames_written(options, static_cast<uint64_t>(scenes));
  for (int i = 0; i < scenes; ++i) {
    const fs::path dir =
        options.out / "train" / "balanced" / ("Synth" + std::to_string(i));
    CreateFolder(dir / "camera_00");
    CreateFolder(dir / "camera_02");
    rig.left_from_world = SynthTrajectory(options.seed, i, 1)[0];
    const cv::Mat left = Render(scene, rig.Left()).image;
    const cv::Mat right = Render(scene, rig.Right()).image;
    for (int k = 0; k < 2; ++k) {
      // Illumination k: the same view under a dimmer light.
      const double gain = k == 0 ? 1.0 : 0.6;
      cv::Mat l, r;
      left.convertTo(l, -1, gain);
      right.convertTo(r, -1, gain);
      const std::string name = "im" + std::to_string(k) + ".png";
      WritePng(dir / "camera_00" / name, l);
      WritePng(dir / "camera_02" / name, r);
    }
    const StereoResult left_gt =
        StereoDisparity(scene, rig, StereoReference::kLeft);
    const StereoResult right_gt =
        StereoDisparity(scene, rig, StereoReference::kRight);
    WriteNpy(dir / "disp_00.npy",
             ArrayFromMat(BoosterDisparity(left_gt, StereoReference::kLeft)));
    WriteNpy(dir / "disp_02.npy",
             ArrayFromMat(BoosterDisparity(right_gt, StereoReference::kRight)));
    // mask_00.png: 255 where the left pixel is visible in the right view, 0
    // where occluded (the authors' loaders read 0 as occluded).
    WritePng(dir / "mask_00.png", left_gt.valid);
    cv::FileStorage storage(
        (dir / "calib_00-02.xml").string(),
        cv::FileStorage::WRITE | cv::FileStorage::FORMAT_XML);
    cv::Mat proj_left = cv::Mat::zeros(3, 4, CV_64F);
    proj_left.at<double>(0, 0) = rig.camera.fx;
    proj_left.at<double>(1, 1) = rig.camera.fy;
    proj_left.at<double>(0, 2) = rig.camera.cx;
    proj_left.at<double>(1, 2) = rig.camera.cy;
    proj_left.at<double>(2, 2) = 1.0;
    cv::Mat proj_right = proj_left.clone();
    // cv::stereoRectify's P2: [K | (-f B, 0, 0)], B in the calibration unit.
    proj_right.at<double>(0, 3) = -rig.camera.fx * rig.baseline * 1000.0;
    storage << "proj_matL" << proj_left;
    storage << "proj_matR" << proj_right;
    storage << "baselineLR" << rig.baseline * 1000.0;
    storage.release();
    frames_written.Written();
  }
}

}  // namespace panconvert
