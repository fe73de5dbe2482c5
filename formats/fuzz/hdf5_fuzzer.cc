// libFuzzer harness: HDF5 dataset reader from an in-memory file image.
// Note: libhdf5 itself (Debian's build, not instrumented) parses the
// container; crashes inside it are library bugs outside our control.
#include "formats/fuzz/fuzz_util.h"
#include "formats/hdf5_dataset.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  PANCONVERT_FUZZ_TRY({
    const Array array =
        ReadHdf5Dataset(fuzz::AsSpan(data, size), "fuzz.h5", "dataset");
    if (array.shape.size() == 2 || array.shape.size() == 3) {
      (void)ArrayToMat(array, "fuzz.h5");
    }
  });
  return 0;
}
