#include "readers/crestereo.h"

#include "formats/image.h"
#include "formats/shard_reader.h"
#include "formats/test_util.h"
#include "readers/reader_test_util.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <fstream>
#include <malloc.h>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using testing::Choices;
using testing::ExpectFileError;
using testing::TestDir;

constexpr testing::ReaderOpener Open(&CreStereoReader);

// `pairs` pairs, pair i in subset i % 4 (tree, shapenet, reflective, hole).
fs::path SynthRoot(int pairs) {
  return testing::CopyOfSynthTree(
      CreStereoReader(), TestDir() / "stereo_trainset" / "crestereo", 3, pairs);
}

// The generator's rig (crestereo.cc): 640x360, f = 560, centred, 0.25 m.
StereoRig SynthRig(int pair) {
  return {PinholeCamera::SquarePixels(640, 360, 560.0, 319.5, 179.5),
          SynthTrajectory(3, pair, 1)[0],
          0.25};
}

TEST(CreStereo, SynthConvertsToTheStoredAndTheExactDisparity) {
  const fs::path root = SynthRoot(4);
  const auto source = Open(root);
  ASSERT_EQ(source->NumSamples(), 8u);
  const Scene scene = MakeSynthScene(3);
  const char* subsets[] = {"tree", "shapenet", "reflective", "hole"};
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    const Sample sample = source->Convert(i);
    const PlannedSample planned = source->Describe(i);
    const bool left = i % 2 == 0;  // l2r before r2l for each prefix
    const int pair = static_cast<int>(i / 2);
    EXPECT_EQ(sample.meta["subset"], subsets[pair]);
    EXPECT_EQ(sample.meta["reference"], left ? "left" : "right");
    EXPECT_EQ(sample.image0_ext, "jpg");
    EXPECT_EQ(sample.image0, ReadFileBytes(root / planned.source_paths[0]))
        << "JPEG bytes are kept as shipped";
    // Stored values by an independent decode: d = raw / 32, 0 = invalid.
    const cv::Mat raw = cv::imread((root / planned.source_paths[2]).string(),
                                   cv::IMREAD_UNCHANGED);
    ASSERT_EQ(raw.type(), CV_16UC1);
    ASSERT_EQ(raw.size(), sample.flow.flow.size());
    // Exact geometry, before the 1/32 px quantisation.
    const StereoResult exact = StereoDisparity(
        scene,
        SynthRig(pair),
        left ? StereoReference::kLeft : StereoReference::kRight);
    double max_stored = 0.0, max_exact = 0.0, max_v = 0.0, max_d = 0.0;
    int valid = 0, disagree = 0;
    for (int y = 0; y < raw.rows; ++y) {
      for (int x = 0; x < raw.cols; ++x) {
        const uint16_t code = raw.at<uint16_t>(y, x);
        const bool ok = sample.flow.valid.at<uint8_t>(y, x) == kValid;
        if (ok != (code > 0)) ++disagree;
        const bool defined =
            testing::HitsSurface(exact.correspondence.status.at<uint8_t>(y, x));
        if (ok != defined) ++disagree;
        if (!ok) continue;
        ++valid;
        const cv::Vec2f f = sample.flow.flow.at<cv::Vec2f>(y, x);
        const double d = code / 32.0;
        const double expected_u = left ? -d : d;
        max_stored = std::max(max_stored, std::abs(f[0] - expected_u));
        max_v = std::max(max_v, double(std::abs(f[1])));
        max_exact = std::max(
            max_exact,
            std::abs(f[0] - exact.correspondence.flow.at<cv::Vec2d>(y, x)[0]));
        max_d = std::max(max_d, d);
      }
    }
    EXPECT_EQ(disagree, 0)
        << "valid iff raw > 0 iff the point lies in front of the other view";
    EXPECT_GT(valid, raw.rows * raw.cols * 9 / 10);
    EXPECT_LE(max_stored, 1e-4) << "against the stored values";
    EXPECT_EQ(max_v, 0.0);
    // Rounding to 1/32 px moves d by at most 1/64 px (+ float32 of d).
    EXPECT_LE(max_exact, 1.0 / 64.0 + 1e-5) << "quantisation bound";
    EXPECT_GT(max_d, 10.0) << "disparities should be sizeable";
  }
}

