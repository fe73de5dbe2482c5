// libFuzzer harness: the tar shard reader (formats/tar.h IndexTar, then the
// grouping and decoding TarShardReader does: SplitMemberName and
// DecodeSampleMembers from formats/shard_sample.h).
#include "formats/fuzz/fuzz_util.h"
#include "formats/shard_sample.h"
#include "formats/tar.h"

#include <map>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  using Members = std::map<std::string, Bytes>;
  const ByteSpan bytes = fuzz::AsSpan(data, size);
  try {
    const std::vector<TarEntry> entries = IndexTar(bytes, "fuzz.tar");
    std::map<std::string, Members> samples;
    for (const TarEntry& entry : entries) {
      std::string key, ext;
      if (!SplitMemberName(entry.name, &key, &ext)) continue;
      // IndexTar guarantees data_offset + size <= bytes.size().
      samples[key][ext] = Bytes(bytes.begin() + entry.data_offset,
                                bytes.begin() + entry.data_offset + entry.size);
    }
    for (const auto& [key, members] : samples) {
      try {
        (void)DecodeSampleMembers(key, members, "fuzz.tar");
      } catch (const FileError&) {
      }
    }
  } catch (const FileError&) {
  }
  return 0;
}
