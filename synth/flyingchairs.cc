#include "synth/flyingchairs.h"

#include "formats/file_error.h"
#include "formats/flo.h"
#include "formats/image.h"
#include "synth/dense_flow.h"
#include "synth/synth_scene.h"

#include <cstdio>
#include <filesystem>
#include <string>
#include <system_error>

namespace panconvert {

namespace fs = std::filesystem;

// Independent pairs (RenderFlowPair), PPM images, dense float32 .flo and
// the authors' split-file format.
void SynthFlyingChairs(const SynthOptions& options) {
  // Native size (FlowNet paper; the real pairs in ../shared/realdata agree).
  constexpr int kWidth = 512;
  constexpr int kHeight = 384;
  const fs::path data = options.out / "data";
  std::error_code error;
  fs::create_directories(data, error);
  if (error) throw FileError(data, "cannot create folder: " + error.message());

  std::string split_text;
  // FlyingChairs ships no intrinsics; any pinhole of the native size works.
  auto write = [&](int i, const RenderedFlowPair& pair) {
    char number[16];
    std::snprintf(number, sizeof(number), "%05d", i + 1);
    const std::string base = (data / number).string();
    WriteFileBytes(base + "_img1.ppm", EncodePnm(pair.image0));
    WriteFileBytes(base + "_img2.ppm", EncodePnm(pair.image1));
    WriteFlo(base + "_flow.flo", pair.flow);
    // Every third pair is validation, as a small stand-in for the 640 / 22872
    // of the authors' file.
    split_text += (i % 3 == 2) ? "2\n" : "1\n";
  };
  RenderFlowPairs(options, kWidth, kHeight, 480.0, write);
  WriteFileBytes(options.out / "FlyingChairs_train_val.txt",
                 AsBytes(split_text));
}

}  // namespace panconvert
