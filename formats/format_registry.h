#pragma once

// The one list of file formats formats/ understands, used by
// `panconvert info`. Each entry has a name (stable, used in JSON and by
// `--format`), the file extensions it usually has, a one-line description,
// a Probe (cheap check of the file name and first bytes returning a score:
// 0 = not this format, 1 = generic match, 2 = signature match, 3 = signature
// plus a dataset-specific name) and an Info function that reads the file
// fully and returns the format-specific part of the info JSON (see
// docs/formats.md#info-json). The list is filled by hand in
// format_registry.cc, in priority order for equal scores.

#include "formats/binary_io.h"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <string_view>
#include <vector>

namespace panconvert {

struct FormatEntry {
  std::string_view name;
  std::vector<std::string_view> extensions;
  std::string_view description;
  // `head` holds the first (up to) 4096 bytes of the file.
  int (*probe)(ByteSpan head, const std::filesystem::path& path);
  nlohmann::json (*info)(const std::filesystem::path& path);
};

const std::vector<FormatEntry>& FormatRegistry();

// nullptr when no format has that name.
const FormatEntry* FindFormat(std::string_view name);

// The best-scoring entry for the file. Throws FileError (missing file,
// directory, or no format matched, listing the registered names).
const FormatEntry& DetectFormat(const std::filesystem::path& path);

// Comma-separated list of registered names (for error messages and --help).
std::string FormatNames();

}  // namespace panconvert
