// libFuzzer harness: OpenEXR reader from memory.
#include "formats/exr.h"
#include "formats/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  PANCONVERT_FUZZ_TRY((void)ReadExr(fuzz::AsSpan(data, size), "fuzz.exr"));
  return 0;
}
