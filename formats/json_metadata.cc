#include "formats/json_metadata.h"

#include "formats/binary_io.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <locale>

namespace panconvert {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

json Parse(std::istream& in, const fs::path& name) {
  in.imbue(std::locale::classic());
  try {
    return json::parse(in);
  } catch (const json::exception& e) {
    throw FileError(name, std::string("invalid JSON: ") + e.what());
  }
}

const json& Member(const json& object,
                   const std::string& key,
                   const fs::path& name,
                   const std::string& where) {
  if (!object.is_object() || !object.contains(key)) {
    throw FileError(name, where + " has no '" + key + "'");
  }
  return object.at(key);
}

double Number(const json& object,
              const std::string& key,
              const fs::path& name,
              const std::string& where) {
  const json& v = Member(object, key, name, where);
  if (!v.is_number())
    throw FileError(name, where + "." + key + " is not a number");
  const double d = v.get<double>();
  if (!std::isfinite(d))
    throw FileError(name, where + "." + key + " is not finite");
  return d;
}

}  // namespace

std::vector<FallingThingsCamera> ReadFallingThingsCameraSettings(
    std::istream& in, const fs::path& name) {
  const json root = Parse(in, name);
  const json& list = Member(root, "camera_settings", name, "root");
  if (!list.is_array() || list.empty()) {
    throw FileError(name, "camera_settings must be a non-empty array");
  }
  std::vector<FallingThingsCamera> out;
  for (size_t i = 0; i < list.size(); ++i) {
    const std::string where = "camera_settings[" + std::to_string(i) + "]";
    const json& entry = list[i];
    FallingThingsCamera cam;
    if (entry.is_object() && entry.contains("name") &&
        entry["name"].is_string()) {
      cam.name = entry["name"].get<std::string>();
    }
    const json& intr = Member(entry, "intrinsic_settings", name, where);
    cam.camera.fx = Number(intr, "fx", name, where + ".intrinsic_settings");
    cam.camera.fy = Number(intr, "fy", name, where + ".intrinsic_settings");
    cam.camera.cx = Number(intr, "cx", name, where + ".intrinsic_settings");
    cam.camera.cy = Number(intr, "cy", name, where + ".intrinsic_settings");
    const json& size = Member(entry, "captured_image_size", name, where);
    const double w =
        Number(size, "width", name, where + ".captured_image_size");
    const double h =
        Number(size, "height", name, where + ".captured_image_size");
    if (w != std::floor(w) || h != std::floor(h) || w > kMaxImageSide ||
        h > kMaxImageSide) {
      throw FileError(name, where + ".captured_image_size is not a valid size");
    }
    CheckImageSize(
        name, static_cast<int64_t>(w), static_cast<int64_t>(h), where);
    cam.camera.width = static_cast<int>(w);
    cam.camera.height = static_cast<int>(h);
    out.push_back(cam);
  }
  return out;
}

std::vector<FallingThingsCamera> ReadFallingThingsCameraSettings(
    const fs::path& path) {
  TextFile in = OpenTextFile(path);
  return ReadFallingThingsCameraSettings(in, path);
}

void WriteFallingThingsCameraSettings(
    std::ostream& out, const std::vector<FallingThingsCamera>& cameras) {
  json list = json::array();
  for (const FallingThingsCamera& c : cameras) {
    list.push_back(
        {{"name", c.name},
         {"intrinsic_settings",
          {{"fx", c.camera.fx},
           {"fy", c.camera.fy},
           {"cx", c.camera.cx},
           {"cy", c.camera.cy}}},
         {"captured_image_size",
          {{"width", c.camera.width}, {"height", c.camera.height}}}});
  }
  out << json{{"camera_settings", list}}.dump(1, '\t') << "\n";
}

std::map<std::string, KubricRange> ReadKubricDataRanges(std::istream& in,
                                                        const fs::path& name) {
  const json root = Parse(in, name);
  if (!root.is_object())
    throw FileError(name, "data_ranges.json must be an object");
  std::map<std::string, KubricRange> out;
  for (const auto& [key, value] : root.items()) {
    KubricRange range;
    range.min = Number(value, "min", name, key);
    range.max = Number(value, "max", name, key);
    if (range.max < range.min) throw FileError(name, key + ": max < min");
    out[key] = range;
  }
  return out;
}

std::map<std::string, KubricRange> ReadKubricDataRanges(const fs::path& path) {
  TextFile in = OpenTextFile(path);
  return ReadKubricDataRanges(in, path);
}

}  // namespace panconvert
