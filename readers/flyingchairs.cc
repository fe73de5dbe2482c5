#include "readers/flyingchairs.h"

#include "formats/file_error.h"
#include "formats/flo.h"
#include "formats/image.h"
#include "synth/flyingchairs.h"

#include <opencv2/core.hpp>

#include <algorithm>
#include <cctype>
#include <fstream>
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
constexpr uint64_t kWidth = 512;
constexpr uint64_t kHeight = 384;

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
  const fs::path data = release / "data";
  if (!IsDirectory(data)) return false;
  return !ListDirectory(data, IsFlowName).empty();
}

// The FlyingChairs_release folder under `root`: root itself when it holds
// data/*_flow.flo, else root/FlyingChairs_release when that does.
fs::path FindFlyingChairsRelease(const fs::path& root) {
  if (HoldsChairsData(root)) return root;
  const fs::path nested = root / "FlyingChairs_release";
  if (HoldsChairsData(nested)) return nested;
  throw FileError(root,
                  "holds neither data/NNNNN_flow.flo nor "
                  "FlyingChairs_release/data/NNNNN_flow.flo (FlyingChairs "
                  "layout)");
}

// The authors' split file: one integer per pair, 1 = train, 2 = validation;
// entry k (1-based, in file order) belongs to pair number k. RAFT reads the
// same file by position in the sorted list of flows, which is the same thing
// for the complete release (00001 ... 22872).
std::vector<int> ReadSplitFile(const fs::path& path) {
  TextFile in = OpenTextFile(path);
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

// The split file: the option, else the authors' file beside data/ (inside
// FlyingChairs_release), else in the given root; "" when there is none.
fs::path FindSplitFile(const ReaderOptions& options, const fs::path& release) {
  if (!options.split_file.empty()) return options.split_file;
  for (const fs::path& shipped :
       {release / kSplitFileName, options.root / kSplitFileName}) {
    if (IsRegularFile(shipped)) return shipped;
  }
  return {};
}

// The pair numbers of data/, each once, in the order of their flow files'
// names. A pair is listed when any of its three files is present, so that a
// pair with a missing flow or image is rejected naming the missing file
// instead of vanishing from the count.
std::vector<std::string> PairNumbers(const fs::path& data) {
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
  return numbers;
}

struct ChairsEntry {
  PlannedSample planned;
  SourcePath image1, image2, flow;
  std::string split;  // "train", "val" or "unsplit"
};

ChairsEntry MakeEntry(const ReaderOptions& options,
                      const fs::path& data,
                      const std::string& number,
                      const std::string& split) {
  ChairsEntry entry;
  entry.flow = data / (number + std::string(kFlowSuffix));
  entry.image1 = data / (number + "_img1.ppm");
  entry.image2 = data / (number + "_img2.ppm");
  entry.split = split;
  entry.planned.key = MakeSampleKey("flyingchairs_" + number + "_1_2");
  entry.planned.task = TaskKind::kFlow;
  entry.planned.source_paths = RootRelativeSourcePaths(
      options.root, {entry.image1, entry.image2, entry.flow});
  entry.planned.group = split;
  // Two PPMs of 512x384 RGB (stored as they are) + float32 flow + mask.
  entry.planned.estimated_bytes =
      2 * (kWidth * kHeight * 3 + 17) + kWidth * kHeight * 8 + 20000;
  return entry;
}

// The official download (docs/datasets/flyingchairs.md): FlyingChairs.zip
// holding FlyingChairs_release/data/...; the split file is a separate
// download, kept beside the zip.
std::vector<OfficialArchive> OfficialArchives(const fs::path& /*root*/) {
  return {{.name = "FlyingChairs.zip",
           .entries = {"data"},
           .prefix = "FlyingChairs_release/"}};
}

class FlyingChairs final : public EntryReader<ChairsEntry> {
 public:
  FlyingChairs()
      : EntryReader(ReaderSpec{
            .name = kDataset,
            .display_name = "FlyingChairs",
            .role = DatasetRole::kTraining,
            .tasks = {TaskKind::kFlow},
            .layout = "data/NNNNN_img1.ppm, _img2.ppm, _flow.flo; "
                      "FlyingChairs_train_val.txt split",
            .docs = "docs/datasets/flyingchairs.md",
            .splits = {"train", "val"},
            .split_file = true,
            .synth = &SynthFlyingChairs,
            .official_archives = &OfficialArchives,
        }) {}

 protected:
  std::vector<ChairsEntry> Enumerate(
      const ReaderOptions& options) const override;
  SampleParts Convert(const ChairsEntry& entry) const override;
  nlohmann::json ByteOptions(const ReaderOptions& options) const override {
    nlohmann::json bytes = DefaultByteOptions(spec(), options);
    bytes["split_file"] = SplitFileByteOption(
        FindSplitFile(options, FindFlyingChairsRelease(options.root)));
    return bytes;
  }
};

SampleParts FlyingChairs::Convert(const ChairsEntry& entry) const {
  SampleParts parts;
  parts.flow = ReadFlo(entry.flow);
  parts.image0 = ReadSampleImage(entry.image1);
  parts.image1 = ReadSampleImage(entry.image2);
  const cv::Size size = parts.flow.flow.size();
  // The reasons name both files: either may be the wrong one.
  const std::vector<std::string>& paths = entry.planned.source_paths;
  CheckSameSize(parts.image0.size, size, paths[0] + " vs " + paths[2]);
  CheckSameSize(parts.image1.size, size, paths[1] + " vs " + paths[2]);
  FinalizeFlowField(parts.flow);
  parts.flow_final = true;
  // FlyingChairs flow is dense (rendered; the real pairs hold no unknowns):
  // a file without a single defined vector is damaged ground truth, not a
  // sample to train on. Isolated unknowns stay invalid pixels (kValidRule).
  if (cv::countNonZero(parts.flow.valid) == 0) {
    throw FileError(entry.flow,
                    "no pixel holds a defined flow vector (all NaN, "
                    "Middlebury unknowns or >= flow_bound_px); FlyingChairs "
                    "flow is dense");
  }
  parts.split = entry.split;
  parts.valid_rule = kValidRule;
  parts.meta["direction"] = "forward";
  // The PPM bytes are stored as they are (ReadSampleImage).
  parts.meta["image_source_format"] =
      parts.image0.reencoded ? "ppm" : parts.image0.ext;
  parts.meta["images_reencoded"] =
      parts.image0.reencoded || parts.image1.reencoded;
  return parts;
}

std::vector<ChairsEntry> FlyingChairs::Enumerate(
    const ReaderOptions& options) const {
  const fs::path release = FindFlyingChairsRelease(options.root);
  const fs::path data = release / "data";
  const fs::path split_path = FindSplitFile(options, release);
  if (split_path.empty() && !options.split.empty()) {
    throw FileError(release / kSplitFileName,
                    "not found: --split " + options.split +
                        " needs the authors' split file (or --split-file)");
  }
  std::vector<int> split_values;
  if (!split_path.empty()) split_values = ReadSplitFile(split_path);

  std::vector<ChairsEntry> entries;
  for (const std::string& number : PairNumbers(data)) {
    std::string split = "unsplit";
    if (!split_values.empty()) {
      // Pair numbers start at 1; a number beyond the file is an error of the
      // file (or of the folder), never a silent default.
      const unsigned long long k = number.size() <= 9 ? std::stoull(number) : 0;
      if (k == 0 || k > split_values.size()) {
        throw FileError(
            split_path,
            "holds " + std::to_string(split_values.size()) + " entries but " +
                RelativeToRoot(options.root, data / (number + "_flow.flo")) +
                " is pair " + number);
      }
      split = split_values[k - 1] == 1 ? "train" : "val";
    }
    if (!options.split.empty() && split != options.split) continue;
    entries.push_back(MakeEntry(options, data, number, split));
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
  return entries;
}

}  // namespace

const Reader& FlyingChairsReader() {
  static const FlyingChairs reader;
  return reader;
}

}  // namespace panconvert
