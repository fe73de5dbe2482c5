// libFuzzer harness: Sintel .dpt and .cam readers.
#include "formats/fuzz/fuzz_util.h"
#include "formats/sintel.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  const ByteSpan bytes = fuzz::AsSpan(data, size);
  PANCONVERT_FUZZ_TRY((void)ReadSintelDepth(bytes, "fuzz.dpt"));
  PANCONVERT_FUZZ_TRY((void)ReadSintelCamera(bytes, "fuzz.cam"));
  return 0;
}
