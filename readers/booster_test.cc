#include "readers/booster.h"

#include "formats/array.h"
#include "formats/npy.h"
#include "formats/test_util.h"
#include "readers/reader_test_util.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <gtest/gtest.h>
#include <opencv2/core/persistence.hpp>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using testing::ExpectFileError;
using testing::TestDir;

constexpr uint64_t kSeed = 8;

constexpr testing::ReaderOpener Open(&BoosterReader);

// Synth (2 scenes x 2 illuminations).
fs::path SynthRoot() {
  return testing::CopyOfSynthTree(
      BoosterReader(), TestDir() / "booster", kSeed, 3);
}

// An independent .npy parse: version 1.0, '<f4', C order, 2-D (what numpy
// writes for a float32 disparity).
cv::Mat ParseNpyFloat32(const fs::path& path) {
  const Bytes bytes = ReadFileBytes(path);
  if (bytes.size() < 10 || std::memcmp(bytes.data(), "\x93NUMPY\x01\x00", 8))
    return {};
  const size_t header = bytes[8] | (bytes[9] << 8);
  if (bytes.size() < 10 + header) return {};
  const std::string dict(bytes.begin() + 10, bytes.begin() + 10 + header);
  if (dict.find("'descr': '<f4'") == std::string::npos ||
      dict.find("'fortran_order': False") == std::string::npos)
    return {};
  int rows = 0, cols = 0;
  if (std::sscanf(dict.c_str() + dict.find("'shape': (") + 10,
                  "%d, %d",
                  &rows,
                  &cols) != 2)
    return {};
  cv::Mat out(rows, cols, CV_32FC1);
  if (bytes.size() != 10 + header + out.total() * 4) return {};
  std::memcpy(out.data, bytes.data() + 10 + header, out.total() * 4);
  return out;
}

StereoRig SynthRig(int scene) {
  return {PinholeCamera::SquarePixels(64, 48, 60.0, 31.5, 23.5),
          SynthTrajectory(kSeed, scene, 1)[0],
          0.08};
}

// Synth (2 scenes x 2 illuminations): 8 samples (l2r and r2l per image
// pair). Flow = -d (left) / +d (right) of the stored .npy parsed here, bit
// for bit, valid iff d > 0; exact geometry within float32 rounding (1e-4 px);
// both illuminations share the one GT; images kept as shipped.
TEST(Booster, SynthConvertsToTheStoredAndTheExactDisparity) {
  const fs::path root = SynthRoot();
  const auto source = Open(root);
  ASSERT_EQ(source->NumSamples(), 8u);
  const Scene scene = MakeSynthScene(kSeed);
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    const Sample sample = source->Convert(i);
    const PlannedSample planned = source->Describe(i);
    const int scene_index = static_cast<int>(i / 4);
    const int k = static_cast<int>(i / 2) % 2;
    const bool left = i % 2 == 0;
    const std::string stem =
        "booster_synth" + std::to_string(scene_index) + "_" + std::to_string(k);
    EXPECT_EQ(planned.key, stem + (left ? "_l2r" : "_r2l"));
    EXPECT_EQ(sample.meta["reverse_key"], stem + (left ? "_r2l" : "_l2r"));
    EXPECT_EQ(sample.meta["illumination"], k);
    EXPECT_EQ(sample.meta["scene"], "Synth" + std::to_string(scene_index));
    EXPECT_EQ(planned.source_paths[0],
              "train/balanced/Synth" + std::to_string(scene_index) +
                  (left ? "/camera_00/im" : "/camera_02/im") +
                  std::to_string(k) + ".png");
    EXPECT_EQ(sample.image0, ReadFileBytes(root / planned.source_paths[0]));
    EXPECT_EQ(sample.image1, ReadFileBytes(root / planned.source_paths[1]));
    EXPECT_EQ(sample.meta["baseline"], 0.08);
    EXPECT_EQ(sample.meta["focal_px"], 60.0);
    EXPECT_EQ(sample.meta["K1"][0][2], 31.5);
    EXPECT_FALSE(sample.meta.contains("K1_source"));
    EXPECT_EQ(sample.meta["T_10"][0][3], left ? -0.08 : 0.08);

    const cv::Mat stored = ParseNpyFloat32(root / planned.source_paths[2]);
    ASSERT_EQ(stored.size(), sample.flow.flow.size());
    const StereoResult exact = StereoDisparity(
        scene,
        SynthRig(scene_index),
        left ? StereoReference::kLeft : StereoReference::kRight);
    const testing::DisparityAgreement agreement =
        testing::CompareWithStoredDisparity(
            sample.flow, stored, exact.correspondence.flow, left, [](float d) {
              return std::isfinite(d) && d > 0.0f && d < 1000.0f;
            });
    EXPECT_EQ(agreement.mismatches, 0) << planned.key;
    EXPECT_GT(agreement.valid, stored.rows * stored.cols * 8 / 10)
        << planned.key;
    EXPECT_LE(agreement.max_exact_error, 1e-4) << planned.key;
    if (left) {
      EXPECT_EQ(sample.meta["nonoccluded_pixels"],
                cv::countNonZero(exact.valid));
    } else {
      EXPECT_FALSE(sample.meta.contains("nonoccluded_pixels"));
    }
  }
  // Both illuminations carry the same flow.
  EXPECT_EQ(cv::norm(source->Convert(0).flow.flow,
                     source->Convert(2).flow.flow,
                     cv::NORM_INF),
            0.0);
}

