#include "readers/spring.h"

#include "formats/archive_writer.h"
#include "formats/array.h"
#include "formats/hdf5_dataset.h"
#include "formats/test_util.h"
#include "readers/reader_test_util.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <set>
#include <utility>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using testing::Choices;
using testing::ExpectFileError;
using testing::TestDir;

constexpr uint64_t kSeed = 4;
// The synth camera of spring.cc, restated (GT at twice this size).
constexpr int kWidth = 160, kHeight = 120;
constexpr double kFocal = 150.0, kCx = 79.5, kCy = 59.5;

constexpr testing::ReaderOpener Open(&SpringReader);

// Synth: 1 scene of `frames` frames.
fs::path SynthRoot(int frames = 3) {
  return testing::CopyOfSynthTree(
      SpringReader(), TestDir() / "spring", kSeed, frames);
}

bool HasPythonH5py() {
  return std::system("/usr/bin/python3 -c 'import h5py, numpy' 2>/dev/null") ==
         0;
}

// The authors' route, independently of our HDF5 reader: h5py reads each
// dataset and numpy takes [::2, ::2]; the float32 values come back raw, one
// "<file>.sub.raw" beside each file. One interpreter for all files.
bool AuthorsSubsample(const std::vector<std::pair<fs::path, std::string>>& gt) {
  std::string command =
      "/usr/bin/python3 -c \"import h5py, numpy as np, sys; a = sys.argv[1:]; "
      "[np.ascontiguousarray(h5py.File(a[i], 'r')[a[i + 1]][()][::2, ::2], "
      "dtype=np.float32).tofile(a[i] + '.sub.raw') for i in range(0, len(a), "
      "2)]\"";
  for (const auto& [file, dataset] : gt) {
    command += " '" + file.string() + "' " + dataset;
  }
  return std::system(command.c_str()) == 0;
}

cv::Mat ReadSubsample(const fs::path& file, int rows, int cols, int channels) {
  const fs::path raw = file.string() + ".sub.raw";
  const Bytes bytes = ReadFileBytes(raw);
  cv::Mat out(rows, cols, CV_32FC(channels));
  if (bytes.size() != out.total() * out.elemSize()) return {};
  std::memcpy(out.data, bytes.data(), bytes.size());
  fs::remove(raw);
  return out;
}

// The synth image rig (spring.cc) with both principal points moved by
// +0.25 px: its pixel (x, y) casts the ray of position (x - 0.25, y - 0.25)
// of the unshifted camera, i.e. the centre of GT pixel (2x, 2y), and the flow
// it measures is unchanged by the common shift. An independent route to the
// exact value at the GT pixel the authors sample.
StereoRig ShiftedImageRig(int frame) {
  return {PinholeCamera::SquarePixels(
              kWidth, kHeight, kFocal, kCx + 0.25, kCy + 0.25),
          SynthTrajectory(kSeed, 0, 3)[frame - 1],
          0.065};
}

// Pixels where a converted sample breaks the authors' rule applied to their
// [::2, ::2] subsample `stored` of the GT: stereo (-d, 0) / (+d, 0), valid
// iff finite, 0 <= d < 1000; flow copied, valid iff finite and |.| < 1000.
int SubsampleMismatches(const Sample& sample,
                        const cv::Mat& stored,
                        bool stereo,
                        bool left) {
  int mismatches = 0;
  for (int y = 0; y < kHeight; ++y) {
    for (int x = 0; x < kWidth; ++x) {
      const cv::Vec2f f = sample.flow.flow.at<cv::Vec2f>(y, x);
      const bool ok = sample.flow.valid.at<uint8_t>(y, x) == kValid;
      cv::Vec2f expected;
      bool expected_ok;
      if (stereo) {
        const float d = stored.at<float>(y, x);
        expected_ok = std::isfinite(d) && d >= 0.0f && d < 1000.0f;
        expected = cv::Vec2f(left ? -d : d, 0.0f);
      } else {
        expected = stored.at<cv::Vec2f>(y, x);
        expected_ok =
            std::isfinite(expected[0]) && std::isfinite(expected[1]) &&
            std::abs(expected[0]) < 1000.0f && std::abs(expected[1]) < 1000.0f;
      }
      if (ok != expected_ok) ++mismatches;
      if (ok && expected_ok && f != expected) ++mismatches;
    }
  }
  return mismatches;
}

// A converted sample against the exact flow of the shifted rigs: where the
// ray hits the scene the GT is dense, so every such pixel must be valid.
struct GeometryAgreement {
  double max_error = 0.0;  // over valid pixels whose ray hits
  int compared = 0;
  int hit_but_invalid = 0;
  int sky = 0;  // rays that hit nothing
};

