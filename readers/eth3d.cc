#include "readers/eth3d.h"

#include "core/disparity.h"
#include "formats/camera_text.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/pfm.h"
#include "synth/eth3d.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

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

struct Eth3dEntry {
  PlannedSample planned;
  SourcePath image0, image1, disparity, mask, calib;  // mask may be empty
  std::string scene;
};

class Eth3d final : public EntryReader<Eth3dEntry> {
 public:
  Eth3d()
      : EntryReader(ReaderSpec{
            .name = kDataset,
            .display_name = "ETH3D two-view",
            .role = DatasetRole::kEvaluation,
            .tasks = {TaskKind::kStereo},
            .layout = "two_view_training/<scene>/im0.png, im1.png, "
                      "disp0GT.pfm, mask0nocc.png",
            .docs = "docs/datasets/eth3d.md",
            .splits = {"training"},
            .passes = {},
            .cameras = {"left"},
            .cameras_by_name = false,
            .exclusion_file = false,
            .split_file = false,
            .options = {},
            .synth = &SynthEth3d,
        }) {}

 protected:
  std::vector<Eth3dEntry> Enumerate(
      const ReaderOptions& options) const override;
  SampleParts Convert(const Eth3dEntry& entry) const override;
  nlohmann::json ByteOptions(const ReaderOptions& options) const override {
    return {
        {"tasks", {"stereo"}}, {"split", "training"}, {"limit", options.limit}};
  }
};

SampleParts Eth3d::Convert(const Eth3dEntry& entry) const {
  const PfmImage disparity = ReadPfm(entry.disparity);
  if (disparity.header.channels != 1) {
    throw FileError(entry.disparity,
                    "has " + std::to_string(disparity.header.channels) +
                        " channels, expected a 1-channel disparity (Pf)");
  }
  const MiddleburyCalib calib = ReadMiddleburyCalib(entry.calib);
  SampleParts parts;
  // Unknown = +inf: DisparityToFlow marks non-finite and d <= 0 invalid and
  // holds FinalizeFlowField's rules.
  parts.flow = DisparityToFlow(disparity.data, StereoReference::kLeft);
  parts.flow_final = true;
  int64_t nonoccluded = -1;
  if (!entry.mask.empty()) {
    const cv::Mat mask = ReadImage(entry.mask, cv::IMREAD_GRAYSCALE);
    CheckSameSize(
        mask.size(), parts.flow.flow.size(), entry.planned.key + " mask");
    nonoccluded = cv::countNonZero(mask == 255);
  }
  parts.image0 = ReadSampleImage(entry.image0);
  parts.image1 = ReadSampleImage(entry.image1);
  parts.split = "training";
  parts.valid_rule = kValidRule;
  nlohmann::json& meta = parts.meta;
  meta["role"] = "evaluation";
  meta["scene"] = entry.scene;
  meta["camera"] = "left";
  meta["reference"] = "left";
  meta["disparity_source"] = "disparity";
  meta["camera_model"] = "pinhole";
  // calib.txt as stored (Middlebury's pixel origin is not stated; the
  // principal points are copied unchanged).
  const Matrix3d& k0 = calib.cam0;
  const Matrix3d& k1 = calib.cam1;
  meta["K0"] = CameraMatrixJson(k0(0, 0), k0(1, 1), k0(0, 2), k0(1, 2));
  meta["K1"] = CameraMatrixJson(k1(0, 0), k1(1, 1), k1(0, 2), k1(1, 2));
  meta["focal_px"] = calib.cam0(0, 0);
  meta["baseline"] = calib.baseline / 1000.0;  // mm -> m
  meta["baseline_unit"] = "m";
  // Z = baseline f / (d + doffs): doffs matters for depth only; the flow
  // between the rectified images is (-d, 0).
  meta["doffs"] = calib.doffs;
  if (nonoccluded >= 0) meta["nonoccluded_pixels"] = nonoccluded;
  return parts;
}

std::vector<Eth3dEntry> Eth3d::Enumerate(const ReaderOptions& options) const {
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
    entry.scene = scene;
    entry.image0 = scene_dir / "im0.png";
    entry.image1 = scene_dir / "im1.png";
    entry.disparity = gt_dir / "disp0GT.pfm";
    entry.calib = scene_dir / "calib.txt";
    if (IsRegularFile(gt_dir / "mask0nocc.png")) {
      entry.mask = gt_dir / "mask0nocc.png";
    }
    entry.planned.key = MakeSampleKey("eth3d_" + scene + "_l2r");
    entry.planned.task = TaskKind::kStereo;
    for (const SourcePath* path : {&entry.image0,
                                   &entry.image1,
                                   &entry.disparity,
                                   &entry.calib,
                                   &entry.mask}) {
      if (path->empty()) continue;
      entry.planned.source_paths.push_back(RelativeToRoot(options.root, *path));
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
  return entries;
}

}  // namespace

const Reader& Eth3dReader() {
  static const Eth3d reader;
  return reader;
}

}  // namespace panconvert
