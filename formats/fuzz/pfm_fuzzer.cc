// libFuzzer harness: PFM reader (formats/pfm.h).
#include "formats/fuzz/fuzz_util.h"
#include "formats/pfm.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  PANCONVERT_FUZZ_TRY({
    const PfmImage image = ReadPfm(fuzz::AsSpan(data, size), "fuzz.pfm");
    if (image.data.channels() == 3) (void)PfmToFlow(image, "fuzz.pfm");
  });
  PANCONVERT_FUZZ_TRY(
      { (void)DecodePfmFlow(fuzz::AsSpan(data, size), "fuzz.pfm"); });
  return 0;
}
