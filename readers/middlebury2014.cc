#include "readers/middlebury2014.h"

#include "core/disparity.h"
#include "formats/camera_text.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/pfm.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <fstream>
#include <limits>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

constexpr std::string_view kDataset = "middlebury2014";
constexpr std::string_view kValidRule =
    "disparity finite (inf = unknown) and 0 < d < flow_bound_px; occluded "
    "pixels "
    "(mask0nocc.png 128) stay valid, see occluded_pixels";

const std::vector<std::string_view>& Passes() {
  static const std::vector<std::string_view> passes = {"Q", "H", "F"};
  return passes;
}
const std::vector<std::string_view>& Splits() {
  static const std::vector<std::string_view> splits = {"training"};
  return splits;
}

struct MiddleburyEntry {
  PlannedSample planned;
  SourcePath image0, image1, disparity, mask, calib;  // mask may be empty
  StereoReference reference = StereoReference::kLeft;
  std::string scene;
  std::string reverse_key;
};

class MiddleburySource : public EntrySampleSource<MiddleburyEntry> {
 public:
  MiddleburySource(std::vector<MiddleburyEntry> entries,
                   nlohmann::json byte_options,
                   std::string pass)
      : EntrySampleSource(std::move(entries), std::move(byte_options)),
        pass_(std::move(pass)) {}

 protected:
  Sample ConvertEntry(const MiddleburyEntry& entry) const override {
    const PfmImage disparity = ReadPfm(entry.disparity);
    if (disparity.header.channels != 1) {
      throw FileError(entry.disparity,
                      "has " + std::to_string(disparity.header.channels) +
                          " channels, expected a 1-channel disparity (Pf)");
    }
    const MiddleburyCalib calib = ReadMiddleburyCalib(entry.calib);
    // Unknown = +inf: DisparityToFlow marks non-finite and d <= 0 invalid.
    FlowField field = DisparityToFlow(disparity.data, entry.reference);
    // Already final (DisparityToFlow holds FinalizeFlowField's rules).
    const cv::Size size = field.flow.size();
    int64_t occluded = -1;
    if (!entry.mask.empty()) {
      const cv::Mat mask = ReadImage(entry.mask, cv::IMREAD_GRAYSCALE);
      CheckSameSize(mask.size(), size, entry.planned.key + " mask");
      occluded = cv::countNonZero(mask == 128);
    }
    SampleImage image0 = ReadSampleImage(entry.image0);
    SampleImage image1 = ReadSampleImage(entry.image1);
    CheckSameSize(image0.size, size, entry.planned.key + " img0");
    CheckSameSize(image1.size, size, entry.planned.key + " img1");

    const bool left = entry.reference == StereoReference::kLeft;
    const Matrix3d& k0 = left ? calib.cam0 : calib.cam1;
    const Matrix3d& k1 = left ? calib.cam1 : calib.cam0;
    Sample sample = MakeSample(entry.planned,
                               "training",
                               entry.reverse_key,
                               std::move(image0),
                               std::move(image1),
                               std::move(field),
                               kValidRule);
    sample.meta["role"] = "evaluation";
    sample.meta["pass"] = pass_;
    sample.meta["scene"] = entry.scene;
    sample.meta["camera"] = left ? "left" : "right";
    sample.meta["reference"] = left ? "left" : "right";
    sample.meta["disparity_source"] = "disparity";
    sample.meta["camera_model"] = "pinhole";
    // calib.txt as stored (Middlebury's pixel origin is not stated; the
    // principal points are copied unchanged).
    sample.meta["K0"] =
        CameraMatrixJson(k0(0, 0), k0(1, 1), k0(0, 2), k0(1, 2));
    sample.meta["K1"] =
        CameraMatrixJson(k1(0, 0), k1(1, 1), k1(0, 2), k1(1, 2));
    sample.meta["focal_px"] = calib.cam0(0, 0);
    sample.meta["baseline"] = calib.baseline / 1000.0;  // mm -> m
    sample.meta["baseline_unit"] = "m";
    // Z = baseline f / (d + doffs): doffs matters for depth only; the flow
    // between the rectified images is (-d, 0) / (+d, 0).
    sample.meta["doffs"] = calib.doffs;
    if (occluded >= 0) sample.meta["occluded_pixels"] = occluded;
    return sample;
  }

 private:
  std::string pass_;
};