TEST(CreStereo, EnumeratesSubsetsCamerasAndKeys) {
  // Five pairs: one per subset plus a second tree pair whose prefix sorts
  // first, all copies of one synth pair (enumeration reads no pixels).
  const fs::path root = SynthRoot(1);
  for (const fs::path& file : ListDirectory(root / "tree")) {
    const std::string name = file.filename().string();
    for (const char* subset : {"shapenet", "reflective", "hole"}) {
      fs::create_directories(root / subset);
      fs::copy_file(file, root / subset / name);
    }
    fs::copy_file(
        file,
        root / "tree" /
            ("00000000-0000-0000-0000-000000000000" + name.substr(36)));
  }
  const auto all = Open(root);
  ASSERT_EQ(all->NumSamples(), 10u);
  // Subsets in the authors' order, prefixes sorted within a subset.
  EXPECT_EQ(all->Describe(0).group, "tree");
  EXPECT_EQ(all->Describe(4).group, "shapenet");
  EXPECT_EQ(all->Describe(9).group, "hole");
  const PlannedSample first = all->Describe(0);
  EXPECT_EQ(first.task, TaskKind::kStereo);
  ASSERT_EQ(first.key.size(), std::string("crestereo_tree_").size() + 36 + 4);
  EXPECT_EQ(first.key.substr(0, 15), "crestereo_tree_");
  EXPECT_EQ(first.key.substr(first.key.size() - 4), "_l2r");
  EXPECT_EQ(first.source_paths[0].substr(0, 5), "tree/");
  EXPECT_EQ(first.source_paths[2].substr(first.source_paths[2].size() - 14),
            "_left.disp.png");
  const Sample s0 = all->Convert(0), s1 = all->Convert(1);
  EXPECT_EQ(s0.meta["reverse_key"], s1.key);
  EXPECT_EQ(s1.meta["reverse_key"], s0.key);
  EXPECT_EQ(s1.meta["sources"][2].get<std::string>().substr(
                s1.meta["sources"][2].get<std::string>().size() - 15),
            "_right.disp.png");

  EXPECT_EQ(Open(root, Choices().Split("tree"))->NumSamples(), 4u);
  EXPECT_EQ(Open(root, Choices().Split("hole"))->NumSamples(), 2u);
  EXPECT_EQ(Open(root, Choices().Camera("right"))->NumSamples(), 5u);
  EXPECT_EQ(Open(root, Choices().Split("tree").Camera("left"))->NumSamples(),
            2u);
  EXPECT_EQ(Open(root, Choices().Camera("right"))->Describe(0).key,
            all->Describe(1).key);
  // The stereo_trainset folder above works too.
  const auto parent = Open(root.parent_path());
  ASSERT_EQ(parent->NumSamples(), 10u);
  EXPECT_EQ(parent->Describe(0).source_paths[0].substr(0, 15),
            "crestereo/tree/");

  testing::ExpectLimitKeepsTheFirst(CreStereoReader(), root, 3);
  testing::ExpectTasksBesideEmittedRejected(CreStereoReader(), root);
  // One pass: Sintel's pass names are not CREStereo's.
  EXPECT_THROW(Open(root, Choices().Pass("final")), std::invalid_argument);
  fs::remove_all(root / "hole");
  ExpectFileError([&] { Open(root, Choices().Split("hole")); },
                  root.string(),
                  "for --split hole");
}

