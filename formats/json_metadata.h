#pragma once

// Dataset JSON metadata files:
//  - FallingThings _camera_settings.json: {"camera_settings": [{"name",
//    "intrinsic_settings": {fx, fy, cx, cy, ...}, "captured_image_size":
//    {width, height}, ...}, ...]} (left then right camera).
//  - Kubric data_ranges.json: {"forward_flow": {"min", "max"},
//    "backward_flow": {...}, "depth": {...}, ...}.
// Stream and path overloads; nlohmann::json parses, we check types and
// ranges and name the missing key. See docs/formats.md#json-metadata.

#include "core/camera.h"
#include "formats/png16.h"

#include <filesystem>
#include <istream>
#include <map>
#include <string>
#include <vector>

namespace panconvert {

struct FallingThingsCamera {
  std::string name;
  PinholeCamera camera;  // fx, fy, cx, cy as stored (integer-centre assumed)
};

std::vector<FallingThingsCamera> ReadFallingThingsCameraSettings(
    std::istream& in, const std::filesystem::path& name);
std::vector<FallingThingsCamera> ReadFallingThingsCameraSettings(
    const std::filesystem::path& path);
void WriteFallingThingsCameraSettings(
    std::ostream& out, const std::vector<FallingThingsCamera>& cameras);

std::map<std::string, KubricRange> ReadKubricDataRanges(
    std::istream& in, const std::filesystem::path& name);
std::map<std::string, KubricRange> ReadKubricDataRanges(
    const std::filesystem::path& path);

}  // namespace panconvert
