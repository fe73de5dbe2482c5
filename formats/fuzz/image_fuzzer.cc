// libFuzzer harness: checked image decoding (PNG / JPEG / PNM / WebP).
#include "formats/fuzz/fuzz_util.h"
#include "formats/image.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  PANCONVERT_FUZZ_TRY((void)DecodeImage(fuzz::AsSpan(data, size), "fuzz.img"));
  return 0;
}
