#include "formats/hypersim_csv.h"

#include "formats/binary_io.h"
#include "formats/text_util.h"

#include <cmath>
#include <locale>

namespace panconvert {

namespace fs = std::filesystem;

size_t CsvTable::Column(const std::string& column, const fs::path& name) const {
  for (size_t i = 0; i < header.size(); ++i) {
    if (header[i] == column) return i;
  }
  throw FileError(name, "CSV has no column '" + column + "'");
}

CsvTable ReadCsv(std::istream& in, const fs::path& name) {
  in.imbue(std::locale::classic());
  CsvTable table;
  std::string line;
  size_t line_number = 0;
  while (ReadTextLine(in, name, line_number, line)) {
    const size_t first_line = line_number;
    std::vector<std::string> fields;
    std::string field;
    bool quoted = false;
    size_t i = 0;
    while (true) {
      if (i == line.size()) {
        if (quoted) {  // a quoted field continues on the next line
          field.push_back('\n');
          if (!ReadTextLine(in, name, line_number, line)) {
            FailAtLine(name, first_line, "unterminated quoted field");
          }
          i = 0;
          continue;
        }
        fields.push_back(field);
        break;
      }
      const char c = line[i++];
      if (quoted) {
        if (c == '"') {
          if (i < line.size() && line[i] == '"') {
            field.push_back('"');
            ++i;
          } else {
            quoted = false;
          }
        } else {
          field.push_back(c);
        }
      } else if (c == '"' && field.empty()) {
        quoted = true;
      } else if (c == ',') {
        fields.push_back(field);
        field.clear();
      } else {
        field.push_back(c);
      }
    }
    if (table.header.empty()) {
      if (fields.size() == 1 && fields[0].empty()) {
        FailAtLine(name, first_line, "empty CSV header");
      }
      table.header = std::move(fields);
      continue;
    }
    if (fields.size() == 1 && fields[0].empty()) continue;  // blank line
    if (fields.size() != table.header.size()) {
      FailAtLine(name,
                 first_line,
                 "row has " + std::to_string(fields.size()) +
                     " fields, header has " +
                     std::to_string(table.header.size()));
    }
    table.rows.push_back(std::move(fields));
  }
  if (table.header.empty())
    throw FileError(name, "empty file, expected a CSV header");
  return table;
}

CsvTable ReadCsv(const fs::path& path) {
  TextFile in = OpenTextFile(path);
  return ReadCsv(in, path);
}

std::map<std::string, HypersimSceneCamera> ReadHypersimCameraParameters(
    std::istream& in, const fs::path& name) {
  const CsvTable table = ReadCsv(in, name);
  const size_t scene = table.Column("scene_name", name);
  const size_t width = table.Column("settings_output_img_width", name);
  const size_t height = table.Column("settings_output_img_height", name);
  const size_t scale = table.Column("settings_units_info_meters_scale", name);
  size_t uv[9], proj[16];
  for (int i = 0; i < 9; ++i) {
    uv[i] = table.Column(
        "M_cam_from_uv_" + std::to_string(i / 3) + std::to_string(i % 3), name);
  }
  for (int i = 0; i < 16; ++i) {
    proj[i] = table.Column(
        "M_proj_" + std::to_string(i / 4) + std::to_string(i % 4), name);
  }
  std::map<std::string, HypersimSceneCamera> out;
  for (size_t r = 0; r < table.rows.size(); ++r) {
    const std::vector<std::string>& row = table.rows[r];
    const size_t line = r + 2;  // header is line 1 (no multi-line fields here)
    auto number = [&](size_t column) {
      const double v =
          ParseDouble(Trim(row[column]), name, line, table.header[column]);
      if (!std::isfinite(v))
        FailAtLine(name, line, table.header[column] + " is not finite");
      return v;
    };
    HypersimSceneCamera cam;
    cam.scene_name = row[scene];
    const double w = number(width);
    const double h = number(height);
    if (w != std::floor(w) || h != std::floor(h)) {
      FailAtLine(name, line, "image size is not integral");
    }
    // Bounded before the casts below (CheckImageSize holds the real limit).
    constexpr double kMaxSide = 1e9;
    if (std::fabs(w) > kMaxSide || std::fabs(h) > kMaxSide) {
      FailAtLine(name, line, "image size is out of range");
    }
    CheckImageSize(name,
                   static_cast<int64_t>(w),
                   static_cast<int64_t>(h),
                   "scene " + cam.scene_name);
    cam.width = static_cast<int>(w);
    cam.height = static_cast<int>(h);
    cam.meters_scale = number(scale);
    for (int i = 0; i < 9; ++i) cam.cam_from_uv(i / 3, i % 3) = number(uv[i]);
    for (int i = 0; i < 16; ++i) cam.proj(i / 4, i % 4) = number(proj[i]);
    if (!out.emplace(cam.scene_name, cam).second) {
      FailAtLine(name, line, "duplicate scene '" + cam.scene_name + "'");
    }
  }
  return out;
}

std::map<std::string, HypersimSceneCamera> ReadHypersimCameraParameters(
    const fs::path& path) {
  TextFile in = OpenTextFile(path);
  return ReadHypersimCameraParameters(in, path);
}

std::map<std::string, std::string> ReadHypersimSceneMetadata(
    std::istream& in, const fs::path& name) {
  const CsvTable table = ReadCsv(in, name);
  const size_t key = table.Column("parameter_name", name);
  const size_t value = table.Column("parameter_value", name);
  std::map<std::string, std::string> out;
  for (const std::vector<std::string>& row : table.rows)
    out[row[key]] = row[value];
  return out;
}

std::map<std::string, std::string> ReadHypersimSceneMetadata(
    const fs::path& path) {
  TextFile in = OpenTextFile(path);
  return ReadHypersimSceneMetadata(in, path);
}

double HypersimMetersPerAssetUnit(
    const std::map<std::string, std::string>& metadata, const fs::path& name) {
  const auto it = metadata.find("meters_per_asset_unit");
  if (it == metadata.end()) {
    throw FileError(name,
                    "metadata_scene.csv has no meters_per_asset_unit row");
  }
  const double v =
      ParseDouble(Trim(it->second), name, 0, "meters_per_asset_unit");
  if (!std::isfinite(v) || v <= 0) {
    throw FileError(name, "meters_per_asset_unit must be positive and finite");
  }
  return v;
}

}  // namespace panconvert
