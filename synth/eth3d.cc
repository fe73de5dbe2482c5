#include "synth/eth3d.h"

#include "formats/camera_text.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <opencv2/imgproc.hpp>

#include <filesystem>
#include <fstream>
#include <string>
#include <system_error>

namespace panconvert {

namespace fs = std::filesystem;

void SynthEth3d(const SynthOptions& options) {
  // A low-res two-view sized rig (the real scenes vary around 940x490 with
  // f ~ 540 px and a baseline ~ 6 cm; the reader relies on none of it).
  StereoRig rig;
  rig.camera.width = 752;
  rig.camera.height = 480;
  rig.camera.fx = rig.camera.fy = 540.0;
  rig.camera.cx = 375.5;
  rig.camera.cy = 239.5;
  rig.baseline = 0.06;
  const Scene scene = MakeSynthScene(options.seed);
  const int scenes = options.sequences * options.frames;
  SynthFrames frames_written(options, static_cast<uint64_t>(scenes));
  for (int i = 0; i < scenes; ++i) {
    const std::string name = "synth_" + std::to_string(i);
    const fs::path dir = options.out / "two_view_training" / name;
    const fs::path gt = options.out / "two_view_training_gt" / name;
    for (const fs::path& folder : {dir, gt}) {
      std::error_code error;
      fs::create_directories(folder, error);
      if (error) {
        throw FileError(folder, "cannot create folder: " + error.message());
      }
    }
    rig.left_from_world = SynthTrajectory(options.seed, i, 1)[0];
    // ETH3D's two-view images are greyscale.
    cv::Mat grey0, grey1;
    cv::cvtColor(Render(scene, rig.Left()).image, grey0, cv::COLOR_BGR2GRAY);
    cv::cvtColor(Render(scene, rig.Right()).image, grey1, cv::COLOR_BGR2GRAY);
    WritePng(dir / "im0.png", grey0);
    WritePng(dir / "im1.png", grey1);
    const StereoResult stereo =
        StereoDisparity(scene, rig, StereoReference::kLeft);
    WriteMiddleburyStyleGroundTruth(stereo,
                                    StereoReference::kLeft,
                                    gt / "disp0GT.pfm",
                                    gt / "mask0nocc.png");
    WriteSynthMiddleburyCalib(dir / "calib.txt", rig, 64);
    frames_written.Written();
  }
}

}  // namespace panconvert
