#include "readers/sintel.h"

#include "formats/flo.h"
#include "formats/image.h"
#include "formats/test_util.h"
#include "readers/reader_test_util.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <cstdio>
#include <cstring>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using testing::Choices;
using testing::ExpectFileError;
using testing::TestDir;

constexpr testing::ReaderOpener Open(&SintelReader);

fs::path SynthRoot(int frames) {
  return testing::CopyOfSynthTree(
      SintelReader(), TestDir() / "MPI-Sintel-complete", 2, frames);
}

// Synth writes dense geometric flow (float32 of the exact ray-cast value)
// wherever the point lies in front of the next camera, the occlusion mask
// (255) where it is occluded or leaves the frame and an all-zero invalid
// mask. Checked: (a) against the stored .flo, parsed here, exactly; (b)
// against the exact geometry: float32 rounding only (<= 1e-4 px); (c) every
// pixel valid (Sintel evaluates all pixels), occluded count in the JSON.
TEST(Sintel, SynthConvertsToTheStoredAndTheExactFlow) {
  const fs::path root = SynthRoot(3);
  const Scene scene = MakeSynthScene(2);
  const std::vector<Rigid3d> poses = SynthTrajectory(2, 0, 3);
  const PinholeCamera camera =
      PinholeCamera::SquarePixels(1024, 436, 1120.0, 511.5, 217.5);
  for (const std::string pass : {"clean", "final"}) {
    const auto source = Open(root, Choices().Pass(pass == "clean" ? "" : pass));
    ASSERT_EQ(source->NumSamples(), 2u);
    for (size_t i = 0; i < 2; ++i) {
      const Sample sample = source->Convert(i);
      const PlannedSample planned = source->Describe(i);
      EXPECT_EQ(planned.key,
                "sintel_" + pass + "_alley_1_000" + std::to_string(i + 1) +
                    "_000" + std::to_string(i + 2));
      EXPECT_EQ(sample.meta["split"], "training");
      EXPECT_EQ(sample.meta["role"], "evaluation");
      EXPECT_EQ(sample.meta["pass"], pass);
      EXPECT_EQ(sample.meta["scene"], "alley_1");
      EXPECT_EQ(sample.image1, ReadFileBytes(root / planned.source_paths[1]));
      EXPECT_EQ(planned.source_paths[0].substr(0, 17 + pass.size()),
                "training/" + pass + "/alley_1");
      const cv::Mat stored =
          testing::ParseFloIndependently(root / planned.source_paths[2]);
      ASSERT_FALSE(stored.empty());
      const CorrespondenceResult exact =
          Correspondence(scene,
                         RayCastCamera(camera, poses[i]),
                         RayCastCamera(camera, poses[i + 1]));
      double max_stored = 0.0, max_exact = 0.0, max_motion = 0.0;
      int invalid = 0, not_visible = 0;
      for (int y = 0; y < stored.rows; ++y) {
        for (int x = 0; x < stored.cols; ++x) {
          if (sample.flow.valid.at<uint8_t>(y, x) != kValid) {
            ++invalid;
            continue;
          }
          const cv::Vec2f f = sample.flow.flow.at<cv::Vec2f>(y, x);
          const cv::Vec2f s = stored.at<cv::Vec2f>(y, x);
          const cv::Vec2d e = exact.flow.at<cv::Vec2d>(y, x);
          for (int c = 0; c < 2; ++c) {
            max_stored = std::max(max_stored, double(std::abs(f[c] - s[c])));
            max_exact = std::max(max_exact, std::abs(f[c] - e[c]));
          }
          max_motion = std::max(max_motion, double(std::hypot(f[0], f[1])));
          if (exact.status.at<uint8_t>(y, x) !=
              static_cast<uint8_t>(CorrespondenceStatus::kValid)) {
            ++not_visible;
          }
        }
      }
      EXPECT_EQ(invalid, 0) << "the demo view hits a surface everywhere";
      EXPECT_EQ(max_stored, 0.0) << "against the stored values";
      EXPECT_LE(max_exact, 1e-4) << "float32 rounding of the exact flow";
      EXPECT_GT(max_motion, 3.0);
      EXPECT_GT(not_visible, 0);
      EXPECT_EQ(sample.meta["occluded_pixels"], not_visible);
    }
  }
  // The final pass is another image of the same pair.
  EXPECT_NE(Open(root, Choices().Pass("final"))->Convert(0).image0,
            Open(root)->Convert(0).image0);
}

