#include "formats/info.h"

#include "formats/binary_io.h"
#include "formats/format_registry.h"

#include <sstream>

namespace panconvert {

namespace fs = std::filesystem;
using nlohmann::json;

json InfoFile(const fs::path& path, std::string_view format) {
  CheckRegularFile(path);
  const FormatEntry* entry = nullptr;
  if (format.empty()) {
    entry = &DetectFormat(path);
  } else {
    entry = FindFormat(format);
    if (entry == nullptr) {
      throw FileError(path,
                      "unknown format '" + std::string(format) +
                          "' (known formats: " + FormatNames() + ")");
    }
  }
  json info = entry->info(path);
  info["path"] = path.string();
  info["file_bytes"] = fs::file_size(path);
  info["format"] = std::string(entry->name);
  info["description"] = std::string(entry->description);
  info["schema_version"] = 1;
  return info;
}

std::string InfoText(const json& info) {
  std::ostringstream out;
  out << info.value("path", "") << ": " << info.value("description", "") << " ["
      << info.value("format", "") << "]\n";
  if (info.contains("width")) {
    out << "  size " << info["width"] << "x" << info["height"];
    if (info.contains("channels"))
      out << ", " << info["channels"] << " channel(s)";
    if (info.contains("dtype")) out << ", " << info["dtype"].get<std::string>();
    out << "\n";
  }
  if (info.contains("shape")) out << "  shape " << info["shape"].dump() << "\n";
  if (info.contains("stats")) {
    const json& s = info["stats"];
    out << "  values " << s["min"] << " .. " << s["max"] << "; invalid "
        << s["invalid"] << " / " << s["count"] << ", NaN " << s["nan"]
        << ", Inf " << s["inf"] << "\n";
    if (s.contains("channel_stats")) {
      for (const json& c : s["channel_stats"]) {
        out << "    " << c["name"].get<std::string>() << ": " << c["min"]
            << " .. " << c["max"] << "\n";
      }
    }
  }
  if (info.contains("datasets")) {
    for (const json& d : info["datasets"]) {
      out << "  dataset '" << d["name"].get<std::string>() << "' "
          << d["shape"].dump() << " " << d["dtype"].get<std::string>() << "\n";
    }
  }
  if (info.contains("cameras")) {
    out << "  " << info["cameras"].size() << " camera(s)\n";
    size_t shown = 0;
    for (const json& c : info["cameras"]) {
      if (++shown > 4) break;
      out << "    " << c.dump() << "\n";
    }
  }
  if (info.contains("poses"))
    out << "  " << info["poses"].size() << " pose(s)\n";
  return out.str();
}

}  // namespace panconvert
