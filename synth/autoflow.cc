#include "synth/autoflow.h"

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

void SynthAutoFlow(const SynthOptions& options) {
  // AutoFlow's image size as released is 576 x 448 [UNCONFIRMED]; the
  // reader takes the size from the files.
  constexpr int kWidth = 576;
  constexpr int kHeight = 448;
  std::string val_text;
  // AutoFlow's flow is dense (rendered layers).
  auto write = [&](int i, const RenderedFlowPair& pair) {
    char part[32], name[48];
    std::snprintf(part, sizeof(part), "static_40k_png_%d_of_4", i % 2 + 1);
    std::snprintf(name, sizeof(name), "table_%d_batch_%d", i / 4, i + 1);
    const fs::path dir = options.out / part / name;
    std::error_code error;
    fs::create_directories(dir, error);
    if (error) {
      throw FileError(dir, "cannot create folder: " + error.message());
    }
    WriteFileBytes(dir / "im0.png", EncodePng(pair.image0));
    WriteFileBytes(dir / "im1.png", EncodePng(pair.image1));
    WriteFlo(dir / "forward.flo", pair.flow);
    if (i % 3 == 2) val_text += std::string(name) + "\n";
  };
  RenderFlowPairs(options, kWidth, kHeight, 500.0, write);
  if (val_text.empty()) val_text = "table_0_batch_0\n";  // a name not shipped
  WriteFileBytes(options.out / "AutoFlow_val.txt", AsBytes(val_text));
}

}  // namespace panconvert
