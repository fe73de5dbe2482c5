#include "readers/autoflow.h"

#include "formats/file_error.h"
#include "formats/flo.h"
#include "formats/image.h"
#include "formats/text_util.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <stdexcept>
#include <system_error>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

constexpr std::string_view kDataset = "autoflow";
// Where the reader looks for a validation list when --split-file is not
// given (ptlflow ships its list as ptlflow/data/AutoFlow_val.txt; the
// AutoFlow release itself has none).
constexpr std::string_view kSplitFileName = "AutoFlow_val.txt";
constexpr const char* kValidRule =
    "shipped dense forward.flo: every pixel valid except Middlebury unknowns "
    "(|u| or |v| > 1e9, NaN) and |u| or |v| >= flow_bound_px";

// The four release archives extract to static_40k_png_<k>_of_4/
// (hmorimitsu/ptlflow AutoFlowDataset).
bool IsPartName(const std::string& name) {
  static const std::regex pattern("static_40k_png_[1-4]_of_4");
  return std::regex_match(name, pattern);
}

struct AutoFlowEntry {
  PlannedSample planned;
  SourcePath image0, image1, flow;
  std::string split;  // "train", "val" or "unsplit"
};

class AutoFlowSource : public EntrySampleSource<AutoFlowEntry> {
 public:
  AutoFlowSource(fs::path root,
                 std::vector<AutoFlowEntry> entries,
                 nlohmann::json byte_options)
      : EntrySampleSource(std::move(entries), std::move(byte_options)),
        root_(std::move(root)) {}

 protected:
  Sample ConvertEntry(const AutoFlowEntry& entry) const override {
    FlowField field = ReadFlo(entry.flow);
    SampleImage image0 = ReadSampleImage(entry.image0);
    SampleImage image1 = ReadSampleImage(entry.image1);
    const cv::Size size = field.flow.size();
    CheckSameSize(image0.size, size, RelativeToRoot(root_, entry.image0));
    CheckSameSize(image1.size, size, RelativeToRoot(root_, entry.image1));
    FinalizeFlowField(field);

    Sample sample;
    sample.key = entry.planned.key;
    sample.image0 = std::move(image0.bytes);
    sample.image1 = std::move(image1.bytes);
    sample.image0_ext = image0.ext;
    sample.image1_ext = image1.ext;
    sample.flow = std::move(field);
    sample.meta = BaseSampleMeta(
        entry.planned, entry.split, "", image0.size, image1.size, kValidRule);
    sample.meta["direction"] = "forward";
    sample.meta["part"] =
        entry.image0.path().parent_path().parent_path().filename().string();
    return sample;
  }

 private:
  fs::path root_;
};

// Validation sample names, one per line (blank lines ignored).
std::set<std::string> ReadValidationNames(const fs::path& path) {
  std::ifstream in = OpenTextFile(path);
  std::set<std::string> names;
  std::string line;
  while (std::getline(in, line)) {
    const std::string name(Trim(line));
    if (name.empty()) continue;
    if (name.find('/') != std::string::npos) {
      throw FileError(path,
                      "entry '" + name +
                          "' is not a sample folder name (one name such as "
                          "table_0_batch_1 per line)");
    }
    names.insert(name);
  }
  if (in.bad()) throw FileError(path, "read error");
  if (names.empty()) throw FileError(path, "lists no sample name");
  return names;
}

