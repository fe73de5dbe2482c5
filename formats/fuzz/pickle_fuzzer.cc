// libFuzzer harness: the strict pickle reader (numpy arrays, scalars and the
// plain Python values of MegaDepth scene-info indices and CVO's test LMDB).
#include "formats/fuzz/fuzz_util.h"
#include "formats/pickle.h"

namespace {

// Touches every decoded node (sizes, array element access).
size_t Walk(const panconvert::PickleValue& value) {
  size_t count = 1 + value.text.size();
  if (value.kind == panconvert::PickleValue::Kind::kArray &&
      value.array.NumElements() > 0) {
    (void)value.array.GetAsDouble(value.array.NumElements() - 1);
  }
  for (const panconvert::PickleValue& item : value.items) count += Walk(item);
  return count;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  PANCONVERT_FUZZ_TRY({
    const PickleValue value = ReadPickle(fuzz::AsSpan(data, size), "fuzz.pkl");
    (void)Walk(value);
    (void)value.Find("image_paths");
  });
  return 0;
}
