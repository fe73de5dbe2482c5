#include "readers/kitti.h"

#include "evaluate/validation.h"
#include "formats/camera_text.h"
#include "formats/image.h"
#include "formats/png16.h"
#include "formats/test_util.h"
#include "readers/reader_test_util.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using testing::Choices;
using testing::ExpectFileError;
using testing::TestDir;

struct Variant {
  const Reader& (*reader)();
  const char* name;
  const char* left;
  const char* right;
  const char* disp_occ;
  const char* disp_noc;
  // The generator's camera (kitti.cc), restated.
  int width, height;
  double focal, cx, cy;
};

const Variant k2015{&Kitti2015Reader,
                    "kitti2015",
                    "image_2",
                    "image_3",
                    "disp_occ_0",
                    "disp_noc_0",
                    1242,
                    375,
                    721.5377,
                    609.5593,
                    172.854};
const Variant k2012{&Kitti2012Reader,
                    "kitti2012",
                    "colored_0",
                    "colored_1",
                    "disp_occ",
                    "disp_noc",
                    1241,
                    376,
                    707.0912,
                    601.8873,
                    183.1104};

std::unique_ptr<SampleSource> Open(const Variant& v,
                                   const fs::path& root,
                                   const Choices& choices = {}) {
  return testing::OpenReader(v.reader(), root, choices);
}

fs::path SynthRoot(const Variant& v, int frames, const std::string& sub) {
  return testing::CopyOfSynthTree(v.reader(), TestDir() / sub, 5, frames);
}

// A tiny hand-made KITTI 2015 tree (8x6 images) holding frame 000000 with
// every folder, for the tests that read few or no pixels.
fs::path TinyRoot() {
  const fs::path root = TestDir() / "kitti2015";
  const fs::path training = root / "training";
  for (const char* folder : {"image_2",
                             "image_3",
                             "flow_occ",
                             "flow_noc",
                             "disp_occ_0",
                             "disp_noc_0"}) {
    fs::create_directories(training / folder);
  }
  const cv::Mat image(6, 8, CV_8UC3, cv::Scalar(10, 20, 30));
  for (const char* folder : {"image_2", "image_3"}) {
    WritePng(training / folder / "000000_10.png", image);
    WritePng(training / folder / "000000_11.png", image);
  }
  FlowField flow;
  flow.flow = cv::Mat(6, 8, CV_32FC2, cv::Scalar(1.5f, -0.25f));
  flow.valid = cv::Mat(6, 8, CV_8UC1, cv::Scalar(kValid));
  for (const char* folder : {"flow_occ", "flow_noc"}) {
    WriteFileBytes(training / folder / "000000_10.png",
                   EncodeKittiFlowPng(flow));
  }
  for (const char* folder : {"disp_occ_0", "disp_noc_0"}) {
    WritePng(training / folder / "000000_10.png",
             cv::Mat(6, 8, CV_16UC1, cv::Scalar(700)));
  }
  return root;
}

StereoRig SynthRig(const Variant& v, const Rigid3d& pose) {
  return {PinholeCamera::SquarePixels(v.width, v.height, v.focal, v.cx, v.cy),
          pose,
          0.54};
}

bool Has(const cv::Mat& status, int y, int x, CorrespondenceStatus s) {
  return static_cast<CorrespondenceStatus>(status.at<uint8_t>(y, x)) == s;
}

