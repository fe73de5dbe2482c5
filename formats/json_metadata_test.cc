#include "formats/json_metadata.h"

#include "formats/test_util.h"

#include <gtest/gtest.h>

#include <sstream>

namespace panconvert {
namespace {

using testing::ExpectFileError;

TEST(FallingThingsCameraSettings, RoundTrip) {
  std::vector<FallingThingsCamera> cams(2);
  cams[0].name = "Viewpoint_L";
  cams[0].camera = {960, 540, 768.1605, 768.1605, 480.0, 270.0};
  cams[1] = cams[0];
  cams[1].name = "Viewpoint_R";
  std::ostringstream out;
  WriteFallingThingsCameraSettings(out, cams);
  std::istringstream in(out.str());
  const auto back =
      ReadFallingThingsCameraSettings(in, "_camera_settings.json");
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[1].name, "Viewpoint_R");
  EXPECT_EQ(back[0].camera.fx, 768.1605);
  EXPECT_EQ(back[0].camera.width, 960);
}

TEST(FallingThingsCameraSettings, Errors) {
  auto parse = [](const std::string& text) {
    std::istringstream in(text);
    ReadFallingThingsCameraSettings(in, "_camera_settings.json");
  };
  ExpectFileError([&] { parse(""); }, "_camera_settings.json", "invalid JSON");
  ExpectFileError([&] { parse("{\"camera_settings\": [{\"x\": 1}]"); },
                  "_camera_settings.json",
                  "invalid JSON");
  ExpectFileError(
      [&] { parse("{}"); }, "_camera_settings.json", "no 'camera_settings'");
  ExpectFileError(
      [&] {
        parse(
            "{\"camera_settings\": [{\"intrinsic_settings\": {\"fx\": "
            "\"a\"}}]}");
      },
      "_camera_settings.json",
      "fx is not a number");
  ExpectFileError(
      [&] {
        parse(
            "{\"camera_settings\": [{\"intrinsic_settings\": {\"fx\": 1, "
            "\"fy\": 1, \"cx\": 1, "
            "\"cy\": 1}, \"captured_image_size\": {\"width\": 1e12, "
            "\"height\": 5}}]}");
      },
      "_camera_settings.json",
      "not a valid size");
}

TEST(KubricDataRanges, Parse) {
  std::istringstream in(
      "{\"forward_flow\": {\"min\": -3.5, \"max\": 7.25}, \"depth\": {\"min\": "
      "1, \"max\": 20}}");
  const auto r = ReadKubricDataRanges(in, "data_ranges.json");
  EXPECT_EQ(r.at("forward_flow").min, -3.5);
  EXPECT_EQ(r.at("depth").max, 20.0);
  std::istringstream bad("{\"forward_flow\": {\"min\": 3, \"max\": 1}}");
  ExpectFileError([&] { ReadKubricDataRanges(bad, "data_ranges.json"); },
                  "data_ranges.json",
                  "max < min");
}

}  // namespace
}  // namespace panconvert
