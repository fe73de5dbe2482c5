// libFuzzer harness: FallingThings camera settings and Kubric data ranges.
#include "formats/fuzz/fuzz_util.h"
#include "formats/json_metadata.h"

#include <sstream>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  const std::string text = fuzz::AsString(data, size);
  {
    std::istringstream in(text);
    PANCONVERT_FUZZ_TRY(
        (void)ReadFallingThingsCameraSettings(in, "_camera_settings.json"));
  }
  {
    std::istringstream in(text);
    PANCONVERT_FUZZ_TRY((void)ReadKubricDataRanges(in, "data_ranges.json"));
  }
  return 0;
}