TEST(Booster, OptionsAndBadInput) {
  const fs::path root = SynthRoot();
  EXPECT_EQ(Open(root, testing::Choices().Camera("left"))->NumSamples(), 4u);
  EXPECT_EQ(Open(root, testing::Choices().Camera("right"))->NumSamples(), 4u);
  testing::ExpectLimitKeepsTheFirst(BoosterReader(), root, 3);
  // The test split ships without ground truth: not offered.
  EXPECT_THROW(Open(root, testing::Choices().Split("test")),
               std::invalid_argument);

  // Without disp_02.npy: l2r only, no reverse key.
  const fs::path scene = root / "train/balanced/Synth0";
  fs::remove(scene / "disp_02.npy");
  const auto fewer = Open(root);
  ASSERT_EQ(fewer->NumSamples(), 6u);
  EXPECT_EQ(fewer->Describe(0).key, "booster_synth0_0_l2r");
  EXPECT_FALSE(fewer->Convert(0).meta.contains("reverse_key"));
  EXPECT_EQ(fewer->Describe(1).key, "booster_synth0_1_l2r");

  // Calibration: a missing node and a file that is not FileStorage.
  const fs::path xml = scene / "calib_00-02.xml";
  const Bytes original = ReadFileBytes(xml);
  {
    cv::FileStorage storage(xml.string(), cv::FileStorage::WRITE);
    storage << "baselineLR" << 80.0;
  }
  ExpectFileError(
      [&] { fewer->Convert(0); }, "calib_00-02.xml", "no node 'proj_matL'");
  {
    cv::FileStorage storage(xml.string(), cv::FileStorage::WRITE);
    storage << "proj_matL" << cv::Mat::eye(3, 4, CV_64F);
  }
  ExpectFileError(
      [&] { fewer->Convert(0); }, "calib_00-02.xml", "no node 'baselineLR'");
  {
    std::ofstream out(xml);
    out << "<?xml version=\"1.0\"?>\n<opencv_storage>\n<proj_matL";
  }
  ExpectFileError([&] { fewer->Convert(0); }, "calib_00-02.xml", "");
  WriteFileBytes(xml, original);
  // Without proj_matR K1 falls back to proj_matL and says so.
  {
    cv::FileStorage storage(xml.string(), cv::FileStorage::WRITE);
    storage << "proj_matL" << cv::Mat::eye(3, 4, CV_64F);
    storage << "baselineLR" << 80.0;
  }
  EXPECT_TRUE(fewer->Convert(0).meta.contains("K1_source"));
  WriteFileBytes(xml, original);

  // Truncated disparity, an integer array, a missing image.
  const fs::path npy = scene / "disp_00.npy";
  const Bytes npy_bytes = ReadFileBytes(npy);
  Bytes bytes = npy_bytes;
  bytes.resize(bytes.size() / 2);
  WriteFileBytes(npy, bytes);
  ExpectFileError([&] { fewer->Convert(0); }, "disp_00.npy", "");
  cv::Mat ints(48, 64, CV_16UC1, cv::Scalar(3));
  WriteNpy(npy, ArrayFromMat(ints));
  ExpectFileError([&] { fewer->Convert(0); }, "disp_00.npy", "uint16");
  WriteFileBytes(npy, npy_bytes);
  EXPECT_NO_THROW(fewer->Convert(0));
  // A frame missing from one camera: its pair stays enumerated (found by
  // the other camera's frame), each sample that reads it a FileError naming
  // it.
  // l2r of im1 (Synth0 has no disp_02.npy).
  EXPECT_EQ(
      testing::ExpectRemovedFileRejectsItsReaders(
          BoosterReader(), root, "train/balanced/Synth0/camera_02/im1.png"),
      1u);
  fs::create_directories(root / "empty");
  ExpectFileError([&] { Open(root / "empty"); }, "empty", "train/balanced/");
  fs::create_directories(root / "empty/train/balanced/Scene");
  ExpectFileError(
      [&] { Open(root / "empty"); }, "balanced", "holds no <scene>");
}

}  // namespace
}  // namespace panconvert