GeometryAgreement CompareWithExactGeometry(const Sample& sample,
                                           const Scene& scene,
                                           bool stereo,
                                           bool left,
                                           int frame0,
                                           int frame1) {
  const StereoRig rig0 = ShiftedImageRig(frame0);
  const StereoRig rig1 = ShiftedImageRig(frame1);
  const CorrespondenceResult exact =
      stereo ? StereoDisparity(
                   scene,
                   rig0,
                   left ? StereoReference::kLeft : StereoReference::kRight)
                   .correspondence
             : Correspondence(scene,
                              left ? rig0.Left() : rig0.Right(),
                              left ? rig1.Left() : rig1.Right());
  GeometryAgreement agreement;
  for (int y = 0; y < kHeight; ++y) {
    for (int x = 0; x < kWidth; ++x) {
      const bool ok = sample.flow.valid.at<uint8_t>(y, x) == kValid;
      const uint8_t status = exact.status.at<uint8_t>(y, x);
      if (static_cast<CorrespondenceStatus>(status) ==
          CorrespondenceStatus::kNoDepth) {
        ++agreement.sky;
        if (stereo && ok) {
          // Sky: d = 0 stored, valid zero flow.
          EXPECT_EQ(sample.flow.flow.at<cv::Vec2f>(y, x)[0], 0.0f);
        }
      }
      if (!testing::HitsSurface(status)) continue;
      if (!ok) {
        ++agreement.hit_but_invalid;
        continue;
      }
      ++agreement.compared;
      const cv::Vec2f f = sample.flow.flow.at<cv::Vec2f>(y, x);
      const cv::Vec2d e = exact.flow.at<cv::Vec2d>(y, x);
      agreement.max_error = std::max(
          {agreement.max_error, std::abs(f[0] - e[0]), std::abs(f[1] - e[1])});
    }
  }
  return agreement;
}

// Synth (1 scene x 3 frames, 160x120 images, 320x240 GT): 8 flow + 6 stereo
// samples. Each converted field equals the authors' [::2, ::2] of the stored
// 2x GT bit for bit (h5py + numpy in a subprocess), sky (d = 0) included as
// valid zero flow; and it is within 1e-4 px of the exact flow of the point
// at the GT pixel's centre, image position (x - 0.25, y - 0.25), ray-cast at
// image resolution by the shifted rig above. Validity: every pixel whose ray
// hits the scene is valid (the GT is dense); flow sky pixels carry the
// rotation-only flow and are valid too.
TEST(Spring, SynthConvertsToTheAuthorsSubsampleAndTheExactGeometry) {
  const fs::path root = SynthRoot();
  const auto source = Open(root);
  ASSERT_EQ(source->NumSamples(), 14u);
  bool python = HasPythonH5py();
  if (!python)
    std::printf("no /usr/bin/python3 with h5py: bit check skipped\n");
  if (python) {
    std::vector<std::pair<fs::path, std::string>> gt;
    for (size_t i = 0; i < source->NumSamples(); ++i) {
      const PlannedSample p = source->Describe(i);
      gt.emplace_back(root / p.source_paths[2],
                      p.task == TaskKind::kStereo ? "disparity" : "flow");
    }
    python = AuthorsSubsample(gt);
    EXPECT_TRUE(python) << "h5py subsample failed";
  }
  const Scene scene = MakeSynthScene(kSeed);
  int flow_samples = 0, stereo_samples = 0;
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    const Sample sample = source->Convert(i);
    const PlannedSample planned = source->Describe(i);
    const bool stereo = planned.task == TaskKind::kStereo;
    (stereo ? stereo_samples : flow_samples)++;
    const int frame0 = sample.meta["frame0"], frame1 = sample.meta["frame1"];
    const bool left = sample.meta["camera"] == "left";
    EXPECT_EQ(sample.meta["split"], "train");
    EXPECT_EQ(sample.meta["K0"][0][0], kFocal);
    EXPECT_EQ(sample.meta["K0"][0][2], kCx);
    EXPECT_EQ(sample.image0, ReadFileBytes(root / planned.source_paths[0]));
    EXPECT_EQ(sample.image1, ReadFileBytes(root / planned.source_paths[1]));
    const cv::Size size = sample.flow.flow.size();
    ASSERT_EQ(size, cv::Size(kWidth, kHeight));

    if (python) {
      const cv::Mat stored = ReadSubsample(
          root / planned.source_paths[2], kHeight, kWidth, stereo ? 1 : 2);
      ASSERT_FALSE(stored.empty()) << planned.source_paths[2];
      const int mismatches = SubsampleMismatches(sample, stored, stereo, left);
      EXPECT_EQ(mismatches, 0) << planned.key;
    }

    // Exact geometry at the centre of GT pixel (2x, 2y).
    const GeometryAgreement geometry =
        CompareWithExactGeometry(sample, scene, stereo, left, frame0, frame1);
    EXPECT_EQ(geometry.hit_but_invalid, 0) << planned.key;
    EXPECT_GT(geometry.compared, kWidth * kHeight / 2) << planned.key;
    EXPECT_LE(geometry.max_error, 1e-4) << planned.key;
    if (i == 0) {
      std::printf("%s: %d px compared, max |error| %.2e px, %d sky px\n",
                  planned.key.c_str(),
                  geometry.compared,
                  geometry.max_error,
                  geometry.sky);
    }
  }
  EXPECT_EQ(flow_samples, 8);
  EXPECT_EQ(stereo_samples, 6);
}

