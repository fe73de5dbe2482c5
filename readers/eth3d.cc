#include "readers/eth3d.h"

#include "core/disparity.h"
#include "formats/camera_text.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/pfm.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "synth/ray_caster.h"
#include "synth/synth_scene.h"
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

constexpr std::string_view kDataset = "eth3d";
constexpr std::string_view kValidRule =
    "disparity finite (inf = unknown) and 0 < d < flow_bound_px; occluded "
    "pixels "
    "stay valid, mask0nocc.png 255 (non-occluded) counted in "
    "nonoccluded_pixels";

const std::vector<std::string_view>& Splits() {
  static const std::vector<std::string_view> splits = {"training"};
  return splits;
}

struct Eth3dEntry {
  PlannedSample planned;
  SourcePath image0, image1, disparity, mask, calib;  // mask may be empty
  StereoReference reference = StereoReference::kLeft;
  std::string scene;
  std::string reverse_key;
};

class Eth3dSource : public EntrySampleSource<Eth3dEntry> {
 public:
  using EntrySampleSource::EntrySampleSource;

 protected:
  Sample ConvertEntry(const Eth3dEntry& entry) const override {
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
      occluded = cv::countNonZero(mask == 255);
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
    if (occluded >= 0) sample.meta["nonoccluded_pixels"] = occluded;
    return sample;
  }
};

std::unique_ptr<SampleSource> OpenEth3d(const ReaderOptions& options) {
  CheckDatasetRoot(options.root, kDataset);
  if (options.tasks.count(TaskKind::kPosed) > 0 ||
      (!options.tasks.empty() && !options.WantsTask(TaskKind::kStereo))) {
    throw std::invalid_argument(
        "eth3d ships stereo disparity only; use --tasks stereo");
  }
  CheckChoice(kDataset, "split", options.split, Splits());
  CheckChoice(kDataset, "pass", options.pass, {});
  CheckChoice(kDataset, "camera", options.camera, {"left"});
  const fs::path images = options.root / "two_view_training";
  if (!IsDirectory(images)) {
    throw FileError(options.root,
                    "holds no two_view_training/ folder (ETH3D layout: "
                    "two_view_training/<scene>/im0.png, im1.png, calib.txt; "
                    "two_view_training_gt/<scene>/disp0GT.pfm)");
  }
  // The GT archive unpacks into two_view_training_gt/; some users merge it
  // into the image folders, which is accepted as well.
  const fs::path gt_root = options.root / "two_view_training_gt";
  std::vector<Eth3dEntry> entries;
  for (const fs::path& scene_dir : ListDirectory(images)) {
    if (!IsDirectory(scene_dir)) continue;
    const std::string scene = scene_dir.filename().string();
    fs::path gt_dir = gt_root / scene;
    if (!IsRegularFile(gt_dir / "disp0GT.pfm")) gt_dir = scene_dir;
    if (!IsRegularFile(gt_dir / "disp0GT.pfm")) continue;
    Eth3dEntry entry;
    entry.reference = StereoReference::kLeft;
    entry.scene = scene;
    entry.image0 = scene_dir / "im0.png";
    entry.image1 = scene_dir / "im1.png";
    entry.disparity = gt_dir / "disp0GT.pfm";
    entry.calib = scene_dir / "calib.txt";
    if (IsRegularFile(gt_dir / "mask0nocc.png")) {
      entry.mask = gt_dir / "mask0nocc.png";
    }
    entry.planned.key = MakeSampleKey("eth3d_" + scene + "_l2r");
    entry.planned.dataset = std::string(kDataset);
    entry.planned.task = TaskKind::kStereo;
    entry.planned.source_paths = {RelativeToRoot(options.root, entry.image0),
                                  RelativeToRoot(options.root, entry.image1),
                                  RelativeToRoot(options.root, entry.disparity),
                                  RelativeToRoot(options.root, entry.calib)};
    if (!entry.mask.empty()) {
      entry.planned.source_paths.push_back(
          RelativeToRoot(options.root, entry.mask));
    }
    // Two grey PNGs (~0.3 MB each) + float32 flow + mask of ~940x490.
    entry.planned.estimated_bytes = 600000 + 940ull * 490 * 9;
    entries.push_back(std::move(entry));
  }
  if (entries.empty()) {
    throw FileError(images,
                    "holds no <scene> with disp0GT.pfm (in "
                    "two_view_training_gt/<scene>/ or beside the images)");
  }
  ApplyLimit(entries, options.limit);
  nlohmann::json byte_options = {
      {"tasks", {"stereo"}},
      {"split", "training"},
      {"limit", options.limit},
  };
  return std::make_unique<Eth3dSource>(std::move(entries),
                                       std::move(byte_options));
}