// Calibration of the synth (kitti.cc WriteSynthCalib): the colour cameras'
// P_rect_02/03 (2015) or P2/P3 (2012) with a KITTI-like offset (t_z != 0).
// Stereo samples carry K0, K1, the baseline t_2.x - t_3.x and T_10 = t_3 -
// t_2, recovered to the %e rounding of the file (<= 1e-6); flow samples
// K0 = K1 = camera 2.
void CheckCalibMeta(const Variant& v,
                    const PlannedSample& planned,
                    const nlohmann::json& meta) {
  const std::string calib = std::string("training/") +
                            (&v == &k2015 ? "calib_cam_to_cam" : "calib") +
                            "/000000.txt";
  ASSERT_EQ(planned.source_paths.size(), 4u);
  EXPECT_EQ(planned.source_paths[3], calib);
  EXPECT_EQ(meta["calib_source"], calib);
  EXPECT_FALSE(meta.contains("calibration"));
  for (const char* k : {"K0", "K1"}) {
    EXPECT_NEAR(meta[k][0][0].get<double>(), v.focal, 1e-4) << k;
    EXPECT_NEAR(meta[k][0][2].get<double>(), v.cx, 1e-4) << k;
    EXPECT_NEAR(meta[k][1][2].get<double>(), v.cy, 1e-4) << k;
    EXPECT_EQ(meta[k][0][1].get<double>(), 0.0) << k;
  }
  if (planned.task != TaskKind::kStereo) {
    EXPECT_FALSE(meta.contains("baseline"));
    return;
  }
  EXPECT_NEAR(meta["baseline"].get<double>(), 0.54, 1e-6);
  EXPECT_EQ(meta["baseline_unit"], "m");
  EXPECT_NEAR(meta["T_10"][0][3].get<double>(), -0.54, 1e-6);
  EXPECT_NEAR(meta["T_10"][1][3].get<double>(), 0.0, 1e-6);
  EXPECT_NEAR(meta["T_10"][2][3].get<double>(), 0.0, 1e-6);
  EXPECT_EQ(meta["T_10"][0][0].get<double>(), 1.0);
  EXPECT_NEAR(meta["focal_px"].get<double>(), v.focal, 1e-4);
}

// Converts both tasks of both passes of a one-pair synth tree and checks them
// (a) against the values stored in the PNGs, decoded here by cv::imread
// (KITTI devkit: u = (R - 2^15) / 64, v = (G - 2^15) / 64, valid = B > 0;
// d = raw / 256, valid = raw > 0), to 1e-4 px with identical validity, and
// (b) against the exact ray-cast geometry within the quantisation bound:
// rounding to 1/64 px moves a flow component by <= 1/128 px, rounding to
// 1/256 px moves d by <= 1/512 px (+ float32 rounding, 1e-5 px here).
void CheckSynth(const Variant& v, const fs::path& root) {
  const Scene scene = MakeSynthScene(5);
  const std::vector<Rigid3d> poses = SynthTrajectory(5, 0, 2);
  const StereoRig rig10 = SynthRig(v, poses[0]), rig11 = SynthRig(v, poses[1]);
  const CorrespondenceResult exact_flow =
      Correspondence(scene, rig10.Left(), rig11.Left());
  const StereoResult exact_stereo =
      StereoDisparity(scene, rig10, StereoReference::kLeft);
  for (const std::string pass : {"occ", "noc"}) {
    SCOPED_TRACE(std::string(v.name) + " " + pass);
    const bool occ = pass == "occ";
    const auto source = Open(v, root, Choices().Pass(occ ? "" : pass));
    ASSERT_EQ(source->NumSamples(), 2u);
    for (size_t i = 0; i < 2; ++i) {
      const Sample sample = source->Convert(i);
      const PlannedSample planned = source->Describe(i);
      const bool stereo = planned.task == TaskKind::kStereo;
      EXPECT_EQ(stereo, i == 1);
      EXPECT_EQ(sample.meta["split"], "training");
      EXPECT_EQ(sample.meta["role"], "evaluation");
      EXPECT_EQ(sample.meta["pass"], pass);
      EXPECT_FALSE(sample.meta.contains("reverse_key"));
      CheckCalibMeta(v, planned, sample.meta);
      EXPECT_EQ(sample.image0, ReadFileBytes(root / planned.source_paths[0]))
          << "PNG bytes are kept as shipped";
      const cv::Mat raw = cv::imread((root / planned.source_paths[2]).string(),
                                     cv::IMREAD_UNCHANGED);
      ASSERT_EQ(raw.size(), cv::Size(v.width, v.height));
      const cv::Mat& status =
          stereo ? exact_stereo.correspondence.status : exact_flow.status;
      const cv::Mat& exact =
          stereo ? exact_stereo.correspondence.flow : exact_flow.flow;
      double max_stored = 0.0, max_exact = 0.0, max_motion = 0.0;
      int valid = 0, disagree = 0, occluded_valid = 0;
      for (int y = 0; y < raw.rows; ++y) {
        for (int x = 0; x < raw.cols; ++x) {
          cv::Vec2d stored;
          bool stored_valid;
          if (stereo) {
            ASSERT_EQ(raw.type(), CV_16UC1);
            const uint16_t code = raw.at<uint16_t>(y, x);
            stored_valid = code > 0;
            stored = cv::Vec2d(-code / 256.0, 0.0);
          } else {
            ASSERT_EQ(raw.type(), CV_16UC3);
            const cv::Vec3w bgr = raw.at<cv::Vec3w>(y, x);
            stored_valid = bgr[0] > 0;
            stored =
                cv::Vec2d((bgr[2] - 32768.0) / 64.0, (bgr[1] - 32768.0) / 64.0);
          }
          const bool ok = sample.flow.valid.at<uint8_t>(y, x) == kValid;
          if (ok != stored_valid) ++disagree;
          const bool visible = Has(status, y, x, CorrespondenceStatus::kValid);
          const bool occluded =
              Has(status, y, x, CorrespondenceStatus::kOccluded);
          // The generator's rule: occ = visible or occluded, noc = visible.
          if (ok != (visible || (occ && occluded))) ++disagree;
          if (!ok) continue;
          ++valid;
          if (occluded) ++occluded_valid;
          const cv::Vec2f f = sample.flow.flow.at<cv::Vec2f>(y, x);
          const cv::Vec2d e = exact.at<cv::Vec2d>(y, x);
          for (int c = 0; c < 2; ++c) {
            max_stored = std::max(max_stored, std::abs(f[c] - stored[c]));
            max_exact = std::max(max_exact, std::abs(f[c] - e[c]));
          }
          max_motion = std::max(max_motion, double(std::hypot(f[0], f[1])));
        }
      }
      EXPECT_EQ(disagree, 0) << "validity = stored mask = generator's rule";
      EXPECT_GT(valid, raw.rows * raw.cols / 2);
      EXPECT_EQ(occ, occluded_valid > 0) << "occluded pixels only in occ";
      EXPECT_LE(max_stored, 1e-4) << "against the stored values";
      EXPECT_LE(max_exact, (stereo ? 1.0 / 512 : 1.0 / 128) + 1e-5)
          << "quantisation bound";
      EXPECT_GT(max_motion, stereo ? 50.0 : 3.0) << "motion should be sizeable";
      if (stereo) {
        EXPECT_EQ(sample.meta["reference"], "left");
        EXPECT_EQ(sample.meta["disparity_source"], "disparity");
      }
    }
  }
}