TEST(Spring, EnumerationKeysReverseKeysAndOptions) {
  const fs::path root = SynthRoot();
  const auto source = Open(root);
  std::vector<std::string> keys;
  std::map<std::string, std::string> reverse;
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    keys.push_back(source->Describe(i).key);
  }
  const std::vector<std::string> expected = {"spring_0001_left_0001_0002",
                                             "spring_0001_left_0002_0003",
                                             "spring_0001_left_0002_0001",
                                             "spring_0001_left_0003_0002",
                                             "spring_0001_0001_l2r",
                                             "spring_0001_0002_l2r",
                                             "spring_0001_0003_l2r",
                                             "spring_0001_right_0001_0002",
                                             "spring_0001_right_0002_0003",
                                             "spring_0001_right_0002_0001",
                                             "spring_0001_right_0003_0002",
                                             "spring_0001_0001_r2l",
                                             "spring_0001_0002_r2l",
                                             "spring_0001_0003_r2l"};
  EXPECT_EQ(keys, expected);
  const Sample bw = source->Convert(2);
  EXPECT_EQ(bw.meta["direction"], "BW");
  EXPECT_EQ(bw.meta["reverse_key"], "spring_0001_left_0001_0002");
  EXPECT_EQ(source->Describe(2).source_paths[0],
            "train/0001/frame_left/frame_left_0002.png");
  EXPECT_EQ(source->Describe(2).source_paths[1],
            "train/0001/frame_left/frame_left_0001.png");
  EXPECT_EQ(source->Describe(2).source_paths[2],
            "train/0001/flow_BW_left/flow_BW_left_0002.flo5");
  const Sample r2l = source->Convert(11);
  EXPECT_EQ(r2l.meta["reference"], "right");
  EXPECT_EQ(r2l.meta["baseline"], 0.065);
  EXPECT_EQ(r2l.meta["focal_px"], kFocal);
  EXPECT_EQ(source->Describe(11).source_paths[1],
            "train/0001/frame_left/frame_left_0001.png");

  // The r2l sample's reverse and the right camera's offset.
  EXPECT_EQ(r2l.meta["reverse_key"], "spring_0001_0001_l2r");
  EXPECT_EQ(r2l.meta["T_10"][0][3], 0.065);

  EXPECT_EQ(Open(root, Choices().Camera("right"))->NumSamples(), 7u);
  EXPECT_EQ(Open(root, Choices().Tasks({TaskKind::kStereo}))->NumSamples(), 6u);
  EXPECT_EQ(Open(root, Choices().Camera("left").Tasks({TaskKind::kFlow}))
                ->NumSamples(),
            4u);
  testing::ExpectLimitKeepsTheFirst(SpringReader(), root, 3);
  // The test split ships without ground truth: not offered.
  EXPECT_THROW(Open(root, Choices().Split("test")), std::invalid_argument);

  // Edge frames: without BW of frame 2 the FW 1 -> 2 has no reverse; a
  // missing right disparity drops r2l and the l2r reverse key.
  fs::remove(root / "train/0001/flow_BW_left/flow_BW_left_0002.flo5");
  fs::remove(root / "train/0001/disp1_right/disp1_right_0003.dsp5");
  const auto fewer = Open(root);
  EXPECT_EQ(fewer->NumSamples(), 12u);
  for (size_t i = 0; i < fewer->NumSamples(); ++i) {
    const PlannedSample p = fewer->Describe(i);
    if (p.key == "spring_0001_left_0001_0002" ||
        p.key == "spring_0001_0003_l2r") {
      EXPECT_FALSE(fewer->Convert(i).meta.contains("reverse_key")) << p.key;
    }
    EXPECT_NE(p.key, "spring_0001_0003_r2l");
  }
}

