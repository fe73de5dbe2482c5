// libFuzzer harness: COLMAP models, binary and text.
#include "formats/colmap_model.h"
#include "formats/fuzz/fuzz_util.h"

#include <sstream>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  const ByteSpan bytes = fuzz::AsSpan(data, size);
  PANCONVERT_FUZZ_TRY((void)ReadColmapCamerasBinary(bytes, "cameras.bin"));
  PANCONVERT_FUZZ_TRY((void)ReadColmapImagesBinary(bytes, "images.bin"));
  PANCONVERT_FUZZ_TRY((void)ReadColmapPoints3DBinary(bytes, "points3D.bin"));
  const std::string text = fuzz::AsString(data, size);
  {
    std::istringstream in(text);
    PANCONVERT_FUZZ_TRY((void)ReadColmapCamerasText(in, "cameras.txt"));
  }
  {
    std::istringstream in(text);
    PANCONVERT_FUZZ_TRY((void)ReadColmapImagesText(in, "images.txt"));
  }
  {
    std::istringstream in(text);
    PANCONVERT_FUZZ_TRY((void)ReadColmapPoints3DText(in, "points3D.txt"));
  }
  return 0;
}
