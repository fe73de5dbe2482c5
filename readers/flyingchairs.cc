#include "readers/flyingchairs.h"

#include "formats/file_error.h"
#include "formats/flo.h"
#include "formats/image.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <opencv2/core.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

constexpr std::string_view kDataset = "flyingchairs";
constexpr std::string_view kSplitFileName = "FlyingChairs_train_val.txt";
constexpr std::string_view kFlowSuffix = "_flow.flo";
constexpr std::string_view kValidRule =
    "shipped dense .flo: every pixel valid except Middlebury unknowns "
    "(|u| or |v| > 1e9, NaN) and |u| or |v| >= flow_bound_px";
// Native size (FlowNet paper; the real pairs in ../shared/realdata agree).
constexpr int kWidth = 512;
constexpr int kHeight = 384;

// True for "NNNNN_flow.flo" with a non-empty all-digit NNNNN.
bool IsFlowName(const std::string& name) {
  if (name.size() <= kFlowSuffix.size()) return false;
  if (name.compare(name.size() - kFlowSuffix.size(),
                   kFlowSuffix.size(),
                   kFlowSuffix) != 0) {
    return false;
  }
  const std::string stem = name.substr(0, name.size() - kFlowSuffix.size());
  return std::all_of(stem.begin(), stem.end(), [](unsigned char c) {
    return std::isdigit(c) != 0;
  });
}

// The pair number of "NNNNN_img1.ppm", "NNNNN_img2.ppm" or "NNNNN_flow.flo";
// empty for any other name.
std::string PairNumberOf(const std::string& name) {
  for (std::string_view suffix : {kFlowSuffix,
                                  std::string_view("_img1.ppm"),
                                  std::string_view("_img2.ppm")}) {
    if (name.size() <= suffix.size() ||
        name.compare(name.size() - suffix.size(), suffix.size(), suffix) != 0) {
      continue;
    }
    const std::string stem = name.substr(0, name.size() - suffix.size());
    if (std::all_of(stem.begin(), stem.end(), [](unsigned char c) {
          return std::isdigit(c) != 0;
        })) {
      return stem;
    }
  }
  return {};
}

bool HoldsChairsData(const fs::path& release) {
  std::error_code error;
  const fs::path data = release / "data";
  if (!fs::is_directory(data, error)) return false;
  for (fs::directory_iterator it(data, error), end; !error && it != end;
       it.increment(error)) {
    if (IsFlowName(it->path().filename().string())) return true;
  }
  return false;
}

// The authors' split file: one integer per pair, 1 = train, 2 = validation;
// entry k (1-based, in file order) belongs to pair number k. RAFT reads the
// same file by position in the sorted list of flows, which is the same thing
// for the complete release (00001 ... 22872).
std::vector<int> ReadSplitFile(const fs::path& path) {
  std::ifstream in = OpenTextFile(path);
  std::vector<int> values;
  std::string token;
  while (in >> token) {
    if (token != "1" && token != "2") {
      throw FileError(path,
                      "entry " + std::to_string(values.size() + 1) + " is '" +
                          token +
                          "'; a split file holds only 1 (train) and 2 "
                          "(validation)");
    }
    values.push_back(token == "1" ? 1 : 2);
  }
  if (in.bad()) throw FileError(path, "read error");
  if (values.empty()) throw FileError(path, "split file holds no entries");
  return values;
}

struct ChairsEntry {
  PlannedSample planned;
  SourcePath image1, image2, flow;
  std::string split;  // "train", "val" or "unsplit"
};

class FlyingChairsSource : public EntrySampleSource<ChairsEntry> {
 public:
  using EntrySampleSource::EntrySampleSource;

 protected:
  Sample ConvertEntry(const ChairsEntry& entry) const override {
    FlowField field = ReadFlo(entry.flow);
    SampleImage image0 = ReadSampleImage(entry.image1);
    SampleImage image1 = ReadSampleImage(entry.image2);
    const cv::Size size = field.flow.size();
    // The reasons name both files: either may be the wrong one.
    CheckSameSize(
        image0.size,
        size,
        entry.planned.source_paths[0] + " vs " + entry.planned.source_paths[2]);
    CheckSameSize(
        image1.size,
        size,
        entry.planned.source_paths[1] + " vs " + entry.planned.source_paths[2]);
    FinalizeFlowField(field);
    // FlyingChairs flow is dense (rendered; the real pairs hold no unknowns):
    // a file without a single defined vector is damaged ground truth, not a
    // sample to train on. Isolated unknowns stay invalid pixels (kValidRule).
    if (cv::countNonZero(field.valid) == 0) {
      throw FileError(
          entry.flow,
          "no pixel holds a defined flow vector (all NaN, "
          "Middlebury unknowns or >= flow_bound_px); FlyingChairs flow "
          "is dense");
    }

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
    // PPM is not storable as is (DESIGN.md §3): encoded once to PNG.
    sample.meta["image_source_format"] = image0.reencoded ? "ppm" : image0.ext;
    sample.meta["images_reencoded"] = image0.reencoded || image1.reencoded;
    return sample;
  }
};

