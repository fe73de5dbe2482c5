// libFuzzer harness: the .npz zip walker (central directory, zip64 fields,
// stored / deflate members, CRC-32) and its members (.npy, pickled object
// arrays).
#include "formats/fuzz/fuzz_util.h"
#include "formats/npz.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  PANCONVERT_FUZZ_TRY({
    const PickleValue members = ReadNpz(fuzz::AsSpan(data, size), "fuzz.npz");
    for (const PickleValue& member : members.items) {
      if (member.kind == PickleValue::Kind::kArray &&
          member.array.NumElements() > 0) {
        (void)member.array.GetAsDouble(member.array.NumElements() - 1);
      }
    }
  });
  return 0;
}
