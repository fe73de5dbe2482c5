#pragma once

// `panconvert info FILE [--json]`: what a file holds. Returns the stable JSON
// document described in docs/formats.md#info-json:
//   {"path", "file_bytes", "format", "description", "kind", ...format fields}
// with, for rasters, "width", "height", "channels", "dtype", "stats"
// ({"count", "valid", "invalid", "nan", "inf", "min", "max"} and per-channel
// "channel_stats"), and for camera/pose files the parsed "cameras"/"poses".

#include <nlohmann/json.hpp>

#include <filesystem>
#include <string_view>

namespace panconvert {

// `format` empty = detect (format_registry.h); otherwise a registered name.
// Throws FileError naming the file and the problem (missing, directory,
// unknown format, corrupt content).
nlohmann::json InfoFile(const std::filesystem::path& path,
                        std::string_view format = {});

// Human-readable multi-line rendering of an InfoFile() document.
std::string InfoText(const nlohmann::json& info);

}  // namespace panconvert