std::unique_ptr<SampleSource> OpenAutoFlow(const ReaderOptions& options) {
  CheckDatasetRoot(options.root, kDataset);
  if (options.tasks.count(TaskKind::kStereo) > 0 ||
      options.tasks.count(TaskKind::kPosed) > 0) {
    throw std::invalid_argument(
        "autoflow ships optical flow only (no depth, poses or stereo); use "
        "--tasks flow");
  }
  CheckChoice(kDataset, "split", options.split, {"train", "val"});
  CheckChoice(kDataset, "pass", options.pass, {});
  CheckChoice(kDataset, "camera", options.camera, {});
  const fs::path& root = options.root;

  std::vector<fs::path> parts;
  const std::string root_name =
      fs::absolute(root).lexically_normal().filename().string();
  if (IsPartName(root_name)) {
    parts.push_back(root);
  } else {
    parts = ListDirectory(root, IsPartName);
  }
  if (parts.empty()) {
    throw FileError(root,
                    "holds no static_40k_png_<k>_of_4 folder (AutoFlow "
                    "layout static_40k_png_<k>_of_4/<sample>/forward.flo)");
  }

  fs::path split_path = options.split_file;
  if (split_path.empty() && IsRegularFile(root / kSplitFileName)) {
    split_path = root / kSplitFileName;
  }
  if (split_path.empty() && !options.split.empty()) {
    throw FileError(root / kSplitFileName,
                    "not found: --split " + options.split +
                        " needs a validation list (--split-file, e.g. "
                        "ptlflow's AutoFlow_val.txt)");
  }
  std::set<std::string> val_names;
  if (!split_path.empty()) val_names = ReadValidationNames(split_path);

  std::map<std::string, fs::path> seen;
  std::vector<AutoFlowEntry> entries;
  for (const fs::path& part : parts) {
    for (const fs::path& dir : ListDirectory(part)) {
      if (!IsDirectory(dir) || !IsRegularFile(dir / "forward.flo")) continue;
      const std::string name = dir.filename().string();
      const auto [previous, inserted] = seen.emplace(name, dir);
      if (!inserted) {
        throw FileError(dir,
                        "sample name also used by " +
                            previous->second.string() +
                            " (names must be unique across the parts)");
      }
      std::string split = "unsplit";
      if (!split_path.empty()) split = val_names.count(name) ? "val" : "train";
      if (!options.split.empty() && split != options.split) continue;
      AutoFlowEntry e;
      e.image0 = dir / "im0.png";
      e.image1 = dir / "im1.png";
      e.flow = dir / "forward.flo";
      e.split = split;
      e.planned.key =
          MakeSampleKey(std::string(kDataset) + "_" + name + "_0_1");
      e.planned.dataset = std::string(kDataset);
      e.planned.task = TaskKind::kFlow;
      e.planned.source_paths = {RelativeToRoot(root, e.image0),
                                RelativeToRoot(root, e.image1),
                                RelativeToRoot(root, e.flow)};
      e.planned.group = split;
      // Two ~0.5 MB PNGs + float32 flow + mask at 576 x 448.
      e.planned.estimated_bytes = 2 * 500000 + 576 * 448 * 9 + 20000;
      entries.push_back(std::move(e));
    }
  }
  if (entries.empty()) {
    throw FileError(
        root,
        options.split.empty()
            ? std::string("holds no AutoFlow sample folder with "
                          "forward.flo")
            : "holds no AutoFlow sample of --split " + options.split);
  }
  // One shard group per split: train before val, each in folder order.
  std::stable_partition(
      entries.begin(), entries.end(), [](const AutoFlowEntry& e) {
        return e.split != "val";
      });
  ApplyLimit(entries, options.limit);
  nlohmann::json byte_options = {
      {"tasks", {"flow"}},
      {"split", options.split.empty() ? "all" : options.split},
      {"split_file",
       split_path.empty() ? std::string("none")
                          : split_path.filename().generic_string()},
      {"limit", options.limit},
  };
  return std::make_unique<AutoFlowSource>(
      root, std::move(entries), std::move(byte_options));
}

