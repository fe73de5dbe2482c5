// The corrupt-input suite: for every registered format, a valid file is
// generated in the test and then damaged (truncated at several offsets, wrong
// magic, garbage, empty); the damaged files are read through InfoFile() with
// the format forced. Binary formats must throw FileError naming the file for
// every truncation; text formats may parse a prefix that happens to be valid,
// but must never throw anything other than FileError. Missing files and
// directories are checked for every format.

#include "formats/camera_text.h"
#include "formats/colmap_model.h"
#include "formats/exr.h"
#include "formats/flo.h"
#include "formats/format_registry.h"
#include "formats/hdf5_dataset.h"
#include "formats/image.h"
#include "formats/info.h"
#include "formats/json_metadata.h"
#include "formats/npy.h"
#include "formats/pfm.h"
#include "formats/png16.h"
#include "formats/sintel.h"
#include "formats/test_util.h"

#include <gtest/gtest.h>

#include <sstream>

namespace panconvert {
namespace {

struct Case {
  std::string format;
  std::string file_name;
  Bytes bytes;
  bool binary = true;  // every truncation must fail
};

FlowField SmallFlow() {
  FlowField f;
  f.flow = cv::Mat(6, 8, CV_32FC2, cv::Scalar(1.25, -2.5));
  f.valid = cv::Mat(6, 8, CV_8UC1, cv::Scalar(kValid));
  f.valid.at<uint8_t>(2, 3) = kInvalid;
  f.flow.at<cv::Vec2f>(2, 3) = cv::Vec2f(0, 0);
  return f;
}

Bytes Text(const std::string& s) { return Bytes(s.begin(), s.end()); }

std::vector<Case> AllCases(const std::filesystem::path& dir) {
  for (const char* sub :
       {"vkitti2", "dynamic_replica/depth", "dynamic_replica/flow"}) {
    std::filesystem::create_directories(dir / sub);
  }
  std::vector<Case> cases;
  const FlowField flow = SmallFlow();
  cases.push_back({"flo", "a.flo", EncodeFlo(flow)});
  cases.push_back({"pfm", "a.pfm", EncodePfm(flow.flow)});
  Array array = ArrayFromMat(flow.flow);
  cases.push_back({"npy", "a.npy", EncodeNpy(array)});
  WriteHdf5Dataset(dir / "seed.h5", "dataset", array, 4);
  cases.push_back({"hdf5", "a.h5", ReadFileBytes(dir / "seed.h5")});
  cases.push_back({"kitti_flow_png", "k.png", EncodeKittiFlowPng(flow)});
  cases.push_back({"vkitti2_flow_png",
                   "vkitti2/flow_00000.png",
                   EncodeVkitti2FlowPng(flow)});
  cv::Mat disparity(6, 8, CV_16UC1, cv::Scalar(5000));
  cases.push_back({"kitti_disparity_png", "d.png", EncodePng(disparity)});
  cases.push_back(
      {"crestereo_disparity_png", "x.disp.png", EncodePng(disparity)});
  cases.push_back(
      {"vkitti2_depth_png", "vkitti2/depth_00000.png", EncodePng(disparity)});
  cases.push_back(
      {"fallingthings_depth_png", "x.depth.png", EncodePng(disparity)});
  cases.push_back(
      {"dynamic_replica_depth_png",
       "dynamic_replica/depth/0001.png",
       EncodeDynamicReplicaDepthPng(cv::Mat(6, 8, CV_32FC1, cv::Scalar(2.0)))});
  cases.push_back({"dynamic_replica_flow_png",
                   "dynamic_replica/flow/0001.png",
                   EncodeDynamicReplicaFlowPng(flow.flow)});
  cv::Mat color(16, 16, CV_8UC3, cv::Scalar(10, 200, 30));
  std::filesystem::create_directories(dir / "disparities");
  cases.push_back(
      {"sintel_disparity_png", "disparities/frame_0001.png", EncodePng(color)});
  cases.push_back({"image", "a.png", EncodePng(color)});
  cases.push_back({"image", "a.ppm", EncodePnm(color)});
  cases.push_back({"sintel_dpt",
                   "a.dpt",
                   EncodeSintelDepth(cv::Mat(3, 4, CV_32FC1, cv::Scalar(1)))});
  cases.push_back({"sintel_cam", "a.cam", EncodeSintelCamera(SintelCamera{})});
  cases.push_back(
      {"middlebury_calib",
       "calib.txt",
       Text("cam0=[1 0 2; 0 1 3; 0 0 1]\ncam1=[1 0 2; 0 1 3; 0 0 1]\ndoffs=0\n"
            "baseline=100\nwidth=8\nheight=6\nndisp=10\n"),
       false});
  cases.push_back({"tartanair_pose",
                   "pose_left.txt",
                   Text("1 2 3 0 0 0 1\n4 5 6 0 0 1 0\n"),
                   false});
  cases.push_back({"vkitti2_intrinsic",
                   "intrinsic.txt",
                   Text("frame cameraID K[0,0] K[1,1] K[0,2] K[1,2]\n0 0 "
                        "725.0087 725.0087 620.5 187\n"),
                   false});
  cases.push_back({"fallingthings_camera_settings",
                   "_camera_settings.json",
                   Text("{\"camera_settings\": [{\"name\": \"L\", "
                        "\"intrinsic_settings\": {\"fx\": 1, "
                        "\"fy\": 1, \"cx\": 2, \"cy\": 3}, "
                        "\"captured_image_size\": {\"width\": 8, "
                        "\"height\": 6}}]}"),
                   false});
  cases.push_back({"kubric_data_ranges",
                   "data_ranges.json",
                   Text("{\"forward_flow\": {\"min\": -1, \"max\": 1}}"),
                   false});
  std::vector<ColmapCamera> cams = {{1, "PINHOLE", 64, 48, {50, 50, 32, 24}}};
  ColmapImage im;
  im.image_id = 2;
  im.camera_id = 1;
  im.name = "a.jpg";
  im.points2D = {Vector2d(1, 2)};
  im.point3D_ids = {5};
  ColmapPoint3D pt;
  pt.point3D_id = 5;
  pt.track = {{2, 0}};
  cases.push_back(
      {"colmap_cameras", "cameras.bin", EncodeColmapCamerasBinary(cams)});
  cases.push_back(
      {"colmap_images", "images.bin", EncodeColmapImagesBinary({im})});
  cases.push_back(
      {"colmap_points3d", "points3D.bin", EncodeColmapPoints3DBinary({pt})});
  ExrImage exr;
  exr.width = 8;
  exr.height = 6;
  exr.channels = {
      {"Y", ExrPixelType::kHalf, cv::Mat(6, 8, CV_32FC1, cv::Scalar(0.5))}};
  cases.push_back({"exr", "a.exr", EncodeExr(exr)});
  std::ostringstream text;
  WriteColmapImagesText(text, {im});
  cases.push_back({"colmap_images", "images.txt", Text(text.str()), false});
  return cases;
}

// Runs InfoFile and classifies the outcome; fails the test on any exception
// that is not a FileError naming the file.
bool ReadsOk(const std::filesystem::path& path, const std::string& format) {
  try {
    InfoFile(path, format);
    return true;
  } catch (const FileError& e) {
    EXPECT_NE(std::string(e.what()).find(path.filename().string()),
              std::string::npos)
        << e.what();
    EXPECT_FALSE(e.reason().empty());
    return false;
  } catch (const std::exception& e) {
    ADD_FAILURE() << format << " " << path
                  << ": non-FileError exception: " << e.what();
    return false;
  }
}

TEST(CorruptInput, ValidSeedsRead) {
  const auto dir = testing::TestDir();
  for (const Case& c : AllCases(dir)) {
    const auto path = dir / c.file_name;
    WriteFileBytes(path, c.bytes);
    EXPECT_TRUE(ReadsOk(path, c.format)) << c.format;
    // Detection finds the same format from the name and signature.
    EXPECT_EQ(DetectFormat(path).name, c.format) << c.file_name;
  }
}

TEST(CorruptInput, TruncatedAtSeveralOffsets) {
  const auto dir = testing::TestDir();
  for (const Case& c : AllCases(dir)) {
    const size_t n = c.bytes.size();
    for (size_t cut : {size_t{0},
                       size_t{1},
                       size_t{2},
                       size_t{4},
                       size_t{8},
                       size_t{12},
                       size_t{16},
                       size_t{33},
                       n / 3,
                       n / 2,
                       n - 8,
                       n - 1}) {
      if (cut >= n) continue;
      const auto path = dir / c.file_name;
      WriteFileBytes(path, ByteSpan(c.bytes).first(cut));
      const bool ok = ReadsOk(path, c.format);
      if (c.binary) {
        EXPECT_FALSE(ok) << c.format << " truncated to " << cut << " of " << n;
      }
    }
  }
}

TEST(CorruptInput, WrongMagicAndGarbage) {
  const auto dir = testing::TestDir();
  for (const Case& c : AllCases(dir)) {
    if (!c.binary) continue;
    const auto path = dir / c.file_name;
    Bytes magic = c.bytes;
    magic[0] ^= 0x5a;
    magic[1] ^= 0x21;
    WriteFileBytes(path, magic);
    EXPECT_FALSE(ReadsOk(path, c.format)) << c.format;
    Bytes garbage(c.bytes.size());
    for (size_t i = 0; i < garbage.size(); ++i)
      garbage[i] = static_cast<uint8_t>(i * 131 + 7);
    WriteFileBytes(path, garbage);
    EXPECT_FALSE(ReadsOk(path, c.format)) << c.format;
  }
}

TEST(CorruptInput, BitFlipsNeverCrash) {
  const auto dir = testing::TestDir();
  for (const Case& c : AllCases(dir)) {
    const auto path = dir / c.file_name;
    for (size_t i = 0; i < std::min<size_t>(c.bytes.size(), 64); ++i) {
      Bytes flipped = c.bytes;
      flipped[i] ^= static_cast<uint8_t>(1u << (i % 8));
      WriteFileBytes(path, flipped);
      ReadsOk(path, c.format);  // either outcome; only FileError allowed
    }
  }
}

TEST(CorruptInput, MissingFileAndDirectoryForEveryFormat) {
  const auto dir = testing::TestDir();
  for (const FormatEntry& e : FormatRegistry()) {
    testing::ExpectFileError(
        [&] { InfoFile(dir / "nothing_here.bin", e.name); },
        "nothing_here.bin",
        "no such file");
    testing::ExpectFileError([&] { InfoFile(dir, e.name); },
                             dir.filename().string(),
                             "is a directory");
    testing::ExpectFileError([&] { e.info(dir / "nothing_here.bin"); },
                             "nothing_here.bin",
                             "no such file");
  }
  WriteFileBytes(dir / "empty.flo", Bytes{});
  testing::ExpectFileError(
      [&] { InfoFile(dir / "empty.flo"); }, "empty.flo", "empty file");
  testing::ExpectFileError(
      [&] { InfoFile(dir / "empty.flo", "no_such_format"); },
      "empty.flo",
      "unknown format 'no_such_format'");
}

TEST(CorruptInput, SwappedEndiannessAndAbsurdSizes) {
  const auto dir = testing::TestDir();
  // .flo / .dpt: byte-reversed tag; PFM: huge dimensions; npy: absurd shape.
  Bytes flo = EncodeFlo(SmallFlow());
  std::reverse(flo.begin(), flo.begin() + 4);
  WriteFileBytes(dir / "s.flo", flo);
  testing::ExpectFileError(
      [&] { InfoFile(dir / "s.flo", "flo"); }, "s.flo", "byte order");
  WriteFileBytes(dir / "h.pfm", Text("PF\n32768 32768\n-1\n0000"));
  testing::ExpectFileError(
      [&] { InfoFile(dir / "h.pfm"); }, "h.pfm", "truncated");
  WriteFileBytes(
      dir / "h.npy",
      EncodeNpy(ArrayFromMat(cv::Mat(1, 1, CV_32FC1, cv::Scalar(0)))));
  Bytes npy = ReadFileBytes(dir / "h.npy");
  const size_t header_len = npy[8] | (npy[9] << 8);
  const std::string header(npy.begin() + 10, npy.begin() + 10 + header_len);
  std::string patched = header;
  patched.replace(patched.find("(1, 1)"), 6, "(9999999999, 99)");
  patched.resize(header.size(), ' ');
  patched.back() = '\n';
  std::copy(patched.begin(), patched.end(), npy.begin() + 10);
  WriteFileBytes(dir / "h.npy", npy);
  testing::ExpectFileError(
      [&] { InfoFile(dir / "h.npy"); }, "h.npy", "9999999999x99");
  // Wrong dtype for the reader: an 8-bit PNG given to a 16-bit reader.
  WriteFileBytes(dir / "eight.png",
                 EncodePng(cv::Mat(4, 4, CV_8UC1, cv::Scalar(3))));
  testing::ExpectFileError(
      [&] { InfoFile(dir / "eight.png", "kitti_disparity_png"); },
      "eight.png",
      "must be a 16-bit 1-channel PNG");
  Array ints = ArrayFromMat(cv::Mat(4, 4, CV_32SC1, cv::Scalar(3)));
  WriteHdf5Dataset(dir / "i.hdf5", "dataset", ints);
  testing::ExpectFileError(
      [&] { ReadHypersimDepth(dir / "i.hdf5"); }, "i.hdf5", "expected float16");
}

}  // namespace
}  // namespace panconvert