TEST(CreStereo, BadInputNamesTheFile) {
  const fs::path dir = TestDir();
  ExpectFileError([&] { Open(dir); }, dir.string(), "not a CREStereo root");
  fs::create_directories(dir / "tree");
  ExpectFileError([&] { Open(dir); }, dir.string(), "CREStereo layout");

  const fs::path root = SynthRoot(1);
  const auto source = Open(root);
  ASSERT_EQ(source->NumSamples(), 2u);
  const fs::path left_disp = root / source->Describe(0).source_paths[2];
  Bytes bytes = ReadFileBytes(left_disp);
  bytes.resize(bytes.size() - 30);
  WriteFileBytes(left_disp, bytes);
  ExpectFileError(
      [&] { source->Convert(0); }, left_disp.filename().string(), "");
  // An 8-bit PNG where the uint16 disparity belongs.
  WriteFileBytes(left_disp,
                 EncodePng(cv::Mat(360, 640, CV_8UC1, cv::Scalar(64))));
  ExpectFileError(
      [&] { source->Convert(0); }, left_disp.filename().string(), "");
  // A missing right image.
  fs::remove(root / source->Describe(1).source_paths[0]);
  ExpectFileError([&] { source->Convert(1); }, "_right.jpg", "");
  // A disparity of another size than the images: a SampleError.
  const fs::path right_disp = root / source->Describe(1).source_paths[2];
  const fs::path right_image = root / source->Describe(0).source_paths[1];
  WriteFileBytes(right_image,
                 ReadFileBytes(root / source->Describe(0).source_paths[0]));
  WriteFileBytes(right_disp,
                 EncodePng(cv::Mat(36, 64, CV_16UC1, cv::Scalar(64))));
  EXPECT_THROW(source->Convert(1), SampleError);
}

// A pair is found by any of its files: without its left image both its
// samples are still enumerated and are rejects naming the missing file.
TEST(CreStereo, MissingLeftImageIsRejectNamingIt) {
  const fs::path root = SynthRoot(1);
  const std::string left = Open(root)->Describe(0).source_paths[0];
  ASSERT_NE(left.find("_left.jpg"), std::string::npos) << left;
  EXPECT_EQ(testing::ExpectRemovedFileRejectsItsReaders(
                CreStereoReader(), root, left),
            2u);
}

TEST(CreStereo, PipelineWritesReadableShards) {
  const fs::path root = SynthRoot(2);
  const auto source = Open(root);
  const fs::path out = root.parent_path() / "shards";
  ASSERT_EQ(source->NumSamples(), 4u);
  const PipelineSummary summary = testing::ConvertAndReadBack(*source, out);
  EXPECT_EQ(summary.shards, 2u) << "subsets never share a shard";
  EXPECT_EQ(OpenShard(out / "shard-000001.tar")->size(), 2u);
  const Sample second = source->Convert(3);
  EXPECT_EQ(second.image0_ext, "jpg");
  EXPECT_EQ(second.meta["subset"], "shapenet");
  EXPECT_EQ(second.meta["reference"], "right");
}

// A reader holds its entry list for the whole run, so what an entry costs
// is what a conversion's memory grows by per sample (DESIGN: bounded
// memory). Paths of a real tree's depth; with std::filesystem::path members
// an entry took ~3 KB, with SourcePath ~1 KB.
TEST(CreStereo, EntriesHoldLittleMemoryPerSample) {
#if defined(__SANITIZE_ADDRESS__)
  GTEST_SKIP() << "the sanitizer's allocator does not report mallinfo2";
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
  GTEST_SKIP() << "the sanitizer's allocator does not report mallinfo2";
#endif
#endif
  const fs::path root = TestDir() / "crestereo_memory";
  const fs::path dir = root / "shapenet" / "part_0000";
  fs::create_directories(dir);
  constexpr int kLefts = 1000;
  for (int i = 0; i < kLefts; ++i) {
    char name[64];
    std::snprintf(name,
                  sizeof(name),
                  "%08x-1f2e-4d3c-8b4a-%012x_left.jpg",
                  0x9e3779b9u * static_cast<unsigned>(i + 1),
                  static_cast<unsigned>(i));
    std::ofstream(dir / name).put('\0');
  }
  const size_t before = mallinfo2().uordblks;
  const auto source = Open(root);
  const size_t after = mallinfo2().uordblks;
  ASSERT_EQ(source->NumSamples(), 2u * kLefts);
  const double per_sample =
      static_cast<double>(after - before) / source->NumSamples();
  EXPECT_LT(per_sample, 1500.0) << "heap bytes per enumerated sample";
}

}  // namespace
}  // namespace panconvert