TEST(Kitti, Synth2015ConvertsToTheStoredAndTheExactGroundTruth) {
  CheckSynth(k2015, SynthRoot(k2015, 2, "kitti2015"));
}

// Also runs the shard pipeline on the tree and reads the samples back.
TEST(Kitti, Synth2012ConvertsAndItsShardsHoldIt) {
  const fs::path root = SynthRoot(k2012, 2, "kitti2012");
  CheckSynth(k2012, root);
  const PipelineSummary summary = testing::ConvertAndReadBack(
      *Open(k2012, root), root.parent_path() / "shards");
  EXPECT_EQ(summary.written_samples, 2u);
  EXPECT_EQ(Open(k2012, root)->Describe(1).key, "kitti2012_occ_000000_10_l2r");
}

// TinyRoot with copies of its frame: 000003 with both tasks, 000007 with flow
// only (no disparity), and a flow file under a name that is not ground
// truth's (000000_11).
fs::path TinyRootOfThreeFrames() {
  const fs::path root = TinyRoot();
  const fs::path training = root / "training";
  for (const char* folder : {"image_2", "image_3"}) {
    for (const char* frame : {"000003", "000007"}) {
      for (const char* suffix : {"_10.png", "_11.png"}) {
        fs::copy_file(training / folder / ("000000" + std::string(suffix)),
                      training / folder / (frame + std::string(suffix)));
      }
    }
  }
  for (const char* folder : {"flow_occ", "flow_noc"}) {
    fs::copy_file(training / folder / "000000_10.png",
                  training / folder / "000003_10.png");
    fs::copy_file(training / folder / "000000_10.png",
                  training / folder / "000007_10.png");
    // Not a ground-truth name: ignored.
    fs::copy_file(training / folder / "000000_10.png",
                  training / folder / "000000_11.png");
  }
  fs::copy_file(training / "disp_occ_0" / "000000_10.png",
                training / "disp_occ_0" / "000003_10.png");
  return root;
}

