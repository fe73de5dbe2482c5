#include "readers/crestereo.h"

#include "core/disparity.h"
#include "core/random.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/png16.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

constexpr std::string_view kDataset = "crestereo";
// The subsets in the authors' order (dataset_download.sh). A function-local
// static: the registry may ask for the reader during static initialisation.
const std::vector<std::string_view>& Subsets() {
  static const std::vector<std::string_view> subsets = {
      "tree", "shapenet", "reflective", "hole"};
  return subsets;
}
constexpr std::string_view kLeftSuffix = "_left.jpg";
constexpr std::string_view kValidRule =
    "disparity value / 32 > 0 (0 = no disparity) and < flow_bound_px";

bool EndsWith(const std::string& text, std::string_view suffix) {
  return text.size() > suffix.size() &&
         text.compare(text.size() - suffix.size(), suffix.size(), suffix) == 0;
}

bool HoldsSubsets(const fs::path& folder) {
  std::error_code error;
  for (std::string_view subset : Subsets()) {
    if (fs::is_directory(folder / subset, error)) return true;
  }
  return false;
}

struct CreStereoEntry {
  PlannedSample planned;
  SourcePath image0, image1, disparity;
  StereoReference reference = StereoReference::kLeft;
  std::string subset;
  std::string reverse_key;
};

class CreStereoSource : public EntrySampleSource<CreStereoEntry> {
 public:
  using EntrySampleSource::EntrySampleSource;

 protected:
  Sample ConvertEntry(const CreStereoEntry& entry) const override {
    const ScalarField disparity =
        ReadScaledPng(entry.disparity, kCreStereoDisparityEncoding);
    SampleImage image0 = ReadSampleImage(entry.image0);
    SampleImage image1 = ReadSampleImage(entry.image1);
    const cv::Size size = disparity.values.size();
    CheckSameSize(image0.size, size, entry.planned.key + " img0");
    CheckSameSize(image1.size, size, entry.planned.key + " img1");
    // Both maps hold positive disparities: the left one F = (-d, 0), the
    // right one F = (+d, 0) (DESIGN.md §2); 0 decodes as invalid.
    FlowField field = DisparityToFlow(disparity.values, entry.reference);
    // Already final (DisparityToFlow holds FinalizeFlowField's rules).

    const bool left = entry.reference == StereoReference::kLeft;
    Sample sample = MakeSample(entry.planned,
                               entry.subset,
                               entry.reverse_key,
                               std::move(image0),
                               std::move(image1),
                               std::move(field),
                               kValidRule);
    sample.meta["subset"] = entry.subset;
    sample.meta["camera"] = left ? "left" : "right";
    sample.meta["reference"] = left ? "left" : "right";
    sample.meta["disparity_source"] = "disparity";
    sample.meta["disparity_encoding"] = "uint16 png, value / 32 px";
    sample.meta["camera_model"] = "pinhole";
    // The dataset ships no intrinsics or baseline (docs/datasets/crestereo.md).
    return sample;
  }
};

