// libFuzzer harness: pyarrow's legacy serialisation parsers (CVO's values;
// formats/pyarrow_legacy.h ParseLegacyNdarray / IntList / StringList). They
// throw LegacyFormatError on anything they do not accept; anything else is a
// bug.
#include "formats/fuzz/fuzz_util.h"
#include "formats/pyarrow_legacy.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  const ByteSpan bytes = fuzz::AsSpan(data, size);
  try {
    const LegacyNdarray array = ParseLegacyNdarray(bytes);
    // Touch the view: it must lie inside the input (ASan checks the reads).
    uint8_t sum = 0;
    for (size_t i = 0; i < array.data.size(); i += 4096) sum ^= array.data[i];
    if (!array.data.empty()) sum ^= array.data[array.data.size() - 1];
    volatile uint8_t sink = sum;
    (void)sink;
  } catch (const LegacyFormatError&) {
  }
  try {
    (void)ParseLegacyIntList(bytes);
  } catch (const LegacyFormatError&) {
  }
  try {
    (void)ParseLegacyStringList(bytes);
  } catch (const LegacyFormatError&) {
  }
  return 0;
}
