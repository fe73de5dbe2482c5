#include "synth/middlebury2014.h"

#include "formats/camera_text.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <filesystem>
#include <fstream>
#include <string>
#include <system_error>

namespace panconvert {

namespace fs = std::filesystem;

void SynthMiddlebury2014(const SynthOptions& options) {
  // Motorcycle at quarter resolution (calib.txt of trainingQ/Motorcycle),
  // both views with one K (doffs = 0: the ray caster's rig shares K).
  StereoRig rig;
  rig.camera.width = 741;
  rig.camera.height = 497;
  rig.camera.fx = rig.camera.fy = 999.421;
  rig.camera.cx = 294.182;
  rig.camera.cy = 252.932;
  rig.baseline = 0.193001;
  const Scene scene = MakeSynthScene(options.seed);
  const int scenes = options.sequences * options.frames;
  SynthFrames frames_written(options, static_cast<uint64_t>(scenes));
  for (int i = 0; i < scenes; ++i) {
    const fs::path dir =
        options.out / "trainingQ" / ("Synth" + std::to_string(i) + "");
    std::error_code error;
    fs::create_directories(dir, error);
    if (error) throw FileError(dir, "cannot create folder: " + error.message());
    rig.left_from_world = SynthTrajectory(options.seed, i, 1)[0];
    WritePng(dir / "im0.png", Render(scene, rig.Left()).image);
    WritePng(dir / "im1.png", Render(scene, rig.Right()).image);
    WriteMiddleburyStyleGroundTruth(
        StereoDisparity(scene, rig, StereoReference::kLeft),
        StereoReference::kLeft,
        dir / "disp0GT.pfm",
        dir / "mask0nocc.png");
    WriteMiddleburyStyleGroundTruth(
        StereoDisparity(scene, rig, StereoReference::kRight),
        StereoReference::kRight,
        dir / "disp1GT.pfm",
        dir / "mask1nocc.png");
    WriteSynthMiddleburyCalib(dir / "calib.txt", rig, 128);
    frames_written.Written();
  }
}

}  // namespace panconvert
