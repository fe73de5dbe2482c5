#include "readers/eth3d.h"

#include "formats/file_error.h"
#include "readers/middlebury_style.h"
#include "synth/eth3d.h"

#include <string>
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
  MiddleburyStylePair pair;  // left reference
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
            .cameras = {"left"},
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
  SampleParts parts = ConvertMiddleburyStylePair(
      entry.pair, entry.planned.key, {255, "nonoccluded_pixels"});
  parts.valid_rule = kValidRule;
  parts.meta["scene"] = entry.scene;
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
    MiddleburyStylePair& pair = entry.pair;
    pair.image0 = scene_dir / "im0.png";
    pair.image1 = scene_dir / "im1.png";
    pair.disparity = gt_dir / "disp0GT.pfm";
    pair.calib = scene_dir / "calib.txt";
    if (IsRegularFile(gt_dir / "mask0nocc.png")) {
      pair.mask = gt_dir / "mask0nocc.png";
    }
    entry.planned.key = MakeSampleKey("eth3d_" + scene + "_l2r");
    entry.planned.task = TaskKind::kStereo;
    entry.planned.source_paths = MiddleburyStyleSourcePaths(options.root, pair);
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
