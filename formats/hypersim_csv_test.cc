#include "formats/hypersim_csv.h"

#include "formats/test_util.h"

#include <gtest/gtest.h>

#include <sstream>

namespace panconvert {
namespace {

using testing::ExpectFileError;

std::string CameraCsv(const std::string& scene,
                      const std::string& extra_value) {
  std::string header =
      "scene_name,settings_output_img_height,settings_output_img_width,"
      "settings_units_info_meters_scale,quoted";
  std::string row = scene + ",768.0,1024.0,0.0254," + extra_value;
  for (int i = 0; i < 9; ++i) {
    header += ",M_cam_from_uv_" + std::to_string(i / 3) + std::to_string(i % 3);
    row += i == 8 ? ",-1.0" : (i % 4 == 0 ? ",0.57735" : ",-0.0");
  }
  for (int i = 0; i < 16; ++i) {
    header += ",M_proj_" + std::to_string(i / 4) + std::to_string(i % 4);
    row += ",";
    row += std::to_string(i);
  }
  return header + "\n" + row + "\n";
}

TEST(Csv, QuotedFieldsWithCommasAndQuotes) {
  std::istringstream in(
      "a,b,c\n1,\"x, y\",\"say \"\"hi\"\"\"\n\n2,,\"multi\nline\"\n");
  const CsvTable t = ReadCsv(in, "t.csv");
  ASSERT_EQ(t.rows.size(), 2u);
  EXPECT_EQ(t.rows[0][1], "x, y");
  EXPECT_EQ(t.rows[0][2], "say \"hi\"");
  EXPECT_EQ(t.rows[1][1], "");
  EXPECT_EQ(t.rows[1][2], "multi\nline");
  std::istringstream bad("a,b\n1,2,3\n");
  ExpectFileError(
      [&] { ReadCsv(bad, "b.csv"); }, "b.csv", "line 2: row has 3 fields");
  std::istringstream open("a\n\"never closed\n");
  ExpectFileError([&] { ReadCsv(open, "o.csv"); }, "o.csv", "unterminated");
  std::istringstream empty("");
  ExpectFileError([&] { ReadCsv(empty, "e.csv"); }, "e.csv", "empty file");
}

TEST(HypersimCameraParameters, ParsesMatrices) {
  std::istringstream in(CameraCsv("ai_001_001", "\"AColor(0, 0, 0, 0)\""));
  const auto cams = ReadHypersimCameraParameters(in, "m.csv");
  ASSERT_EQ(cams.size(), 1u);
  const HypersimSceneCamera& c = cams.at("ai_001_001");
  EXPECT_EQ(c.width, 1024);
  EXPECT_EQ(c.height, 768);
  EXPECT_EQ(c.meters_scale, 0.0254);
  EXPECT_EQ(c.cam_from_uv(0, 0), 0.57735);
  EXPECT_EQ(c.cam_from_uv(2, 2), -1.0);
  EXPECT_EQ(c.proj(3, 2), 14.0);
  EXPECT_EQ(c.Camera().width, 1024);
  std::istringstream missing("scene_name,x\na,1\n");
  ExpectFileError([&] { ReadHypersimCameraParameters(missing, "m.csv"); },
                  "m.csv",
                  "no column 'settings_output_img_width'");
  std::string text = CameraCsv("ai_001_001", "1");
  text.replace(text.find("0.0254"), 6, "abc");
  std::istringstream bad(text);
  ExpectFileError([&] { ReadHypersimCameraParameters(bad, "m.csv"); },
                  "m.csv",
                  "line 2: settings_units_info_meters_scale 'abc'");
}

TEST(HypersimSceneMetadata, MetersPerAssetUnit) {
  std::istringstream in(
      "parameter_name,parameter_value\nmeters_per_asset_unit,0.0254\n");
  const auto m = ReadHypersimSceneMetadata(in, "metadata_scene.csv");
  EXPECT_EQ(HypersimMetersPerAssetUnit(m, "metadata_scene.csv"), 0.0254);
  ExpectFileError([&] { HypersimMetersPerAssetUnit({}, "metadata_scene.csv"); },
                  "metadata_scene.csv",
                  "no meters_per_asset_unit");
}

// Facts derived with python3 csv.DictReader on the same file: 482 scenes;
// ai_037_002 has M_cam_from_uv row 0 = (0.579607251426182, 0, -0.0695528...),
// row 2 = (-0, 0.004054126980668954, -1.003909173803896) (a tilt-shift scene),
// meters scale 0.009999999776482582, M_proj_23 = -2.002002002002002.
TEST(HypersimCameraParameters, RealCsv) {
  PANCONVERT_REAL_SAMPLE(path, "hypersim/metadata_camera_parameters.csv");
  const auto cams = ReadHypersimCameraParameters(path);
  EXPECT_EQ(cams.size(), 482u);
  const HypersimSceneCamera& c = cams.at("ai_037_002");
  EXPECT_EQ(c.width, 1024);
  EXPECT_EQ(c.height, 768);
  EXPECT_EQ(c.meters_scale, 0.009999999776482582);
  EXPECT_EQ(c.cam_from_uv(0, 0), 0.579607251426182);
  EXPECT_EQ(c.cam_from_uv(0, 2), -0.06955286861651404);
  EXPECT_EQ(c.cam_from_uv(1, 1), 0.4346865334657201);
  EXPECT_EQ(c.cam_from_uv(2, 1), 0.004054126980668954);
  EXPECT_EQ(c.cam_from_uv(2, 2), -1.003909173803896);
  EXPECT_EQ(c.proj(2, 3), -2.002002002002002);
  int tilted = 0;
  for (const auto& [name, cam] : cams) {
    tilted += cam.cam_from_uv(2, 0) != 0.0 || cam.cam_from_uv(2, 1) != 0.0 ||
              cam.cam_from_uv(2, 2) != -1.0;
  }
  EXPECT_GT(tilted, 200);  // DESIGN.md: about 270 tilt-shift scenes
}

}  // namespace
}  // namespace panconvert
