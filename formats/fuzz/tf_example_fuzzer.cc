// libFuzzer harness: the tf.train.Example decoder (formats/tf_example.h) and
// the value accessors the Kubric TFDS reader uses.
#include "formats/fuzz/fuzz_util.h"
#include "formats/tf_example.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  try {
    const TfExample example =
        DecodeTfExample(fuzz::AsSpan(data, size), "fuzz record");
    for (const auto& [key, feature] : example) {
      if (feature.kind == TfFeatureKind::kFloat) {
        (void)FloatValues(feature, "fuzz record", key);
      } else if (feature.kind == TfFeatureKind::kInt64) {
        const uint64_t half = feature.count / 2;
        (void)Int64Values(feature, half, feature.count - half, "fuzz", key);
      }
    }
  } catch (const FileError&) {
  }
  return 0;
}
