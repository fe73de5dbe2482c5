// libFuzzer harness: Middlebury .flo reader (formats/flo.h).
#include "formats/flo.h"
#include "formats/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  PANCONVERT_FUZZ_TRY({
    const FlowField flow = ReadFlo(fuzz::AsSpan(data, size), "fuzz.flo");
    (void)EncodeFlo(flow);
  });
  return 0;
}
