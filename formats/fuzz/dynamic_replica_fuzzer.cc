// libFuzzer harness: Dynamic Replica's frame_annotations_<split>.jgz (a
// gzip'd JSON list of frame records). The input is the JSON text; the
// harness gzips it into a scratch file (so mutations reach the record parser
// instead of dying in the gzip CRC) and reads it with
// ReadDynamicReplicaAnnotations, which must return the records or throw
// FileError naming the file.
#include "formats/dynamic_replica_annotations.h"
#include "formats/fuzz/fuzz_util.h"

#include <cstdlib>
#include <filesystem>
#include <string>
#include <unistd.h>

namespace {

namespace fs = std::filesystem;

const fs::path& ScratchDir() {
  static const fs::path dir = [] {
    const char* tmp = std::getenv("TMPDIR");
    const fs::path base = tmp ? fs::path(tmp) : fs::path("/tmp");
    fs::path path = base / ("panconvert_dr_fuzz_" + std::to_string(::getpid()));
    fs::create_directories(path / "train");
    return path;
  }();
  return dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  const fs::path split_dir = ScratchDir() / "train";
  const fs::path index = split_dir / "frame_annotations_train.jgz";
  WriteFileBytes(index, GzipText(fuzz::AsString(data, size)));
  PANCONVERT_FUZZ_TRY({
    const DynamicReplicaSequences views =
        ReadDynamicReplicaAnnotations(index, split_dir);
    for (const auto& [key, frames] : views) (void)frames.size();
  });
  return 0;
}