std::unique_ptr<SampleSource> OpenMiddlebury(const ReaderOptions& options) {
  CheckDatasetRoot(options.root, kDataset);
  if (options.tasks.count(TaskKind::kPosed) > 0 ||
      (!options.tasks.empty() && !options.WantsTask(TaskKind::kStereo))) {
    throw std::invalid_argument(
        "middlebury2014 ships stereo disparity only; use --tasks stereo");
  }
  CheckChoice(kDataset, "split", options.split, Splits());
  CheckChoice(kDataset, "pass", options.pass, Passes());
  CheckChoice(kDataset, "camera", options.camera, {"left", "right"});
  const std::string pass = options.pass.empty() ? "Q" : options.pass;
  const fs::path folder = options.root / ("training" + pass);
  if (!IsDirectory(folder)) {
    throw FileError(options.root,
                    "holds no training" + pass +
                        "/ folder (MiddEval3 layout: training{Q,H,F}/<Scene>/"
                        "im0.png ...; --pass picks Q, H or F)");
  }
  const bool want_left = options.camera.empty() || options.camera == "left";
  const bool want_right = options.camera.empty() || options.camera == "right";
  std::vector<MiddleburyEntry> entries;
  for (const fs::path& scene_dir : ListDirectory(folder)) {
    if (!IsRegularFile(scene_dir / "disp0GT.pfm")) continue;
    const std::string scene = scene_dir.filename().string();
    const std::string stem = "middlebury2014_" + pass + "_" + scene;
    const std::string key_l2r = MakeSampleKey(stem + "_l2r");
    const std::string key_r2l = MakeSampleKey(stem + "_r2l");
    const bool has_right = IsRegularFile(scene_dir / "disp1GT.pfm");
    auto add = [&](StereoReference reference) {
      const bool left = reference == StereoReference::kLeft;
      MiddleburyEntry entry;
      entry.reference = reference;
      entry.scene = scene;
      entry.image0 = scene_dir / (left ? "im0.png" : "im1.png");
      entry.image1 = scene_dir / (left ? "im1.png" : "im0.png");
      entry.disparity = scene_dir / (left ? "disp0GT.pfm" : "disp1GT.pfm");
      entry.calib = scene_dir / "calib.txt";
      const fs::path mask =
          scene_dir / (left ? "mask0nocc.png" : "mask1nocc.png");
      if (IsRegularFile(mask)) entry.mask = mask;
      entry.planned.key = left ? key_l2r : key_r2l;
      if (has_right) entry.reverse_key = left ? key_r2l : key_l2r;
      entry.planned.dataset = std::string(kDataset);
      entry.planned.task = TaskKind::kStereo;
      entry.planned.source_paths = {
          RelativeToRoot(options.root, entry.image0),
          RelativeToRoot(options.root, entry.image1),
          RelativeToRoot(options.root, entry.disparity),
          RelativeToRoot(options.root, entry.calib)};
      if (!entry.mask.empty()) {
        entry.planned.source_paths.push_back(
            RelativeToRoot(options.root, entry.mask));
      }
      entry.planned.group = pass;
      // Two PNGs (~0.65 MB each at Q) + float32 flow + mask.
      entry.planned.estimated_bytes = 1300000 + 741ull * 497 * 9;
      entries.push_back(std::move(entry));
    };
    if (want_left) add(StereoReference::kLeft);
    if (want_right && has_right) add(StereoReference::kRight);
  }
  if (entries.empty()) {
    throw FileError(folder,
                    "holds no <Scene>/disp0GT.pfm (MiddEval3 training layout)");
  }
  ApplyLimit(entries, options.limit);
  nlohmann::json byte_options = {
      {"tasks", {"stereo"}},
      {"split", "training"},
      {"pass", pass},
      {"camera", options.camera.empty() ? "all" : options.camera},
      {"limit", options.limit},
  };
  return std::make_unique<MiddleburySource>(
      std::move(entries), std::move(byte_options), pass);
}

void SynthMiddlebury(const SynthOptions& options) {
  if (options.out.empty()) {
    throw std::invalid_argument("synth middlebury2014: --out is required");
  }
  if (options.sequences < 1 || options.frames < 1) {
    throw std::invalid_argument(
        "synth middlebury2014: sequences and frames must be >= 1");
  }
  // Motorcycle at quarter resolution (calib.txt of trainingQ/Motorcycle),
  // both views with one K (doffs = 0: the ray caster's rig shares K).
  StereoRig rig;
  rig.camera.width = 741;
  rig.camera.height = 497;
  rig.camera.fx = rig.camera.fy = 999.421;
  rig.camera.cx = 294.182;
  rig.camera.cy = 252.932;
  rig.baseline = 0.193001;
  const Scene scene = MakeSynthScene(options.seed);
  const int scenes = options.sequences * options.frames;
  SynthFrames frames_written(options, static_cast<uint64_t>(scenes));
  for (int i = 0; i < scenes; ++i) {
    const fs::path dir =
        options.out / "trainingQ" / ("Synth" + std::to_string(i) + "");
    std::error_code error;
    fs::create_directories(dir, error);
    if (error) throw FileError(dir, "cannot create folder: " + error.message());
    rig.left_from_world = SynthTrajectory(options.seed, i, 1)[0];
    WritePng(dir / "im0.png", Render(scene, rig.Left()).image);
    WritePng(dir / "im1.png", Render(scene, rig.Right()).image);
    WriteMiddleburyStyleGroundTruth(
        StereoDisparity(scene, rig, StereoReference::kLeft),
        StereoReference::kLeft,
        dir / "disp0GT.pfm",
        dir / "mask0nocc.png");
    WriteMiddleburyStyleGroundTruth(
        StereoDisparity(scene, rig, StereoReference::kRight),
        StereoReference::kRight,
        dir / "disp1GT.pfm",
        dir / "mask1nocc.png");
    MiddleburyCalib calib;
    calib.cam0 = rig.camera.K();
    calib.cam1 = rig.camera.K();
    calib.doffs = 0.0;
    calib.baseline = rig.baseline * 1000.0;
    calib.width = rig.camera.width;
    calib.height = rig.camera.height;
    calib.ndisp = 128;
    std::ofstream out(dir / "calib.txt");
    WriteMiddleburyCalib(out, calib);
    if (!out) throw FileError(dir / "calib.txt", "cannot write");
    frames_written.Written();
  }
}

}  // namespace

const DatasetReader& Middlebury2014Reader() {
  static const DatasetReader reader{&OpenMiddlebury,
                                    &SynthMiddlebury,
                                    Splits(),
                                    Passes(),
                                    {"left", "right"},
                                    "docs/datasets/middlebury2014.md",
                                    {TaskKind::kStereo}};
  return reader;
}

}  // namespace panconvert
