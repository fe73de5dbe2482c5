// libFuzzer harness: .npy reader and Array -> cv::Mat conversion.
#include "formats/fuzz/fuzz_util.h"
#include "formats/npy.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  PANCONVERT_FUZZ_TRY({
    const Array array = ReadNpy(fuzz::AsSpan(data, size), "fuzz.npy");
    if (array.shape.size() == 2 || array.shape.size() == 3) {
      (void)ArrayToMat(array, "fuzz.npy");
    }
  });
  return 0;
}
