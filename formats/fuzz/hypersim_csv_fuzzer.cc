// libFuzzer harness: CSV reader and the Hypersim metadata readers.
#include "formats/fuzz/fuzz_util.h"
#include "formats/hypersim_csv.h"

#include <sstream>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  const std::string text = fuzz::AsString(data, size);
  {
    std::istringstream in(text);
    PANCONVERT_FUZZ_TRY((void)ReadHypersimCameraParameters(in, "cameras.csv"));
  }
  {
    std::istringstream in(text);
    PANCONVERT_FUZZ_TRY({
      const auto m = ReadHypersimSceneMetadata(in, "metadata_scene.csv");
      (void)HypersimMetersPerAssetUnit(m, "metadata_scene.csv");
    });
  }
  return 0;
}