std::unique_ptr<SampleSource> OpenCreStereo(const ReaderOptions& options) {
  CheckDatasetRoot(options.root, kDataset);
  if (options.tasks.count(TaskKind::kPosed) > 0) {
    throw std::invalid_argument(
        "crestereo has no posed pairs (no depth or camera poses); use --tasks "
        "stereo");
  }
  if (!options.WantsTask(TaskKind::kStereo)) {
    throw std::invalid_argument(
        "crestereo ships stereo disparity only; --tasks without stereo selects "
        "nothing");
  }
  CheckChoice(kDataset, "split", options.split, Subsets());
  CheckChoice(kDataset, "pass", options.pass, {});
  CheckChoice(kDataset, "camera", options.camera, {"left", "right"});
  const fs::path folder = FindCreStereoFolder(options.root);
  const bool want_left = options.camera.empty() || options.camera == "left";
  const bool want_right = options.camera.empty() || options.camera == "right";

  std::vector<CreStereoEntry> entries;
  for (std::string_view subset_view : Subsets()) {
    const std::string subset(subset_view);
    if (!options.split.empty() && options.split != subset) continue;
    const fs::path subset_dir = folder / subset;
    std::error_code error;
    if (!fs::is_directory(subset_dir, error)) continue;
    // The authors glob recursively (dataset.py "**/*_left.jpg"); the shipped
    // tars unpack flat into the subset folder, but sub-folders are accepted.
    std::vector<fs::path> lefts;
    fs::recursive_directory_iterator it(subset_dir, error), end;
    if (error) {
      throw FileError(subset_dir, "cannot list folder: " + error.message());
    }
    for (; it != end; it.increment(error)) {
      if (error) {
        throw FileError(subset_dir, "cannot list folder: " + error.message());
      }
      const std::string name = it->path().filename().string();
      if (EndsWith(name, kLeftSuffix)) lefts.push_back(it->path());
    }
    std::sort(lefts.begin(), lefts.end());
    for (const fs::path& left_image : lefts) {
      const std::string relative = RelativeToRoot(subset_dir, left_image);
      const std::string prefix =
          relative.substr(0, relative.size() - kLeftSuffix.size());
      const fs::path base = subset_dir / prefix;
      const fs::path right_image = base.string() + "_right.jpg";
      const fs::path left_disp = base.string() + "_left.disp.png";
      const fs::path right_disp = base.string() + "_right.disp.png";
      const std::string stem = "crestereo_" + subset + "_" + prefix;
      const std::string key_l2r = MakeSampleKey(stem + "_l2r");
      const std::string key_r2l = MakeSampleKey(stem + "_r2l");
      auto add = [&](StereoReference reference) {
        const bool left = reference == StereoReference::kLeft;
        CreStereoEntry entry;
        entry.reference = reference;
        entry.subset = subset;
        entry.image0 = left ? left_image : right_image;
        entry.image1 = left ? right_image : left_image;
        entry.disparity = left ? left_disp : right_disp;
        entry.reverse_key = left ? key_r2l : key_l2r;
        entry.planned.key = left ? key_l2r : key_r2l;
        entry.planned.dataset = std::string(kDataset);
        entry.planned.task = TaskKind::kStereo;
        entry.planned.source_paths = {
            RelativeToRoot(options.root, entry.image0),
            RelativeToRoot(options.root, entry.image1),
            RelativeToRoot(options.root, entry.disparity)};
        entry.planned.group = subset;
        // Two 1920x1080 JPEGs (~0.6 MB each) + float32 flow + mask.
        entry.planned.estimated_bytes = 1200000 + 1920ull * 1080 * 8 + 50000;
        entries.push_back(std::move(entry));
      };
      if (want_left) add(StereoReference::kLeft);
      if (want_right) add(StereoReference::kRight);
    }
  }
  if (entries.empty()) {
    throw FileError(folder,
                    options.split.empty()
                        ? "holds no <subset>/<prefix>_left.jpg "
                          "(CREStereo layout)"
                        : "holds no " + options.split +
                              "/<prefix>_left.jpg for --split " +
                              options.split);
  }
  ApplyLimit(entries, options.limit);
  nlohmann::json byte_options = {
      {"tasks", {"stereo"}},
      {"split", options.split.empty() ? "all" : options.split},
      {"camera", options.camera.empty() ? "all" : options.camera},
      {"limit", options.limit},
  };
  return std::make_unique<CreStereoSource>(std::move(entries),
                                           std::move(byte_options));
}

// A UUID-shaped prefix (8-4-4-4-12 hex digits) as the real files have,
// deterministic in (seed, index).
std::string SynthPrefix(uint64_t seed, int index) {
  SplitMix64 random = SplitMix64::FromSeedAndKey(
      seed, "crestereo_prefix_" + std::to_string(index));
  const uint64_t a = random.Next(), b = random.Next();
  char text[40];
  std::snprintf(text,
                sizeof(text),
                "%08x-%04x-%04x-%04x-%012llx",
                static_cast<unsigned>(a >> 32),
                static_cast<unsigned>((a >> 16) & 0xffff),
                static_cast<unsigned>(a & 0xffff),
                static_cast<unsigned>(b >> 48),
                static_cast<unsigned long long>(b & 0xffffffffffffULL));
  return text;
}