// Zips whose members sit below a top spring/ folder, one per modality and
// camera as the download ships them, and that tree extracted: the reader
// finds spring/train/ and gives the samples of the plain tree.
TEST(Spring, TreeBelowATopSpringFolderExtractedOrZipped) {
  const fs::path root = SynthRoot(2);
  const auto plain = Open(root);
  const fs::path dir = root.parent_path();  // TestDir() would empty it
  const fs::path zipped = dir / "spring_zipped";
  fs::create_directories(zipped);
  std::map<std::string, ArchiveMembers> zips;
  for (auto& [name, bytes] : CollectFolderMembers(root, "spring/")) {
    // spring/train/<scene>/<modality>/<file>: train_<modality>.zip
    const fs::path path(name);
    auto part = path.begin();
    std::advance(part, 3);
    zips["train_" + part->string() + ".zip"].emplace_back(name,
                                                          std::move(bytes));
  }
  ASSERT_GE(zips.size(), 4u);
  for (const auto& [zip, members] : zips) {
    WriteZipArchive(zipped / zip, members);
  }
  const fs::path extracted = dir / "spring_extracted";
  fs::create_directories(extracted / "spring");
  fs::copy(root / "train",
           extracted / "spring" / "train",
           fs::copy_options::recursive);
  for (const fs::path& other : {zipped, extracted}) {
    const auto source = Open(other);
    ASSERT_EQ(source->NumSamples(), plain->NumSamples()) << other;
    for (size_t i = 0; i < plain->NumSamples(); ++i) {
      EXPECT_EQ(source->Describe(i).key, plain->Describe(i).key);
    }
    const Sample a = plain->Convert(0), b = source->Convert(0);
    EXPECT_EQ(cv::norm(a.flow.flow, b.flow.flow, cv::NORM_INF), 0.0);
    EXPECT_EQ(cv::countNonZero(a.flow.valid != b.flow.valid), 0);
  }
  EXPECT_EQ(Open(extracted)->Describe(0).source_paths[0],
            "spring/train/0001/frame_left/frame_left_0001.png");
  EXPECT_EQ(Open(zipped)->Describe(0).source_paths[0],
            "train_frame_left.zip!spring/train/0001/frame_left/"
            "frame_left_0001.png");
}

TEST(Spring, BadInput) {
  const fs::path root = SynthRoot(2);
  fs::create_directories(root / "empty");
  ExpectFileError(
      [&] { Open(root / "empty"); }, "empty", "no train/ or spring/train/");
  fs::create_directories(root / "empty/train");
  ExpectFileError(
      [&] { Open(root / "empty"); }, "train", "holds no Spring ground truth");

  const auto source = Open(root);
  ASSERT_EQ(source->NumSamples(), 8u);
  // Truncated .flo5 (sample 0: left FW 1 -> 2).
  const fs::path flo5 = root / source->Describe(0).source_paths[2];
  Bytes bytes = ReadFileBytes(flo5);
  const Bytes original = bytes;
  bytes.resize(bytes.size() / 2);
  WriteFileBytes(flo5, bytes);
  ExpectFileError([&] { source->Convert(0); }, "flow_FW_left_0001.flo5", "");
  // GT not at twice the image size.
  cv::Mat small(kHeight, kWidth, CV_32FC2, cv::Scalar(1, 1));
  WriteHdf5Dataset(flo5, "flow", ArrayFromMat(small), 5);
  EXPECT_THROW(source->Convert(0), SampleError);
  // A .flo5 without the 'flow' dataset.
  WriteHdf5Dataset(flo5, "disparity", ArrayFromMat(small), 5);
  ExpectFileError([&] { source->Convert(0); }, "flow_FW_left_0001.flo5", "");
  WriteFileBytes(flo5, original);
  EXPECT_NO_THROW(source->Convert(0));

  // Malformed intrinsics: FileError with the line; too few rows for the frame.
  const fs::path intrinsics = root / "train/0001/cam_data/intrinsics.txt";
  {
    std::ofstream out(intrinsics);
    out << "150 150 79.5 59.5\n150 150 79.5\n";
  }
  ExpectFileError([&] { source->Convert(0); }, "intrinsics.txt", "line 2");
  {
    std::ofstream out(intrinsics);
    out << "150 150 79.5 59.5\n";
  }
  ExpectFileError(
      [&] { source->Convert(0); }, "intrinsics.txt", "frame 2 needs row 2");
  // Absent intrinsics: samples without K, said in the JSON.
  fs::remove(intrinsics);
  const Sample bare = Open(root)->Convert(0);
  EXPECT_FALSE(bare.meta.contains("K0"));
  EXPECT_TRUE(bare.meta.contains("intrinsics"));
  // A missing image is a FileError naming it: the samples that read it
  // stay enumerated (found by their ground truth), so each becomes a reject.
  // Of two frames: the right camera's FW 1->2 and BW 2->1, r2l and l2r of
  // frame 2.
  EXPECT_EQ(
      testing::ExpectRemovedFileRejectsItsReaders(
          SpringReader(), root, "train/0001/frame_right/frame_right_0002.png"),
      4u);
  fs::remove(root / "train/0001/frame_left/frame_left_0002.png");
  ExpectFileError([&] { source->Convert(0); }, "frame_left_0002.png", "");
}

}  // namespace
}  // namespace panconvert
