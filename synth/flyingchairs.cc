#include "synth/flyingchairs.h"

#include "formats/file_error.h"
#include "formats/flo.h"
#include "formats/image.h"
#include "synth/dense_flow.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <cstdio>
#include <filesystem>
#include <string>
#include <system_error>
#include <vector>

namespace panconvert {

namespace fs = std::filesystem;

// Independent pairs (each its own short camera move, larger than the
// trajectory default, as chairs move several pixels), PPM images, dense
// float32 .flo and the authors' split-file format.
void SynthFlyingChairs(const SynthOptions& options) {
  // Native size (FlowNet paper; the real pairs in ../shared/realdata agree).
  constexpr int kWidth = 512;
  constexpr int kHeight = 384;
  const fs::path data = options.out / "data";
  std::error_code error;
  fs::create_directories(data, error);
  if (error) throw FileError(data, "cannot create folder: " + error.message());

  const Scene scene = MakeSynthScene(options.seed);
  // FlyingChairs ships no intrinsics; any pinhole of the native size works.
  PinholeCamera pinhole;
  pinhole.width = kWidth;
  pinhole.height = kHeight;
  pinhole.fx = pinhole.fy = 480.0;
  pinhole.cx = (kWidth - 1) / 2.0;
  pinhole.cy = (kHeight - 1) / 2.0;
  SynthTrajectoryOptions motion;
  motion.step = 0.12;
  motion.turn_degrees = 1.5;

  const int pairs = options.sequences * options.frames;
  std::string split_text;
  SynthFrames frames_written(options, static_cast<uint64_t>(pairs));
  for (int i = 0; i < pairs; ++i) {
    const std::vector<Rigid3d> poses =
        SynthTrajectory(options.seed, i, 2, motion);
    const RayCastCamera camera0(pinhole, poses[0]);
    const RayCastCamera camera1(pinhole, poses[1]);
    char number[16];
    std::snprintf(number, sizeof(number), "%05d", i + 1);
    const fs::path base = data / number;
    WriteFileBytes(base.string() + "_img1.ppm",
                   EncodePnm(Render(scene, camera0).image));
    WriteFileBytes(base.string() + "_img2.ppm",
                   EncodePnm(Render(scene, camera1).image));
    WriteFlo(base.string() + "_flow.flo",
             DenseRenderedFlow(Correspondence(scene, camera0, camera1)));
    // Every third pair is validation, as a small stand-in for the 640 / 22872
    // of the authors' file.
    split_text += (i % 3 == 2) ? "2\n" : "1\n";
    frames_written.Written();
  }
  WriteFileBytes(options.out / "FlyingChairs_train_val.txt",
                 AsBytes(split_text));
}

}  // namespace panconvert
