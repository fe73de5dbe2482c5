#include "readers/flyingchairs.h"

#include "formats/image.h"
#include "formats/test_util.h"
#include "readers/reader_test_util.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <cmath>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using testing::Choices;
using testing::ExpectFileError;
using testing::TestDir;

bool SameImage(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size() || a.type() != b.type()) return false;
  return cv::norm(a, b, cv::NORM_INF) == 0.0;
}

constexpr testing::ReaderOpener Open(&FlyingChairsReader);

// Synth writes 3 pairs (00001, 00002 train; 00003 val) by default.
fs::path SynthRoot(int frames = 3) {
  return testing::CopyOfSynthTree(
      FlyingChairsReader(), TestDir() / "FlyingChairs_release", 7, frames);
}

TEST(FlyingChairs, SynthConvertsToTheStoredAndTheExactFlow) {
  const fs::path root = SynthRoot();
  const auto source = Open(root);
  ASSERT_EQ(source->NumSamples(), 3u);
  // The generator's cameras (flyingchairs.cc): pinhole 512x384, f = 480,
  // centred; pair i moves along SynthTrajectory(seed, i, 2) with step 0.12
  // and 1.5 degrees of turn. The exact flow is recomputed here.
  const PinholeCamera pinhole =
      PinholeCamera::SquarePixels(512, 384, 480.0, 255.5, 191.5);
  SynthTrajectoryOptions motion;
  motion.step = 0.12;
  motion.turn_degrees = 1.5;
  const Scene scene = MakeSynthScene(7);
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    const Sample sample = source->Convert(i);
    const std::string number = "0000" + std::to_string(i + 1);
    EXPECT_EQ(sample.key, "flyingchairs_" + number + "_1_2");
    EXPECT_EQ(sample.meta["split"], i == 2 ? "val" : "train");
    EXPECT_EQ(sample.image0_ext, "ppm");
    EXPECT_EQ(sample.image1_ext, "ppm");
    EXPECT_EQ(sample.meta["image_source_format"], "ppm");
    EXPECT_EQ(sample.meta["images_reencoded"], false);
    // Images: the PPM files' bytes as they are.
    EXPECT_EQ(sample.image0,
              ReadFileBytes(root / "data" / (number + "_img1.ppm")));
    EXPECT_EQ(sample.image1,
              ReadFileBytes(root / "data" / (number + "_img2.ppm")));

    // Against the stored values (independent parse): bit-exact.
    const cv::Mat stored =
        testing::ParseFloIndependently(root / "data" / (number + "_flow.flo"));
    ASSERT_EQ(stored.size(), cv::Size(512, 384));
    // Against the exact geometry: float32 rounding of the flow only, i.e.
    // |f| 2^-24 <= 1e-5 px for |f| < 100 px.
    const std::vector<Rigid3d> poses = SynthTrajectory(7, int(i), 2, motion);
    const CorrespondenceResult exact =
        Correspondence(scene,
                       RayCastCamera(pinhole, poses[0]),
                       RayCastCamera(pinhole, poses[1]));
    double max_stored = 0.0, max_exact = 0.0, max_norm = 0.0;
    int valid = 0, disagree = 0;
    for (int y = 0; y < 384; ++y) {
      for (int x = 0; x < 512; ++x) {
        const bool defined =
            testing::HitsSurface(exact.status.at<uint8_t>(y, x));
        const bool ok = sample.flow.valid.at<uint8_t>(y, x) == kValid;
        if (ok != defined) ++disagree;
        if (!ok) continue;
        ++valid;
        const cv::Vec2f f = sample.flow.flow.at<cv::Vec2f>(y, x);
        const cv::Vec2f s = stored.at<cv::Vec2f>(y, x);
        const cv::Vec2d e = exact.flow.at<cv::Vec2d>(y, x);
        max_stored = std::max({max_stored,
                               double(std::abs(f[0] - s[0])),
                               double(std::abs(f[1] - s[1]))});
        max_exact =
            std::max({max_exact, std::abs(f[0] - e[0]), std::abs(f[1] - e[1])});
        max_norm = std::max(max_norm, std::hypot(e[0], e[1]));
      }
    }
    EXPECT_EQ(disagree, 0) << "validity: valid iff the point is in front of "
                              "camera 1 (dense flow)";
    EXPECT_GT(valid, 512 * 384 * 9 / 10);
    EXPECT_EQ(max_stored, 0.0);
    EXPECT_LE(max_exact, 1e-5) << "float32 rounding bound";
    EXPECT_GT(max_norm, 3.0) << "the pairs should move noticeably";
  }
}

