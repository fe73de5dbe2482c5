#include "synth/autoflow.h"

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

void SynthAutoFlow(const SynthOptions& options) {
  // AutoFlow's image size as released is 576 x 448 [UNCONFIRMED]; the
  // reader takes the size from the files.
  constexpr int kWidth = 576;
  constexpr int kHeight = 448;
  const Scene scene = MakeSynthScene(options.seed);
  PinholeCamera pinhole;
  pinhole.width = kWidth;
  pinhole.height = kHeight;
  pinhole.fx = pinhole.fy = 500.0;
  pinhole.cx = (kWidth - 1) / 2.0;
  pinhole.cy = (kHeight - 1) / 2.0;
  SynthTrajectoryOptions motion;
  motion.step = 0.12;
  motion.turn_degrees = 1.5;
  const int pairs = options.sequences * options.frames;
  std::string val_text;
  SynthFrames frames_written(options, static_cast<uint64_t>(pairs));
  for (int i = 0; i < pairs; ++i) {
    const std::vector<Rigid3d> poses =
        SynthTrajectory(options.seed, i, 2, motion);
    const RayCastCamera camera0(pinhole, poses[0]);
    const RayCastCamera camera1(pinhole, poses[1]);
    char part[32], name[48];
    std::snprintf(part, sizeof(part), "static_40k_png_%d_of_4", i % 2 + 1);
    std::snprintf(name, sizeof(name), "table_%d_batch_%d", i / 4, i + 1);
    const fs::path dir = options.out / part / name;
    std::error_code error;
    fs::create_directories(dir, error);
    if (error) throw FileError(dir, "cannot create folder: " + error.message());
    WriteFileBytes(dir / "im0.png", EncodePng(Render(scene, camera0).image));
    WriteFileBytes(dir / "im1.png", EncodePng(Render(scene, camera1).image));
    // AutoFlow's flow is dense (rendered layers).
    WriteFlo(dir / "forward.flo",
             DenseRenderedFlow(Correspondence(scene, camera0, camera1)));
    if (i % 3 == 2) val_text += std::string(name) + "\n";
    frames_written.Written();
  }
  if (val_text.empty()) val_text = "table_0_batch_0\n";  // a name not shipped
  WriteFileBytes(options.out / "AutoFlow_val.txt", AsBytes(val_text));
}

}  // namespace panconvert