void SynthEth3d(const SynthOptions& options) {
  if (options.out.empty()) {
    throw std::invalid_argument("synth eth3d: --out is required");
  }
  if (options.sequences < 1 || options.frames < 1) {
    throw std::invalid_argument(
        "synth eth3d: sequences and frames must be >= 1");
  }
  // A low-res two-view sized rig (the real scenes vary around 940x490 with
  // f ~ 540 px and a baseline ~ 6 cm; the reader relies on none of it).
  StereoRig rig;
  rig.camera.width = 752;
  rig.camera.height = 480;
  rig.camera.fx = rig.camera.fy = 540.0;
  rig.camera.cx = 375.5;
  rig.camera.cy = 239.5;
  rig.baseline = 0.06;
  const Scene scene = MakeSynthScene(options.seed);
  const int scenes = options.sequences * options.frames;
  SynthFrames frames_written(options, static_cast<uint64_t>(scenes));
  for (int i = 0; i < scenes; ++i) {
    const std::string name = "synth_" + std::to_string(i);
    const fs::path dir = options.out / "two_view_training" / name;
    const fs::path gt = options.out / "two_view_training_gt" / name;
    for (const fs::path& folder : {dir, gt}) {
      std::error_code error;
      fs::create_directories(folder, error);
      if (error) {
        throw FileError(folder, "cannot create folder: " + error.message());
      }
    }
    rig.left_from_world = SynthTrajectory(options.seed, i, 1)[0];
    // ETH3D's two-view images are greyscale.
    cv::Mat grey0, grey1;
    cv::cvtColor(Render(scene, rig.Left()).image, grey0, cv::COLOR_BGR2GRAY);
    cv::cvtColor(Render(scene, rig.Right()).image, grey1, cv::COLOR_BGR2GRAY);
    WritePng(dir / "im0.png", grey0);
    WritePng(dir / "im1.png", grey1);
    const StereoResult stereo =
        StereoDisparity(scene, rig, StereoReference::kLeft);
    WriteMiddleburyStyleGroundTruth(stereo,
                                    StereoReference::kLeft,
                                    gt / "disp0GT.pfm",
                                    gt / "mask0nocc.png");
    MiddleburyCalib calib;
    calib.cam0 = rig.camera.K();
    calib.cam1 = rig.camera.K();
    calib.doffs = 0.0;
    calib.baseline = rig.baseline * 1000.0;
    calib.width = rig.camera.width;
    calib.height = rig.camera.height;
    calib.ndisp = 64;
    std::ofstream out(dir / "calib.txt");
    WriteMiddleburyCalib(out, calib);
    if (!out) throw FileError(dir / "calib.txt", "cannot write");
    frames_written.Written();
  }
}

}  // namespace

const DatasetReader& Eth3dReader() {
  static const DatasetReader reader{&OpenEth3d,
                                    &SynthEth3d,
                                    Splits(),
                                    {},
                                    {"left"},
                                    "docs/datasets/eth3d.md",
                                    {TaskKind::kStereo}};
  return reader;
}

}  // namespace panconvert
