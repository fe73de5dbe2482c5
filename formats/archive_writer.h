#pragma once

// Writes dataset archives the way their authors ship them (zip with folder
// entries, deflated; uncompressed ustar tar), for `panconvert synth
// --archive` and tests. Members are written in the order given; the bytes
// are deterministic (fixed times and modes).

#include "formats/binary_io.h"

#include <filesystem>
#include <string>
#include <utility>
#include <vector>

namespace panconvert {

using ArchiveMembers = std::vector<std::pair<std::string, Bytes>>;

// The regular files under `dir` (recursively, sorted by path) as members
// named prefix + their path relative to `dir` ('/' separators); `prefix`
// is "" or ends in '/'.
ArchiveMembers CollectFolderMembers(const std::filesystem::path& dir,
                                    const std::string& prefix);

// A zip of `members`, each folder their names imply added once as a folder
// entry before its first member. Throws FileError naming `path`.
void WriteZipArchive(const std::filesystem::path& path,
                     const ArchiveMembers& members);

// An uncompressed tar of `members` (TarWriter; names <= 100 bytes).
void WriteTarArchive(const std::filesystem::path& path,
                     const ArchiveMembers& members);

}  // namespace panconvert