TEST(FlyingChairs, EnumeratesSplitsLimitAndRootForms) {
  // Six pairs (copies of one synth pair; enumeration reads no pixels) with
  // the split of a 2 x 3 synth run: pairs 3 and 6 are val.
  const fs::path root = SynthRoot(1);
  for (int k = 2; k <= 6; ++k) {
    for (const char* suffix : {"_img1.ppm", "_img2.ppm", "_flow.flo"}) {
      fs::copy_file(root / "data" / (std::string("00001") + suffix),
                    root / "data" / ("0000" + std::to_string(k) + suffix));
    }
  }
  WriteFileBytes(root / "FlyingChairs_train_val.txt",
                 AsBytes("1\n1\n2\n1\n1\n2\n"));
  const auto all = Open(root);
  ASSERT_EQ(all->NumSamples(), 6u);
  // Train pairs first, then val (contiguous shard groups), each in order.
  EXPECT_EQ(all->Describe(3).key, "flyingchairs_00005_1_2");
  EXPECT_EQ(all->Describe(4).key, "flyingchairs_00003_1_2");
  EXPECT_EQ(all->Describe(4).group, "val");
  EXPECT_EQ(Open(root, Choices().Split("train"))->NumSamples(), 4u);
  const auto val = Open(root, Choices().Split("val"));
  ASSERT_EQ(val->NumSamples(), 2u);
  EXPECT_EQ(val->Describe(0).key, "flyingchairs_00003_1_2");
  EXPECT_EQ(val->Describe(1).key, "flyingchairs_00006_1_2");
  EXPECT_EQ(val->Describe(1).group, "val");
  EXPECT_EQ(val->Describe(1).source_paths,
            (std::vector<std::string>{"data/00006_img1.ppm",
                                      "data/00006_img2.ppm",
                                      "data/00006_flow.flo"}));
  EXPECT_EQ(val->ByteOptions()["split_file"], "FlyingChairs_train_val.txt");
  // The parent of FlyingChairs_release works too; paths stay root-relative.
  const auto parent = Open(root.parent_path());
  ASSERT_EQ(parent->NumSamples(), 6u);
  EXPECT_EQ(parent->Describe(0).source_paths[0],
            "FlyingChairs_release/data/00001_img1.ppm");

  testing::ExpectLimitKeepsTheFirst(FlyingChairsReader(), root, 2);
  testing::ExpectTasksBesideEmittedRejected(FlyingChairsReader(), root);
  // The authors split train / val only, and render one pass.
  EXPECT_THROW(Open(root, Choices().Split("test")), std::invalid_argument);
  EXPECT_THROW(Open(root, Choices().Pass("clean")), std::invalid_argument);

  // An explicit split file wins over the shipped one.
  ReaderOptions options;
  options.root = root;
  const fs::path other = root.parent_path() / "chairs_split.txt";
  WriteFileBytes(other, AsBytes("2 2 2 2 2 1\n"));
  options.split_file = other;
  options.split = "train";
  const auto train = FlyingChairsReader().Open(options);
  ASSERT_EQ(train->NumSamples(), 1u);
  EXPECT_EQ(train->Describe(0).key, "flyingchairs_00006_1_2");
  WriteFileBytes(other, AsBytes("1 1 1 1 1 1\n"));
  options.split = "val";
  ExpectFileError([&] { FlyingChairsReader().Open(options); },
                  "chairs_split.txt",
                  "lists no pair of data as --split val");
  options.split = "train";
  // Too short for pair 6: the file is named.
  WriteFileBytes(other, AsBytes("1 1 1\n"));
  ExpectFileError([&] { FlyingChairsReader().Open(options); },
                  "chairs_split.txt",
                  "holds 3 entries");
  WriteFileBytes(other, AsBytes("1 3 1 1 1 1\n"));
  ExpectFileError([&] { FlyingChairsReader().Open(options); },
                  "chairs_split.txt",
                  "entry 2 is '3'");

  // No split file anywhere: every pair, split "unsplit"; --split fails.
  fs::remove(root / "FlyingChairs_train_val.txt");
  const auto unsplit = Open(root);
  ASSERT_EQ(unsplit->NumSamples(), 6u);
  EXPECT_EQ(unsplit->Convert(0).meta["split"], "unsplit");
  EXPECT_EQ(unsplit->ByteOptions()["split_file"], "none");
  ExpectFileError([&] { Open(root, Choices().Split("train")); },
                  "FlyingChairs_train_val.txt",
                  "needs the authors' split file");
}

