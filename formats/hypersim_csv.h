#pragma once

// Hypersim CSV metadata.
//  - A generic RFC 4180 CSV reader (quoted fields may hold commas, "" is an
//    escaped quote), used by the two typed readers below.
//  - metadata_camera_parameters.csv (apple/ml-hypersim contrib): one row per
//    scene with settings_output_img_width/height,
//    settings_units_info_meters_scale, M_cam_from_uv_00..22 and
//    M_proj_00..33.
//  - metadata_scene.csv (per scene, _detail/): parameter_name,parameter_value
//    rows, e.g. meters_per_asset_unit.
// See docs/formats.md#hypersim-csv.

#include "core/camera.h"
#include "core/types.h"

#include <filesystem>
#include <istream>
#include <map>
#include <string>
#include <vector>

namespace panconvert {

struct CsvTable {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;  // each has header.size() fields

  // Index of `column`; throws FileError naming `name` when absent.
  size_t Column(const std::string& column,
                const std::filesystem::path& name) const;
};

CsvTable ReadCsv(std::istream& in, const std::filesystem::path& name);
CsvTable ReadCsv(const std::filesystem::path& path);

struct HypersimSceneCamera {
  std::string scene_name;
  int width = 0;
  int height = 0;
  double meters_scale = 0.0;  // settings_units_info_meters_scale
  Matrix3d cam_from_uv = Matrix3d::Identity();
  Matrix4d proj = Matrix4d::Identity();

  HypersimCamera Camera() const { return {width, height, cam_from_uv}; }
};

// Keyed by scene_name.
std::map<std::string, HypersimSceneCamera> ReadHypersimCameraParameters(
    std::istream& in, const std::filesystem::path& name);
std::map<std::string, HypersimSceneCamera> ReadHypersimCameraParameters(
    const std::filesystem::path& path);

// parameter_name -> parameter_value (as text).
std::map<std::string, std::string> ReadHypersimSceneMetadata(
    std::istream& in, const std::filesystem::path& name);
std::map<std::string, std::string> ReadHypersimSceneMetadata(
    const std::filesystem::path& path);

// meters_per_asset_unit from the above; throws FileError when absent/invalid.
double HypersimMetersPerAssetUnit(
    const std::map<std::string, std::string>& metadata,
    const std::filesystem::path& name);

}  // namespace panconvert