// Enumeration on a tree of copies (reads no pixels): keys, order, tasks,
// passes, limit and rejected options.
TEST(Kitti, EnumeratesPairsTasksAndPasses) {
  const fs::path root = TinyRootOfThreeFrames();
  const fs::path training = root / "training";
  const auto all = Open(k2015, root);
  ASSERT_EQ(all->NumSamples(), 5u);
  EXPECT_EQ(testing::KeysOf(*all),
            (std::vector<std::string>{"kitti2015_occ_000000_10_11",
                                      "kitti2015_occ_000000_10_l2r",
                                      "kitti2015_occ_000003_10_11",
                                      "kitti2015_occ_000003_10_l2r",
                                      "kitti2015_occ_000007_10_11"}));
  const PlannedSample flow = all->Describe(2), stereo = all->Describe(3);
  EXPECT_EQ(flow.task, TaskKind::kFlow);
  EXPECT_EQ(flow.source_paths,
            (std::vector<std::string>{"training/image_2/000003_10.png",
                                      "training/image_2/000003_11.png",
                                      "training/flow_occ/000003_10.png"}));
  EXPECT_EQ(stereo.task, TaskKind::kStereo);
  EXPECT_EQ(stereo.source_paths,
            (std::vector<std::string>{"training/image_2/000003_10.png",
                                      "training/image_3/000003_10.png",
                                      "training/disp_occ_0/000003_10.png"}));
  const auto noc = Open(k2015, root, Choices().Pass("noc"));
  ASSERT_EQ(noc->NumSamples(), 4u) << "disp_noc_0 has frame 000000 only";
  EXPECT_EQ(noc->Describe(1).key, "kitti2015_noc_000000_10_l2r");
  EXPECT_EQ(noc->Describe(1).source_paths[2],
            "training/disp_noc_0/000000_10.png");
  EXPECT_EQ(noc->ByteOptions()["pass"], "noc");
  EXPECT_EQ(Open(k2015, root, Choices().Tasks({TaskKind::kFlow}))->NumSamples(),
            3u);
  EXPECT_EQ(
      Open(k2015, root, Choices().Tasks({TaskKind::kStereo}))->NumSamples(),
      2u);

  testing::ExpectLimitKeepsTheFirst(Kitti2015Reader(), root, 2);
  testing::ExpectTasksBesideEmittedRejected(Kitti2015Reader(), root);
  EXPECT_EQ(Open(k2015, root, Choices().Split("training"))->NumSamples(), 5u);
  // Neither the testing split (no ground truth), nor r2l samples (no right
  // ground truth), nor a pass but occ / noc.
  EXPECT_THROW(Open(k2015, root, Choices().Split("testing")),
               std::invalid_argument);
  EXPECT_THROW(Open(k2015, root, Choices().Camera("right")),
               std::invalid_argument);
  EXPECT_THROW(Open(k2015, root, Choices().Pass("final")),
               std::invalid_argument);
  // Without disparity folders: every task = flow only; explicit stereo fails.
  fs::remove_all(training / "disp_occ_0");
  EXPECT_EQ(Open(k2015, root)->NumSamples(), 3u);
  ExpectFileError(
      [&] { Open(k2015, root, Choices().Tasks({TaskKind::kStereo})); },
      "disp_occ_0",
      "does not exist");
  // The 2012 reader wants its own folder names.
  ExpectFileError(
      [&] { Open(k2012, root, Choices().Tasks({TaskKind::kStereo})); },
      "disp_occ",
      "does not exist");
  EXPECT_EQ(Open(k2012, root, Choices().Tasks({TaskKind::kFlow}))->NumSamples(),
            3u)
      << "flow_occ/ is named alike; images are looked for at conversion";
  ExpectFileError(
      [&] {
        Open(k2012, root, Choices().Tasks({TaskKind::kFlow}))->Convert(0);
      },
      "colored_0",
      "");
}

TEST(Kitti, BadInputNamesTheFile) {
  const fs::path dir = TestDir() / "empty";
  fs::create_directories(dir);
  ExpectFileError([&] { Open(k2015, dir); }, dir.string(), "no training/");
  fs::create_directories(dir / "training" / "flow_occ");
  ExpectFileError(
      [&] { Open(k2015, dir); }, "training", "holds no ground truth");

  const fs::path root = TinyRoot();
  const auto source = Open(k2015, root);
  ASSERT_EQ(source->NumSamples(), 2u);
  EXPECT_NO_THROW(source->Convert(0));
  const fs::path flow = root / source->Describe(0).source_paths[2];
  Bytes bytes = ReadFileBytes(flow);
  bytes.resize(bytes.size() / 2);
  WriteFileBytes(flow, bytes);
  ExpectFileError([&] { source->Convert(0); }, "flow_occ/000000_10.png", "");
  // An 8-bit PNG where the 16-bit disparity belongs.
  const fs::path disp = root / source->Describe(1).source_paths[2];
  WritePng(disp, cv::Mat(6, 8, CV_8UC1, cv::Scalar(7)));
  ExpectFileError([&] { source->Convert(1); }, "disp_occ_0/000000_10.png", "");
  // A right image of another size: SampleError.
  WritePng(disp, cv::Mat(6, 8, CV_16UC1, cv::Scalar(700)));
  EXPECT_NO_THROW(source->Convert(1));
  WritePng(root / source->Describe(1).source_paths[1],
           cv::Mat(5, 8, CV_8UC3, cv::Scalar(1, 2, 3)));
  EXPECT_THROW(source->Convert(1), SampleError);
  fs::remove(root / source->Describe(1).source_paths[1]);
  ExpectFileError([&] { source->Convert(1); }, "image_3/000000_10.png", "");
}

