#include "formats/format_registry.h"

#include "formats/flo.h"
#include "formats/info.h"
#include "formats/test_util.h"

#include <gtest/gtest.h>

#include <set>

namespace panconvert {
namespace {

TEST(FormatRegistry, NamesAreUniqueAndFindable) {
  std::set<std::string_view> names;
  for (const FormatEntry& e : FormatRegistry()) {
    EXPECT_TRUE(names.insert(e.name).second) << e.name;
    EXPECT_EQ(FindFormat(e.name), &e);
    EXPECT_FALSE(e.description.empty());
    EXPECT_FALSE(e.extensions.empty());
  }
  EXPECT_EQ(FindFormat("nope"), nullptr);
  EXPECT_NE(FormatNames().find("kitti_flow_png"), std::string::npos);
}

TEST(FormatRegistry, UnknownContentListsNames) {
  const auto dir = testing::TestDir();
  WriteFileBytes(dir / "x.bin", AsBytes("hello world"));
  testing::ExpectFileError([&] { DetectFormat(dir / "x.bin"); },
                           "x.bin",
                           "unrecognised file format (known formats: flo, pfm");
}

TEST(Info, StableFieldsForFlo) {
  const auto dir = testing::TestDir();
  FlowField f;
  f.flow = cv::Mat(2, 3, CV_32FC2, cv::Scalar(1.0, -2.0));
  f.valid = cv::Mat(2, 3, CV_8UC1, cv::Scalar(kValid));
  f.valid.at<uint8_t>(1, 2) = kInvalid;
  WriteFlo(dir / "a.flo", f);
  const nlohmann::json j = InfoFile(dir / "a.flo");
  EXPECT_EQ(j["format"], "flo");
  EXPECT_EQ(j["kind"], "flow");
  EXPECT_EQ(j["width"], 3);
  EXPECT_EQ(j["height"], 2);
  EXPECT_EQ(j["channels"], 2);
  EXPECT_EQ(j["dtype"], "float32");
  EXPECT_EQ(j["file_bytes"], 12 + 48);
  EXPECT_EQ(j["schema_version"], 1);
  EXPECT_EQ(j["stats"]["count"], 6);
  EXPECT_EQ(j["stats"]["invalid"], 1);
  EXPECT_EQ(j["stats"]["nan"], 0);
  EXPECT_EQ(j["stats"]["min"], -2.0);
  EXPECT_EQ(j["stats"]["max"], 1.0);
  EXPECT_EQ(j["stats"]["channel_stats"][0]["name"], "u");
  EXPECT_FALSE(InfoText(j).empty());
}

// Real-sample facts as verified in the per-format tests (python3 + numpy /
// h5py / zlib), here through the info JSON.
TEST(Info, RealSamples) {
  struct Case {
    const char* path;
    const char* format;
    const char* key;
    int64_t value;
  };
  const Case cases[] = {
      {"flyingchairs/0000000-gt.flo", "flo", "width", 512},
      {"middlebury_flow/flow_gt.flo", "flo", "invalid", 3622},
      {"kitti2015_flow/flow_gt.png", "kitti_flow_png", "valid", 75453},
      {"kitti2015/training/disp_occ_0/000046_10.png",
       "kitti_disparity_png",
       "valid",
       55068},
      {"sceneflow/disparity/left/A-0032-0006.pfm", "pfm", "inf", 0},
      {"middlebury2014/trainingQ/Motorcycle/disp0GT.pfm", "pfm", "inf", 7684},
      {"tartanair/flow/000380_000381_flow.npy", "npy", "channels", 2},
      {"hypersim/ai_037_002/images/scene_cam_00_geometry_hdf5/"
       "frame.0000.depth_meters.hdf5",
       "hdf5",
       "nan",
       0},
      {"middlebury2014/trainingQ/Motorcycle/calib.txt",
       "middlebury_calib",
       "width",
       741},
      {"tartanair_seq/pose_left.txt", "tartanair_pose", "count", 189},
      {"hypersim/metadata_camera_parameters.csv",
       "hypersim_camera_parameters",
       "count",
       482},
      {"flyingchairs/0000000-img0.ppm", "image", "height", 384},
      {"sceneflow/RGB_cleanpass/left/A-0032-0006.png", "image", "channels", 4},
  };
  int found = 0;
  for (const Case& c : cases) {
    const auto path = testing::RealDataDir() / c.path;
    if (!std::filesystem::exists(path)) continue;
    ++found;
    const nlohmann::json j = InfoFile(path);
    EXPECT_EQ(j["format"], c.format) << c.path;
    const nlohmann::json& holder = j.contains(c.key) ? j : j["stats"];
    EXPECT_EQ(holder[c.key], c.value) << c.path << " " << c.key;
  }
  if (found == 0) GTEST_SKIP() << "../shared/realdata absent";
  const auto hypersim = testing::RealDataDir() /
                        "hypersim/ai_037_002/images/scene_cam_00_geometry_hdf5/"
                        "frame.0000.depth_meters.hdf5";
  if (std::filesystem::exists(hypersim)) {
    const nlohmann::json j = InfoFile(hypersim);
    EXPECT_EQ(j["datasets"][0]["name"], "dataset");
    EXPECT_EQ(j["dtype"], "float16");
    EXPECT_EQ(j["shape"], (std::vector<int64_t>{768, 1024}));
  }
  const auto pickle =
      testing::RealDataDir() / "megadepth/scene_info/0015_0.1_0.3.npz";
  if (std::filesystem::exists(pickle)) {
    testing::ExpectFileError([&] { InfoFile(pickle); },
                             "0015_0.1_0.3.npz",
                             "unrecognised file format");
  }
}

}  // namespace
}  // namespace panconvert
