#include "readers/crestereo.h"

#include "core/disparity.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/png16.h"
#include "synth/crestereo.h"

#include <algorithm>
#include <map>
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
// The four files of a pair, by the suffix after its prefix.
constexpr std::string_view kPairSuffixes[] = {
    kLeftSuffix, "_right.jpg", "_left.disp.png", "_right.disp.png"};
constexpr std::string_view kValidRule =
    "disparity value / 32 > 0 (0 = no disparity) and < flow_bound_px";

bool EndsWith(const std::string& text, std::string_view suffix) {
  return text.size() > suffix.size() &&
         text.compare(text.size() - suffix.size(), suffix.size(), suffix) == 0;
}

bool HoldsSubsets(const fs::path& folder) {
  for (std::string_view subset : Subsets()) {
    if (IsDirectory(folder / subset)) return true;
  }
  return false;
}

// The folder that holds the subset folders: root itself, else root/crestereo.
fs::path FindCreStereoFolder(const fs::path& root) {
  if (HoldsSubsets(root)) return root;
  if (HoldsSubsets(root / "crestereo")) return root / "crestereo";
  throw FileError(root,
                  "holds none of tree/, shapenet/, reflective/, hole/ (nor "
                  "crestereo/ with them): not a CREStereo root");
}

// The pair prefixes under `subset_dir` (relative to it), each once, in the
// order of their left images' paths. The authors glob recursively
// (dataset.py "**/*_left.jpg"); the shipped tars unpack flat into the subset
// folder, but sub-folders are accepted. A pair is listed when any of its four
// files is present, so that a pair whose left image is missing is rejected
// naming it instead of vanishing from the count.
std::vector<std::string> PairPrefixes(const fs::path& subset_dir) {
  std::vector<fs::path> lefts;
  const auto is_pair_file = [](const std::string& name) {
    return std::any_of(std::begin(kPairSuffixes),
                       std::end(kPairSuffixes),
                       [&](std::string_view s) { return EndsWith(name, s); });
  };
  for (const std::string& path :
       ListFilesRecursively(subset_dir, is_pair_file)) {
    for (std::string_view suffix : kPairSuffixes) {
      if (!EndsWith(path, suffix)) continue;
      lefts.push_back(path.substr(0, path.size() - suffix.size()) +
                      std::string(kLeftSuffix));
      break;
    }
  }
  std::sort(lefts.begin(), lefts.end());
  lefts.erase(std::unique(lefts.begin(), lefts.end()), lefts.end());
  std::vector<std::string> prefixes;
  for (const fs::path& left_image : lefts) {
    const std::string relative = RelativeToRoot(subset_dir, left_image);
    prefixes.push_back(
        relative.substr(0, relative.size() - kLeftSuffix.size()));
  }
  return prefixes;
}

// The official download (docs/datasets/crestereo.md): SUBSET/0.tar ...
// SUBSET/9.tar per subset, each unpacking flat into SUBSET/. The synthetic
// pairs of a subset go to tar (pair number mod 10), the four files of a
// pair together.
std::vector<OfficialArchive> CreStereoOfficialArchives(const fs::path& root) {
  std::vector<OfficialArchive> archives;
  for (std::string_view subset : Subsets()) {
    const fs::path subset_dir = root / subset;
    if (!IsDirectory(subset_dir)) continue;
    std::map<int, OfficialArchive> tars;
    int pair = 0;
    for (const std::string& prefix : PairPrefixes(subset_dir)) {
      OfficialArchive& tar = tars[pair++ % 10];
      for (std::string_view suffix : kPairSuffixes) {
        const std::string file = prefix + std::string(suffix);
        if (IsRegularFile(subset_dir / file)) {
          tar.entries.push_back(std::string(subset) + "/" + file);
        }
      }
    }
    for (auto& [number, tar] : tars) {
      tar.name = std::string(subset) + "/" + std::to_string(number) + ".tar";
      archives.push_back(std::move(tar));
    }
  }
  return archives;
}

struct CreStereoEntry {
  PlannedSample planned;
  SourcePath image0, image1, disparity;
  StereoReference reference = StereoReference::kLeft;
  std::string subset;
  std::string reverse_key;
};