// Calibration files are optional: without one the samples carry no K and
// say so; a malformed one is a FileError naming the file and line; a right
// camera that is not to the right of the left one is rejected.
TEST(Kitti, CalibrationIsOptionalAndCheckedWhenPresent) {
  const fs::path root = TinyRoot();
  const Sample bare = Open(k2015, root)->Convert(1);
  EXPECT_FALSE(bare.meta.contains("K0"));
  EXPECT_FALSE(bare.meta.contains("baseline"));
  EXPECT_NE(bare.meta["calibration"].get<std::string>().find(
                "calib_cam_to_cam/000000.txt not found"),
            std::string::npos);
  const fs::path dir = root / "training" / "calib_cam_to_cam";
  fs::create_directories(dir);
  const fs::path calib = dir / "000000.txt";
  auto write = [&](const std::vector<double>& p2,
                   const std::vector<double>& p3) {
    std::ofstream out(calib);
    out << "calib_time: 09-Jan-2012 13:57:47\n";
    WriteKittiCalibRow(out, "P_rect_02", p2);
    WriteKittiCalibRow(out, "P_rect_03", p3);
  };
  const std::vector<double> p2 = {10, 0, 4, 1, 0, 10, 3, 0, 0, 0, 1, 0};
  const std::vector<double> p3 = {10, 0, 4, -4, 0, 10, 3, 0, 0, 0, 1, 0};
  write(p2, p3);
  const auto source = Open(k2015, root);
  const Sample stereo = source->Convert(1);
  EXPECT_EQ(source->Describe(1).source_paths.size(), 4u);
  EXPECT_DOUBLE_EQ(stereo.meta["baseline"].get<double>(), 0.5);
  EXPECT_DOUBLE_EQ(stereo.meta["T_10"][0][3].get<double>(), -0.5);
  EXPECT_EQ(stereo.meta["K1"][0][2].get<double>(), 4.0);
  write(p3, p2);
  ExpectFileError(
      [&] { source->Convert(1); }, "000000.txt", "is not to the right");
  write(p2, {10, 0, 4, -4, 0, 10, 3, 0, 0, 0, 1});
  ExpectFileError(
      [&] { source->Convert(1); },
      "000000.txt",
      "line 3: P_rect_03 must hold 12 numbers (3x4 row-major), found 11");
  {
    std::ofstream out(calib);
    out << "P_rect_02 1 2 3\n";
  }
  ExpectFileError(
      [&] { source->Convert(0); }, "000000.txt", "line 1: expected");
  {
    std::ofstream out(calib);
    WriteKittiCalibRow(out, "P_rect_02", p2);
  }
  ExpectFileError(
      [&] { source->Convert(1); }, "000000.txt", "has no 'P_rect_03' row");
}

// Pixels where `sample` differs from the devkit's decode of the stored PNG
// `raw` (flow: u = (R - 2^15) / 64, v = (G - 2^15) / 64, valid = B > 0;
// disparity: u = -raw / 256, valid = raw > 0); `valid` counts the valid.
int DevkitMismatches(const Sample& sample,
                     const cv::Mat& raw,
                     bool disparity,
                     int* valid) {
  int mismatches = 0;
  for (int y = 0; y < raw.rows; ++y) {
    for (int x = 0; x < raw.cols; ++x) {
      float u = 0.0f, v = 0.0f;
      bool ok;
      if (disparity) {
        const uint16_t code = raw.at<uint16_t>(y, x);
        ok = code > 0;
        if (ok) u = -static_cast<float>(code) / 256.0f;
      } else {
        const cv::Vec3w bgr = raw.at<cv::Vec3w>(y, x);
        ok = bgr[0] > 0;
        if (ok) {
          u = (static_cast<float>(bgr[2]) - 32768.0f) / 64.0f;
          v = (static_cast<float>(bgr[1]) - 32768.0f) / 64.0f;
        }
      }
      const cv::Vec2f f = sample.flow.flow.at<cv::Vec2f>(y, x);
      const bool converted = sample.flow.valid.at<uint8_t>(y, x) == kValid;
      if (converted != ok || f[0] != u || f[1] != v) ++mismatches;
      *valid += ok;
    }
  }
  return mismatches;
}