// Synthetic AutoFlow: independent pairs spread over the first two parts,
// RGB PNG images, dense float32 forward.flo, and a validation list in
// ptlflow's format at the root.
void SynthAutoFlow(const SynthOptions& options) {
  if (options.out.empty()) {
    throw std::invalid_argument("synth autoflow: --out is required");
  }
  if (options.sequences < 1 || options.frames < 1) {
    throw std::invalid_argument(
        "synth autoflow: sequences and frames must be >= 1");
  }
  // AutoFlow's image size as released is 576 x 448 [UNCONFIRMED]; the
  // reader takes the size from the files.
  constexpr int kWidth = 576;
  constexpr int kHeight = 448;
  const Scene scene = MakeSynthScene(options.seed);
  PinholeCamera pinhole;
  pinhole.width = kWidth;
  pinhole.height = kHeight;
  pinhole.fx = pinhole.fy = 500.0;
  pinhole.cx = (kWidth - 1) / 2.0;
  pinhole.cy = (kHeight - 1) / 2.0;
  SynthTrajectoryOptions motion;
  motion.step = 0.12;
  motion.turn_degrees = 1.5;
  const int pairs = options.sequences * options.frames;
  std::string val_text;
  SynthFrames frames_written(options, static_cast<uint64_t>(pairs));
  for (int i = 0; i < pairs; ++i) {
    const std::vector<Rigid3d> poses =
        SynthTrajectory(options.seed, i, 2, motion);
    const RayCastCamera camera0(pinhole, poses[0]);
    const RayCastCamera camera1(pinhole, poses[1]);
    const RenderResult render0 = Render(scene, camera0);
    const RenderResult render1 = Render(scene, camera1);
    const CorrespondenceResult match = Correspondence(scene, camera0, camera1);
    // AutoFlow's flow is dense (rendered layers): the geometric flow
    // wherever the point is in front of camera 1; no surface = unknown.
    FlowField flo;
    flo.flow.create(kHeight, kWidth, CV_32FC2);
    flo.valid.create(kHeight, kWidth, CV_8UC1);
    for (int y = 0; y < kHeight; ++y) {
      for (int x = 0; x < kWidth; ++x) {
        const auto status =
            static_cast<CorrespondenceStatus>(match.status.at<uint8_t>(y, x));
        const bool defined = status != CorrespondenceStatus::kNoDepth &&
                             status != CorrespondenceStatus::kBehindTarget;
        const cv::Vec2d f = match.flow.at<cv::Vec2d>(y, x);
        flo.flow.at<cv::Vec2f>(y, x) =
            defined
                ? cv::Vec2f(static_cast<float>(f[0]), static_cast<float>(f[1]))
                : cv::Vec2f(0.0f, 0.0f);
        flo.valid.at<uint8_t>(y, x) = defined ? kValid : kInvalid;
      }
    }
    char part[32], name[48];
    std::snprintf(part, sizeof(part), "static_40k_png_%d_of_4", i % 2 + 1);
    std::snprintf(name, sizeof(name), "table_%d_batch_%d", i / 4, i + 1);
    const fs::path dir = options.out / part / name;
    std::error_code error;
    fs::create_directories(dir, error);
    if (error) throw FileError(dir, "cannot create folder: " + error.message());
    WriteFileBytes(dir / "im0.png", EncodePng(render0.image));
    WriteFileBytes(dir / "im1.png", EncodePng(render1.image));
    WriteFlo(dir / "forward.flo", flo);
    if (i % 3 == 2) val_text += std::string(name) + "\n";
    frames_written.Written();
  }
  if (val_text.empty()) val_text = "table_0_batch_0\n";  // a name not shipped
  WriteFileBytes(options.out / kSplitFileName, AsBytes(val_text));
}

}  // namespace

const DatasetReader& AutoFlowReader() {
  static const DatasetReader reader{&OpenAutoFlow,
                                    &SynthAutoFlow,
                                    {"train", "val"},
                                    {},
                                    {},
                                    "docs/datasets/autoflow.md",
                                    {TaskKind::kFlow},
                                    /*exclusion_file=*/false,
                                    /*split_file=*/true};
  return reader;
}

}  // namespace panconvert