// Positive disparity of `reference`'s view from the exact correspondence to
// the other view, quantised to 1/32 px. CREStereo's rendered maps are dense
// (occluded pixels carry their disparity too), so every pixel whose point
// lies in front of the other camera gets a value; 0 only where none exists.
cv::Mat QuantisedDisparity(const StereoResult& stereo,
                           StereoReference reference) {
  const cv::Mat& flow = stereo.correspondence.flow;
  const cv::Mat& status = stereo.correspondence.status;
  cv::Mat raw(flow.size(), CV_16UC1, cv::Scalar(0));
  for (int y = 0; y < flow.rows; ++y) {
    for (int x = 0; x < flow.cols; ++x) {
      const auto s =
          static_cast<CorrespondenceStatus>(status.at<uint8_t>(y, x));
      if (s != CorrespondenceStatus::kValid &&
          s != CorrespondenceStatus::kOutOfView &&
          s != CorrespondenceStatus::kOccluded) {
        continue;
      }
      const double u = flow.at<cv::Vec2d>(y, x)[0];
      const double d = reference == StereoReference::kLeft ? -u : u;
      const double code = std::round(d * 32.0);
      if (code >= 1.0 && code <= 65535.0) {
        raw.at<uint16_t>(y, x) = static_cast<uint16_t>(code);
      }
    }
  }
  return raw;
}

void SynthCreStereo(const SynthOptions& options) {
  if (options.out.empty()) {
    throw std::invalid_argument("synth crestereo: --out is required");
  }
  if (options.sequences < 1 || options.frames < 1) {
    throw std::invalid_argument(
        "synth crestereo: sequences and frames must be >= 1");
  }
  // CREStereo has no fixed intrinsics (and none shipped); the real images are
  // 1920x1080, a smaller 16:9 size keeps synth fast.
  StereoRig rig;
  rig.camera.width = 640;
  rig.camera.height = 360;
  rig.camera.fx = rig.camera.fy = 560.0;
  rig.camera.cx = 319.5;
  rig.camera.cy = 179.5;
  rig.baseline = 0.25;
  const Scene scene = MakeSynthScene(options.seed);
  const int pairs = options.sequences * options.frames;
  SynthFrames frames_written(options, static_cast<uint64_t>(pairs));
  for (int i = 0; i < pairs; ++i) {
    const fs::path subset_dir =
        options.out / std::string(Subsets()[static_cast<size_t>(i) % 4]);
    std::error_code error;
    fs::create_directories(subset_dir, error);
    if (error) {
      throw FileError(subset_dir, "cannot create folder: " + error.message());
    }
    rig.left_from_world = SynthTrajectory(options.seed, i, 1)[0];
    const RayCastCamera left = rig.Left(), right = rig.Right();
    const StereoResult from_left =
        StereoDisparity(scene, rig, StereoReference::kLeft);
    const StereoResult from_right =
        StereoDisparity(scene, rig, StereoReference::kRight);
    const std::string base =
        (subset_dir / SynthPrefix(options.seed, i)).string();
    WriteFileBytes(base + "_left.jpg", EncodeJpeg(Render(scene, left).image));
    WriteFileBytes(base + "_right.jpg", EncodeJpeg(Render(scene, right).image));
    WriteFileBytes(
        base + "_left.disp.png",
        EncodePng(QuantisedDisparity(from_left, StereoReference::kLeft)));
    WriteFileBytes(
        base + "_right.disp.png",
        EncodePng(QuantisedDisparity(from_right, StereoReference::kRight)));
    frames_written.Written();
  }
}

}  // namespace

fs::path FindCreStereoFolder(const fs::path& root) {
  if (HoldsSubsets(root)) return root;
  if (HoldsSubsets(root / "crestereo")) return root / "crestereo";
  throw FileError(root,
                  "holds none of tree/, shapenet/, reflective/, hole/ (nor "
                  "crestereo/ with them): not a CREStereo root");
}

const DatasetReader& CreStereoReader() {
  static const DatasetReader reader{&OpenCreStereo,
                                    &SynthCreStereo,
                                    Subsets(),
                                    {},
                                    {"left", "right"},
                                    "docs/datasets/crestereo.md",
                                    {TaskKind::kStereo}};
  return reader;
}

}  // namespace panconvert