// The entry of one pair's `reference` view (img0), keyed by the caller.
CreStereoEntry MakeEntry(const ReaderOptions& options,
                         const std::string& subset,
                         const fs::path& base,
                         StereoReference reference) {
  const bool left = reference == StereoReference::kLeft;
  const std::string own = base.string() + (left ? "_left" : "_right");
  const std::string other = base.string() + (left ? "_right" : "_left");
  CreStereoEntry entry;
  entry.reference = reference;
  entry.subset = subset;
  entry.image0 = fs::path(own + ".jpg");
  entry.image1 = fs::path(other + ".jpg");
  entry.disparity = fs::path(own + ".disp.png");
  entry.planned.task = TaskKind::kStereo;
  entry.planned.source_paths = RootRelativeSourcePaths(
      options.root, {entry.image0, entry.image1, entry.disparity});
  entry.planned.group = subset;
  // Two 1920x1080 JPEGs (~0.6 MB each) + float32 flow + mask.
  entry.planned.estimated_bytes = 1200000 + 1920ull * 1080 * 8 + 50000;
  return entry;
}

class CreStereo final : public EntryReader<CreStereoEntry> {
 public:
  CreStereo()
      : EntryReader(ReaderSpec{
            .name = kDataset,
            .display_name = "CREStereo",
            .role = DatasetRole::kTraining,
            .tasks = {TaskKind::kStereo},
            .layout = "<subset>/<uuid>_left.jpg, _right.jpg, _left.disp.png, "
                      "_right.disp.png (uint16 / 32)",
            .docs = "docs/datasets/crestereo.md",
            .splits = Subsets(),
            .cameras = {"left", "right"},
            .synth = &SynthCreStereo,
            .official_archives = &CreStereoOfficialArchives,
        }) {}

 protected:
  std::vector<CreStereoEntry> Enumerate(
      const ReaderOptions& options) const override;
  SampleParts Convert(const CreStereoEntry& entry) const override;
};

SampleParts CreStereo::Convert(const CreStereoEntry& entry) const {
  const ScalarField disparity =
      ReadScaledPng(entry.disparity, kCreStereoDisparityEncoding);
  SampleParts parts;
  parts.image0 = ReadSampleImage(entry.image0);
  parts.image1 = ReadSampleImage(entry.image1);
  // Both maps hold positive disparities: the left one F = (-d, 0), the
  // right one F = (+d, 0) (DESIGN.md §2); 0 decodes as invalid.
  parts.flow = DisparityToFlow(disparity.values, entry.reference);
  parts.flow_final = true;
  parts.split = entry.subset;
  parts.reverse_key = entry.reverse_key;
  parts.valid_rule = kValidRule;
  const bool left = entry.reference == StereoReference::kLeft;
  nlohmann::json& meta = parts.meta;
  meta["subset"] = entry.subset;
  meta["camera"] = left ? "left" : "right";
  meta["reference"] = left ? "left" : "right";
  meta["disparity_source"] = "disparity";
  meta["disparity_encoding"] = "uint16 png, value / 32 px";
  meta["camera_model"] = "pinhole";
  // The dataset ships no intrinsics or baseline (docs/datasets/crestereo.md).
  return parts;
}

std::vector<CreStereoEntry> CreStereo::Enumerate(
    const ReaderOptions& options) const {
  const fs::path folder = FindCreStereoFolder(options.root);
  std::vector<CreStereoEntry> entries;
  for (std::string_view subset_view : Subsets()) {
    const std::string subset(subset_view);
    if (!options.split.empty() && options.split != subset) continue;
    const fs::path subset_dir = folder / subset;
    if (!IsDirectory(subset_dir)) continue;
    for (const std::string& prefix : PairPrefixes(subset_dir)) {
      const fs::path base = subset_dir / prefix;
      // Both views have ground truth (_left.disp.png, _right.disp.png).
      AppendStereoViews(entries,
                        options,
                        "crestereo_" + subset + "_" + prefix,
                        true,
                        true,
                        [&](StereoReference reference) {
                          return MakeEntry(options, subset, base, reference);
                        });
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
  return entries;
}

}  // namespace

const Reader& CreStereoReader() {
  static const CreStereo reader;
  return reader;
}

}  // namespace panconvert