// A tiny hand-made tree: scene "b_scene" with 3 frames, "a_scene" with 2,
// 8x6 images.
fs::path TinyRoot(bool masks) {
  const fs::path root = TestDir() / "sintel";
  const cv::Mat image(6, 8, CV_8UC3, cv::Scalar(40, 50, 60));
  FlowField flow;
  flow.flow = cv::Mat(6, 8, CV_32FC2, cv::Scalar(0.5f, 0.25f));
  flow.valid = cv::Mat(6, 8, CV_8UC1, cv::Scalar(kValid));
  flow.valid.at<uint8_t>(0, 0) = 0;  // written as unknown (1e10)
  for (const auto& [scene, frames] : std::vector<std::pair<std::string, int>>{
           {"b_scene", 3}, {"a_scene", 2}}) {
    for (const char* folder :
         {"clean", "final", "flow", "occlusions", "invalid"}) {
      if (!masks && folder[0] != 'c' && folder[0] != 'f') continue;
      fs::create_directories(root / "training" / folder / scene);
    }
    for (int f = 1; f <= frames; ++f) {
      char name[32];
      std::snprintf(name, sizeof(name), "frame_%04d", f);
      for (const char* pass : {"clean", "final"}) {
        WritePng(
            root / "training" / pass / scene / (name + std::string(".png")),
            image);
      }
      if (f == frames) continue;
      WriteFlo(root / "training/flow" / scene / (name + std::string(".flo")),
               flow);
      if (!masks) continue;
      cv::Mat occ(6, 8, CV_8UC1, cv::Scalar(0));
      occ.at<uint8_t>(1, 1) = 255;
      occ.at<uint8_t>(2, 2) = 255;
      WritePng(
          root / "training/occlusions" / scene / (name + std::string(".png")),
          occ);
      cv::Mat invalid(6, 8, CV_8UC1, cv::Scalar(0));
      invalid.at<uint8_t>(5, 7) = 255;
      WritePng(root / "training/invalid" / scene / (name + std::string(".png")),
               invalid);
    }
  }
  return root;
}

TEST(Sintel, EnumeratesScenesFramesAndPasses) {
  const fs::path root = TinyRoot(true);
  const auto all = Open(root);
  ASSERT_EQ(all->NumSamples(), 3u);
  EXPECT_EQ(all->Describe(0).key, "sintel_clean_a_scene_0001_0002");
  EXPECT_EQ(all->Describe(1).key, "sintel_clean_b_scene_0001_0002");
  EXPECT_EQ(all->Describe(2).key, "sintel_clean_b_scene_0002_0003");
  EXPECT_EQ(
      all->Describe(2).source_paths,
      (std::vector<std::string>{"training/clean/b_scene/frame_0002.png",
                                "training/clean/b_scene/frame_0003.png",
                                "training/flow/b_scene/frame_0002.flo",
                                "training/occlusions/b_scene/frame_0002.png",
                                "training/invalid/b_scene/frame_0002.png"}));
  EXPECT_EQ(Open(root, Choices().Pass("final"))->Describe(0).key,
            "sintel_final_a_scene_0001_0002");
  EXPECT_EQ(Open(root, Choices().Pass("final"))->ByteOptions()["pass"],
            "final");
  // Valid rule: unknown flo pixel and invalid-mask pixel are invalid,
  // occluded pixels stay valid and are counted.
  const Sample sample = all->Convert(2);
  EXPECT_EQ(sample.flow.valid.at<uint8_t>(0, 0), 0);
  EXPECT_EQ(sample.flow.valid.at<uint8_t>(5, 7), 0);
  EXPECT_EQ(sample.flow.flow.at<cv::Vec2f>(5, 7), cv::Vec2f(0, 0));
  EXPECT_EQ(sample.flow.valid.at<uint8_t>(1, 1), kValid);
  EXPECT_EQ(cv::countNonZero(sample.flow.valid), 46);
  EXPECT_EQ(sample.meta["occluded_pixels"], 2);
  EXPECT_EQ(sample.meta["invalid_mask"], true);
  EXPECT_EQ(sample.meta["frames"], nlohmann::json({2, 3}));

  testing::ExpectLimitKeepsTheFirst(SintelReader(), root, 2);
  // Neither the test split (no ground truth) nor the albedo pass is
  // offered.
  EXPECT_THROW(Open(root, Choices().Split("test")), std::invalid_argument);
  EXPECT_EQ(Open(root, Choices().Split("training"))->NumSamples(), 3u);
  EXPECT_THROW(Open(root, Choices().Pass("albedo")), std::invalid_argument);

  // Without masks (a download without them): flo rule only, no count.
  const fs::path bare = TinyRoot(false);
  const Sample unmasked = Open(bare)->Convert(0);
  EXPECT_EQ(cv::countNonZero(unmasked.flow.valid), 47);
  EXPECT_FALSE(unmasked.meta.contains("occluded_pixels"));
  EXPECT_EQ(Open(bare)->Describe(0).source_paths.size(), 3u);
}

