// libFuzzer harness: TFRecord framing (formats/tfrecord.h): the header index,
// then every record's data CRC.
#include "formats/fuzz/fuzz_util.h"
#include "formats/tfrecord.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  const ByteSpan bytes = fuzz::AsSpan(data, size);
  try {
    for (const TfRecordEntry& entry : IndexTfRecords(bytes, "fuzz.tfrecord")) {
      PANCONVERT_FUZZ_TRY((void)TfRecordData(bytes, "fuzz.tfrecord", entry));
    }
  } catch (const FileError&) {
  }
  return 0;
}