// The real KITTI 2015 files of ../shared/realdata, laid out natively: pair
// 000000 (flow, from OpticalFlowToolkit's example, filed as flow_occ) and
// frame 000046 (stereo). Values are checked bit-exactly against cv::imread
// and the devkit formulas; validation by warping must pass.
TEST(Kitti, RealSamplesConvertBitExactlyAndValidate) {
  PANCONVERT_REAL_SAMPLE(stereo_dir, "kitti2015/training");
  PANCONVERT_REAL_SAMPLE(flow_dir, "kitti2015_flow");
  const fs::path root = TestDir() / "kitti2015";
  const fs::path training = root / "training";
  for (const char* folder : {"image_2", "image_3", "disp_occ_0", "flow_occ"}) {
    fs::create_directories(training / folder);
  }
  for (const char* file : {"image_2/000046_10.png",
                           "image_3/000046_10.png",
                           "disp_occ_0/000046_10.png"}) {
    fs::copy_file(stereo_dir / file, training / file);
  }
  fs::copy_file(flow_dir / "frame1.png", training / "image_2/000000_10.png");
  fs::copy_file(flow_dir / "frame2.png", training / "image_2/000000_11.png");
  fs::copy_file(flow_dir / "flow_gt.png", training / "flow_occ/000000_10.png");

  const auto source = Open(k2015, root);
  ASSERT_EQ(source->NumSamples(), 2u);
  EXPECT_EQ(source->Describe(0).key, "kitti2015_occ_000000_10_11");
  EXPECT_EQ(source->Describe(1).key, "kitti2015_occ_000046_10_l2r");
  for (size_t i = 0; i < 2; ++i) {
    const Sample sample = source->Convert(i);
    const PlannedSample planned = source->Describe(i);
    EXPECT_EQ(sample.image1, ReadFileBytes(root / planned.source_paths[1]));
    const cv::Mat raw = cv::imread((root / planned.source_paths[2]).string(),
                                   cv::IMREAD_UNCHANGED);
    ASSERT_EQ(raw.size(), sample.flow.flow.size());
    int valid = 0;
    const int mismatches = DevkitMismatches(sample, raw, i == 1, &valid);
    EXPECT_EQ(mismatches, 0);
    // SOURCES.md: 75453 valid flow pixels; 55068 non-zero disparities.
    EXPECT_EQ(valid, i == 0 ? 75453 : 55068);
  }

  const fs::path out = root.parent_path() / "shards";
  EXPECT_EQ(testing::ConvertToShards(*source, out).written_samples, 2u);
  ValidationOptions validation;
  validation.threads = 2;
  const ValidationReport report = ValidateShards(out, validation);
  std::printf("%s", report.Text().c_str());
  ASSERT_EQ(report.datasets.size(), 1u);
  const DatasetValidation& kitti = report.datasets[0];
  EXPECT_EQ(kitti.checked, 2u);
  // Every coarse wrong convention is clearly beaten (ratio >= the 1.25
  // margin) by the converted GT.
  for (const char* id : {"zero_flow",
                         "u_flip",
                         "v_flip",
                         "uv_swap",
                         "reversed",
                         "negated",
                         "scale_x2",
                         "scale_half"}) {
    ASSERT_EQ(kitti.median_ratios.count(id), 1u) << id;
    EXPECT_GE(kitti.median_ratios.at(id), 1.25) << id;
  }
  // Known: on frame 000046 the fine "mask inverted" test fails (ratio 0.855
  // < 1 / 1.15): KITTI's invalid pixels are LiDAR gaps (unmeasured, not
  // occluded), so the nearest valid disparity fits them well. No other
  // alternative may be named (docs/datasets/kitti.md).
  for (const auto& [id, count] : kitti.named_failures) {
    EXPECT_EQ(id, "mask_inverted") << count;
  }
  EXPECT_LE(kitti.failed, 1u);
}

}  // namespace
}  // namespace panconvert
