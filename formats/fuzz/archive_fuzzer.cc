// libFuzzer harness: the dataset archive index (formats/archive.h) over zip
// (libzip plus our checks) and tar (IndexTar in its kDatasetArchive mode),
// then a read of every member small enough (the CRC and size checks of a
// zip member run on its read). The first byte picks the kind.
#include "formats/archive.h"
#include "formats/fuzz/fuzz_util.h"

#include <string>
#include <vector>

namespace {

using namespace panconvert;

constexpr uint64_t kMaxFuzzMemberBytes = uint64_t{16} << 20;

void ReadAll(const Archive& archive, const std::string& folder, int depth) {
  const std::vector<std::string>* children = archive.FolderChildren(folder);
  if (children == nullptr || depth > 64) return;
  Bytes buffer;
  for (const std::string& child : *children) {
    const std::string name = folder.empty() ? child : folder + "/" + child;
    if (const ArchiveFile* file = archive.FindFile(name)) {
      if (file->size > kMaxFuzzMemberBytes) continue;
      PANCONVERT_FUZZ_TRY(archive.Read(*file, &buffer));
    } else {
      ReadAll(archive, name, depth + 1);
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const ArchiveKind kind = data[0] & 1 ? ArchiveKind::kTar : ArchiveKind::kZip;
  try {
    const auto archive =
        OpenArchiveBytes(Bytes(data + 1, data + size),
                         kind,
                         kind == ArchiveKind::kTar ? "fuzz.tar" : "fuzz.zip");
    ReadAll(*archive, "", 0);
  } catch (const FileError&) {
  }
  return 0;
}
