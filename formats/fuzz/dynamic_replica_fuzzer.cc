// libFuzzer harness: Dynamic Replica's frame_annotations_<split>.jgz (a
// gzip'd JSON list of frame records, parsed when the reader is opened). The
// input is the JSON text; the harness gzips it into a scratch dataset root
// (so mutations reach the record parser instead of dying in the gzip CRC)
// and opens the reader through its public entry. Opening must give a source
// or a FileError (naming the file) / std::invalid_argument.
#include "formats/fuzz/fuzz_util.h"
#include "readers/dynamic_replica.h"

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <unistd.h>
#include <zlib.h>

namespace {

namespace fs = std::filesystem;

const fs::path& ScratchRoot() {
  static const fs::path root = [] {
    const char* tmp = std::getenv("TMPDIR");
    fs::path base = tmp ? fs::path(tmp) : fs::path("/tmp");
    fs::path dir = base / ("panconvert_dr_fuzz_" + std::to_string(::getpid()));
    fs::create_directories(dir / "train");
    return dir;
  }();
  return root;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  const fs::path index =
      ScratchRoot() / "train" / "frame_annotations_train.jgz";
  gzFile out = gzopen(index.c_str(), "wb1");
  if (out == nullptr) std::abort();
  if (size > 0 && gzwrite(out, data, static_cast<unsigned>(size)) !=
                      static_cast<int>(size)) {
    std::abort();
  }
  gzclose(out);
  ReaderOptions options;
  options.root = ScratchRoot();
  options.split = "train";
  try {
    const auto source = DynamicReplicaReader().open(options);
    for (size_t i = 0; i < source->NumSamples(); ++i) {
      (void)source->Describe(i);
    }
  } catch (const FileError&) {
  } catch (const std::invalid_argument&) {
  }
  return 0;
}