TEST(FlyingChairs, BadInputNamesTheFile) {
  const fs::path dir = TestDir();
  ExpectFileError([&] { Open(dir); }, dir.string(), "FlyingChairs layout");

  const fs::path root = SynthRoot(1);
  const fs::path flo = root / "data" / "00001_flow.flo";
  Bytes bytes = ReadFileBytes(flo);
  bytes.resize(bytes.size() / 2);
  WriteFileBytes(flo, bytes);
  const auto source = Open(root);
  ASSERT_EQ(source->NumSamples(), 1u);
  ExpectFileError([&] { source->Convert(0); }, "00001_flow.flo", "");
  // A missing image is a FileError too (the sample is rejected, not lost).
  fs::remove_all(root);
  testing::CopyOfSynthTree(FlyingChairsReader(), root, 7, 1);
  fs::remove(root / "data" / "00001_img2.ppm");
  ExpectFileError([&] { Open(root)->Convert(0); }, "00001_img2.ppm", "");
}

// Lays out one real pair under its release names and checks the converted
// flow bit-exactly against an independent parse, the images pixel-exactly.
void CheckRealPair(const fs::path& img1,
                   const fs::path& img2,
                   const fs::path& flo) {
  const fs::path root = TestDir() / "FlyingChairs_release";
  fs::create_directories(root / "data");
  fs::copy_file(img1, root / "data" / "00001_img1.ppm");
  fs::copy_file(img2, root / "data" / "00001_img2.ppm");
  fs::copy_file(flo, root / "data" / "00001_flow.flo");
  const auto source = Open(root);
  ASSERT_EQ(source->NumSamples(), 1u);
  const Sample sample = source->Convert(0);
  const cv::Mat expected = testing::ParseFloIndependently(flo);
  ASSERT_EQ(sample.flow.flow.size(), expected.size());
  EXPECT_EQ(cv::countNonZero(sample.flow.valid), int(expected.total()))
      << "FlyingChairs flow is dense";
  cv::Mat diff;
  cv::absdiff(sample.flow.flow.reshape(1), expected.reshape(1), diff);
  EXPECT_EQ(cv::norm(diff, cv::NORM_INF), 0.0);
  EXPECT_EQ(sample.image0, ReadFileBytes(img1));  // stored as they are
  EXPECT_EQ(sample.image1, ReadFileBytes(img2));
  EXPECT_TRUE(SameImage(testing::DecodeImageBytes(sample.image0),
                        cv::imread(img1.string(), cv::IMREAD_UNCHANGED)));
  EXPECT_TRUE(SameImage(testing::DecodeImageBytes(sample.image1),
                        cv::imread(img2.string(), cv::IMREAD_UNCHANGED)));

  // Through the pipeline and back.
  const fs::path out = root.parent_path() / "shards";
  testing::ConvertAndReadBack(*source, out, 1);
}

TEST(FlyingChairs, RealMmflowFixtureBitExact) {
  PANCONVERT_REAL_SAMPLE(dir, "flyingchairs_mmflow_fixture");
  CheckRealPair(
      dir / "00001_img1.ppm", dir / "00001_img2.ppm", dir / "00001_flow.flo");
}

TEST(FlyingChairs, RealFlownet2ExampleBitExact) {
  PANCONVERT_REAL_SAMPLE(dir, "flyingchairs");
  CheckRealPair(dir / "0000000-img0.ppm",
                dir / "0000000-img1.ppm",
                dir / "0000000-gt.flo");
}

TEST(FlyingChairs, PipelineWritesReadableShards) {
  const fs::path root = SynthRoot(2);
  const PipelineSummary summary =
      testing::ConvertAndReadBack(*Open(root), root.parent_path() / "shards");
  EXPECT_EQ(summary.written_samples, 2u);
}

}  // namespace
}  // namespace panconvert