TEST(Sintel, BadInputNamesTheFile) {
  const fs::path dir = TestDir() / "empty";
  fs::create_directories(dir);
  ExpectFileError([&] { Open(dir); }, dir.string(), "no training/flow/");
  fs::create_directories(dir / "training/flow/alley_1");
  ExpectFileError([&] { Open(dir); }, "flow", "holds no <scene>");

  const fs::path root = TinyRoot(true);
  const auto source = Open(root);
  const fs::path flo = root / source->Describe(0).source_paths[2];
  Bytes bytes = ReadFileBytes(flo);
  bytes.resize(bytes.size() - 8);
  WriteFileBytes(flo, bytes);
  ExpectFileError([&] { source->Convert(0); }, "frame_0001.flo", "");
  // A missing invalid mask inside a shipped invalid/ scene folder.
  fs::remove(root / source->Describe(1).source_paths[4]);
  ExpectFileError([&] { source->Convert(1); }, "invalid/b_scene", "");
  // An occlusion mask of another size: SampleError.
  WritePng(root / source->Describe(2).source_paths[3],
           cv::Mat(3, 4, CV_8UC1, cv::Scalar(0)));
  EXPECT_THROW(source->Convert(2), SampleError);
  // A missing second frame.
  fs::remove(root / "training/clean/a_scene/frame_0002.png");
  fs::copy_file(flo.parent_path().parent_path() / "b_scene/frame_0001.flo",
                flo,
                fs::copy_options::overwrite_existing);
  ExpectFileError([&] { source->Convert(0); }, "frame_0002.png", "");
}

// ../shared/realdata/sintel holds one Sintel-sized .flo (flowiz's demo,
// frame_0001.flo) and no frames. Laid out as training/flow/<scene>/, with
// stand-in grey frames (not real, so no warping validation here), the
// converted flow must equal an independent parse bit for bit.
TEST(Sintel, RealFlowConvertsBitExactly) {
  PANCONVERT_REAL_SAMPLE(flo, "sintel/flow/frame_0001.flo");
  const fs::path root = TestDir() / "sintel";
  fs::create_directories(root / "training/flow/alley_1");
  fs::create_directories(root / "training/clean/alley_1");
  fs::copy_file(flo, root / "training/flow/alley_1/frame_0001.flo");
  const cv::Mat grey(436, 1024, CV_8UC3, cv::Scalar(128, 128, 128));
  WritePng(root / "training/clean/alley_1/frame_0001.png", grey);
  WritePng(root / "training/clean/alley_1/frame_0002.png", grey);
  const auto source = Open(root);
  ASSERT_EQ(source->NumSamples(), 1u);
  const Sample sample = source->Convert(0);
  const cv::Mat stored = testing::ParseFloIndependently(flo);
  ASSERT_EQ(stored.size(), cv::Size(1024, 436));
  int mismatches = 0;
  for (int y = 0; y < stored.rows; ++y) {
    for (int x = 0; x < stored.cols; ++x) {
      const cv::Vec2f s = stored.at<cv::Vec2f>(y, x);
      const bool known = std::abs(s[0]) < 1e9f && std::abs(s[1]) < 1e9f &&
                         std::abs(s[0]) < 1000.0f && std::abs(s[1]) < 1000.0f;
      const bool valid = sample.flow.valid.at<uint8_t>(y, x) == kValid;
      const cv::Vec2f f = sample.flow.flow.at<cv::Vec2f>(y, x);
      if (valid != known || (known && std::memcmp(&f, &s, 8) != 0)) {
        ++mismatches;
      }
    }
  }
  EXPECT_EQ(mismatches, 0);
  EXPECT_EQ(cv::countNonZero(sample.flow.valid), 1024 * 436)
      << "SOURCES.md: no unknown pixels";
}

}  // namespace
}  // namespace panconvert