std::unique_ptr<SampleSource> OpenFlyingChairs(const ReaderOptions& options) {
  CheckDatasetRoot(options.root, kDataset);
  if (options.tasks.count(TaskKind::kPosed) > 0) {
    throw std::invalid_argument(
        "flyingchairs has no posed pairs (no depth or camera poses); use "
        "--tasks flow");
  }
  if (!options.WantsTask(TaskKind::kFlow)) {
    throw std::invalid_argument(
        "flyingchairs ships optical flow only; --tasks without flow selects "
        "nothing");
  }
  CheckChoice(kDataset, "split", options.split, {"train", "val"});
  CheckChoice(kDataset, "pass", options.pass, {});
  CheckChoice(kDataset, "camera", options.camera, {});

  const fs::path release = FindFlyingChairsRelease(options.root);
  const fs::path data = release / "data";

  // Split file: the option, else the authors' file beside data/.
  fs::path split_path = options.split_file;
  if (split_path.empty()) {
    // Beside data/ (inside FlyingChairs_release), else in the given root.
    for (const fs::path& shipped :
         {release / kSplitFileName, options.root / kSplitFileName}) {
      std::error_code error;
      if (fs::exists(shipped, error)) {
        split_path = shipped;
        break;
      }
    }
  }
  if (split_path.empty() && !options.split.empty()) {
    throw FileError(release / kSplitFileName,
                    "not found: --split " + options.split +
                        " needs the authors' split file (or --split-file)");
  }
  std::vector<int> split_values;
  if (!split_path.empty()) split_values = ReadSplitFile(split_path);

  // A pair is enumerated when any of its three files is present, so that a
  // pair with a missing flow or image is rejected naming the missing file
  // instead of vanishing from the count. Order: the flow files' names.
  std::vector<std::string> numbers;
  for (const fs::path& file : ListDirectory(data, [](const std::string& name) {
         return !PairNumberOf(name).empty();
       })) {
    numbers.push_back(PairNumberOf(file.filename().string()));
  }
  std::sort(numbers.begin(),
            numbers.end(),
            [](const std::string& a, const std::string& b) {
              return a + std::string(kFlowSuffix) <
                     b + std::string(kFlowSuffix);
            });
  numbers.erase(std::unique(numbers.begin(), numbers.end()), numbers.end());
  std::vector<ChairsEntry> entries;
  entries.reserve(numbers.size());
  for (const std::string& number : numbers) {
    const fs::path flow = data / (number + std::string(kFlowSuffix));
    std::string split = "unsplit";
    if (!split_values.empty()) {
      // Pair numbers start at 1; a number beyond the file is an error of the
      // file (or of the folder), never a silent default.
      const unsigned long long k = number.size() <= 9 ? std::stoull(number) : 0;
      if (k == 0 || k > split_values.size()) {
        throw FileError(
            split_path,
            "holds " + std::to_string(split_values.size()) + " entries but " +
                RelativeToRoot(options.root, flow) + " is pair " + number);
      }
      split = split_values[k - 1] == 1 ? "train" : "val";
    }
    if (!options.split.empty() && split != options.split) continue;

    ChairsEntry entry;
    entry.flow = flow;
    entry.image1 = data / (number + "_img1.ppm");
    entry.image2 = data / (number + "_img2.ppm");
    entry.split = split;
    entry.planned.key = MakeSampleKey("flyingchairs_" + number + "_1_2");
    entry.planned.dataset = std::string(kDataset);
    entry.planned.task = TaskKind::kFlow;
    entry.planned.source_paths = {RelativeToRoot(options.root, entry.image1),
                                  RelativeToRoot(options.root, entry.image2),
                                  RelativeToRoot(options.root, flow)};
    entry.planned.group = split;
    // Two PNGs of 512x384 RGB (~0.45 MB each) + float32 flow + mask.
    entry.planned.estimated_bytes =
        2 * 450000 + uint64_t{kWidth} * kHeight * 8 + 20000;
    entries.push_back(std::move(entry));
  }
  if (entries.empty()) {
    throw FileError(split_path,
                    "lists no pair of " + RelativeToRoot(options.root, data) +
                        " as --split " + options.split);
  }
  // The shard pipeline starts a new shard whenever the group changes, and the
  // 640 validation pairs are scattered among the 22,872: train pairs first,
  // then val, each in pair order, keeps every split contiguous.
  std::stable_partition(
      entries.begin(), entries.end(), [](const ChairsEntry& entry) {
        return entry.split != "val";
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
  return std::make_unique<FlyingChairsSource>(std::move(entries),
                                              std::move(byte_options));
}

// Synthetic FlyingChairs: independent pairs (each its own short camera move,
// larger than the trajectory default, as chairs move several pixels), PPM
// images, dense float32 .flo and the authors' split-file format.
void SynthFlyingChairs(const SynthOptions& options) {
  if (options.out.empty()) {
    throw std::invalid_argument("synth flyingchairs: --out is required");
  }
  if (options.sequences < 1 || options.frames < 1) {
    throw std::invalid_argument(
        "synth flyingchairs: sequences and frames must be >= 1");
  }
  const fs::path data = options.out / "data";
  std::error_code error;
  fs::create_directories(data, error);
  if (error) throw FileError(data, "cannot create folder: " + error.message());

  const Scene scene = MakeSynthScene(options.seed);
  // FlyingChairs ships no intrinsics; any pinhole of the native size works.
  PinholeCamera pinhole;
  pinhole.width = kWidth;
  pinhole.height = kHeight;
  pinhole.fx = pinhole.fy = 480.0;
  pinhole.cx = (kWidth - 1) / 2.0;
  pinhole.cy = (kHeight - 1) / 2.0;
  SynthTrajectoryOptions motion;
  motion.step = 0.12;
  motion.turn_degrees = 1.5;

  const int pairs = options.sequences * options.frames;
  std::string split_text;
  SynthFrames frames_written(options, static_cast<uint64_t>(pairs));
  for (int i = 0; i < pairs; ++i) {
    const std::vector<Rigid3d> poses =
        SynthTrajectory(options.seed, i, 2, motion);
    const RayCastCamera camera0(pinhole, poses[0]);
    const RayCastCamera camera1(pinhole, poses[1]);
    const RenderResult render0 = Render(scene, camera0);
    const RenderResult render1 = Render(scene, camera1);
    const CorrespondenceResult match = Correspondence(scene, camera0, camera1);
    // FlyingChairs flow is dense: the geometric flow wherever the point lies
    // in front of camera 1 (occluded and out-of-view pixels included); only
    // pixels without any correspondence are Middlebury unknowns.
    FlowField flo;
    flo.flow.create(kHeight, kWidth, CV_32FC2);
    flo.valid.create(kHeight, kWidth, CV_8UC1);
    for (int y = 0; y < kHeight; ++y) {
      for (int x = 0; x < kWidth; ++x) {
        const auto status =
            static_cast<CorrespondenceStatus>(match.status.at<uint8_t>(y, x));
        const bool defined = status == CorrespondenceStatus::kValid ||
                             status == CorrespondenceStatus::kOutOfView ||
                             status == CorrespondenceStatus::kOccluded;
        const cv::Vec2d f = match.flow.at<cv::Vec2d>(y, x);
        flo.flow.at<cv::Vec2f>(y, x) =
            defined
                ? cv::Vec2f(static_cast<float>(f[0]), static_cast<float>(f[1]))
                : cv::Vec2f(0.0f, 0.0f);
        flo.valid.at<uint8_t>(y, x) = defined ? kValid : kInvalid;
      }
    }
    char number[16];
    std::snprintf(number, sizeof(number), "%05d", i + 1);
    WriteFileBytes(data / (std::string(number) + "_img1.ppm"),
                   EncodePnm(render0.image));
    WriteFileBytes(data / (std::string(number) + "_img2.ppm"),
                   EncodePnm(render1.image));
    WriteFlo(data / (std::string(number) + "_flow.flo"), flo);
    // Every third pair is validation, as a small stand-in for the 640 / 22872
    // of the authors' file.
    split_text += (i % 3 == 2) ? "2\n" : "1\n";
    frames_written.Written();
  }
  WriteFileBytes(options.out / kSplitFileName, AsBytes(split_text));
}

}  // namespace

fs::path FindFlyingChairsRelease(const fs::path& root) {
  if (HoldsChairsData(root)) return root;
  const fs::path nested = root / "FlyingChairs_release";
  if (HoldsChairsData(nested)) return nested;
  throw FileError(root,
                  "holds neither data/NNNNN_flow.flo nor "
                  "FlyingChairs_release/data/NNNNN_flow.flo (FlyingChairs "
                  "layout)");
}

const DatasetReader& FlyingChairsReader() {
  static const DatasetReader reader{&OpenFlyingChairs,
                                    &SynthFlyingChairs,
                                    {"train", "val"},
                                    {},
                                    {},
                                    "docs/datasets/flyingchairs.md",
                                    {TaskKind::kFlow},
                                    /*exclusion_file=*/false,
                                    /*split_file=*/true};
  return reader;
}

}  // namespace panconvert
