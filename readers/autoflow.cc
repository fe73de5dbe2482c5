#include "readers/autoflow.h"

#include "formats/file_error.h"
#include "formats/flo.h"
#include "formats/image.h"
#include "formats/text_util.h"
#include "synth/autoflow.h"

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

// Validation sample names, one per line (blank lines ignored).
std::set<std::string> ReadValidationNames(const fs::path& path) {
  TextFile in = OpenTextFile(path);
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

// The part folders: root itself when it is one, else its part sub-folders.
std::vector<fs::path> PartFolders(const fs::path& root) {
  const std::string root_name =
      fs::absolute(root).lexically_normal().filename().string();
  if (IsPartName(root_name)) return {root};
  std::vector<fs::path> parts = ListDirectory(root, IsPartName);
  if (parts.empty()) {
    throw FileError(root,
                    "holds no static_40k_png_<k>_of_4 folder (AutoFlow "
                    "layout static_40k_png_<k>_of_4/<sample>/forward.flo)");
  }
  return parts;
}

// The validation list: the option, else AutoFlow_val.txt at the root; ""
// when there is none.
fs::path FindSplitFile(const ReaderOptions& options) {
  if (!options.split_file.empty()) return options.split_file;
  if (IsRegularFile(options.root / kSplitFileName)) {
    return options.root / kSplitFileName;
  }
  return {};
}

AutoFlowEntry MakeEntry(const ReaderOptions& options,
                        const fs::path& dir,
                        const std::string& split) {
  AutoFlowEntry e;
  e.image0 = dir / "im0.png";
  e.image1 = dir / "im1.png";
  e.flow = dir / "forward.flo";
  e.split = split;
  e.planned.key = MakeSampleKey(std::string(kDataset) + "_" +
                                dir.filename().string() + "_0_1");
  e.planned.task = TaskKind::kFlow;
  e.planned.source_paths =
      RootRelativeSourcePaths(options.root, {e.image0, e.image1, e.flow});
  e.planned.group = split;
  // Two ~0.5 MB PNGs + float32 flow + mask at 576 x 448.
  e.planned.estimated_bytes = 2 * 500000 + 576 * 448 * 9 + 20000;
  return e;
}

class AutoFlow final : public EntryReader<AutoFlowEntry> {
 public:
  AutoFlow()
      : EntryReader(ReaderSpec{
            .name = kDataset,
            .display_name = "AutoFlow",
            .role = DatasetRole::kTraining,
            .tasks = {TaskKind::kFlow},
            .layout = "static_40k_png_<k>_of_4/<sample>/im0.png, im1.png, "
                      "forward.flo",
            .docs = "docs/datasets/autoflow.md",
            .splits = {"train", "val"},
            .split_file = true,
            .synth = &SynthAutoFlow,
        }) {}

 protected:
  std::vector<AutoFlowEntry> Enumerate(
      const ReaderOptions& options) const override;
  SampleParts Convert(const AutoFlowEntry& entry) const override;
  nlohmann::json ByteOptions(const ReaderOptions& options) const override {
    nlohmann::json bytes = DefaultByteOptions(spec(), options);
    bytes["split_file"] = SplitFileByteOption(FindSplitFile(options));
    return bytes;
  }
};

SampleParts AutoFlow::Convert(const AutoFlowEntry& entry) const {
  SampleParts parts;
  parts.flow = ReadFlo(entry.flow);
  parts.image0 = ReadSampleImage(entry.image0);
  parts.image1 = ReadSampleImage(entry.image1);
  const cv::Size size = parts.flow.flow.size();
  // The reasons name the image (as the planned source paths give it).
  const std::vector<std::string>& paths = entry.planned.source_paths;
  CheckSameSize(parts.image0.size, size, paths[0]);
  CheckSameSize(parts.image1.size, size, paths[1]);
  parts.split = entry.split;
  parts.valid_rule = kValidRule;
  parts.meta["direction"] = "forward";
  parts.meta["part"] =
      entry.image0.path().parent_path().parent_path().filename().string();
  return parts;
}

std::vector<AutoFlowEntry> AutoFlow::Enumerate(
    const ReaderOptions& options) const {
  const std::vector<fs::path> parts = PartFolders(options.root);
  const fs::path split_path = FindSplitFile(options);
  if (split_path.empty() && !options.split.empty()) {
    throw FileError(options.root / kSplitFileName,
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
      entries.push_back(MakeEntry(options, dir, split));
    }
  }
  if (entries.empty()) {
    throw FileError(
        options.root,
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
  return entries;
}

}  // namespace

const Reader& AutoFlowReader() {
  static const AutoFlow reader;
  return reader;
}

}  // namespace panconvert
