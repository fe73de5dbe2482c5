#include "readers/reader.h"

#include "core/check.h"
#include "core/sha256.h"
#include "formats/archive_writer.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/source_tree.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <sys/stat.h>
#include <system_error>
#include <unordered_set>

namespace panconvert {

namespace fs = std::filesystem;

void CheckChoice(std::string_view dataset,
                 std::string_view option,
                 const std::string& value,
                 const std::vector<std::string_view>& accepted) {
  if (value.empty()) return;
  if (std::find(accepted.begin(), accepted.end(), value) != accepted.end()) {
    return;
  }
  std::string list;
  for (std::string_view name : accepted) {
    if (!list.empty()) list += ", ";
    list += name;
  }
  throw std::invalid_argument("unknown --" + std::string(option) + " '" +
                              value + "' for " + std::string(dataset) +
                              (list.empty()
                                   ? std::string(" (it has no such choice)")
                                   : " (accepted: " + list + ")"));
}

SampleImage ReadSampleImage(const fs::path& path) {
  SampleImage image;
  Bytes bytes = ReadFileBytes(path);
  const ImageHeader header = CheckImage(bytes, path);
  image.size = cv::Size(header.width, header.height);
  if (header.codec == ImageCodec::kPng || header.codec == ImageCodec::kJpeg) {
    image.ext = header.codec == ImageCodec::kPng ? "png" : "jpg";
    image.bytes = std::move(bytes);
    return image;
  }
  // 8-bit binary PPM (FlyingChairs): stored as it is, like PNG and JPEG
  // (docs/shards.md: a deviation from DESIGN.md §3, which encodes it to
  // PNG): encoding them costs ~20x the rest of a FlyingChairs conversion,
  // and every shard reader (PIL, OpenCV, WebDataset's decoders) reads PPM.
  if (header.codec == ImageCodec::kPnm && header.channels == 3 &&
      header.bit_depth == 8) {
    CheckStorablePpm(bytes, path);
    image.ext = "ppm";
    image.bytes = std::move(bytes);
    return image;
  }
  // PGM, 16-bit PPM, WebP: decoded and encoded once to PNG with the fixed
  // settings.
  const cv::Mat decoded = DecodeImage(bytes, path);
  image.bytes = EncodePng(decoded);
  image.ext = "png";
  image.reencoded = true;
  return image;
}

std::string SourceNameUnderRoot(const fs::path& root, const fs::path& path) {
  if (std::optional<std::string> member = ArchiveSourceName(root, path)) {
    return *member;
  }
  return RelativeToRoot(root, path);
}

std::string RelativeToRoot(const fs::path& root, const fs::path& path) {
  const fs::path relative =
      path.lexically_normal().lexically_relative(root.lexically_normal());
  const std::string text = relative.generic_string();
  if (relative.empty() || relative.is_absolute() || text == "." ||
      text == ".." || text.rfind("../", 0) == 0) {
    throw FileError(path, "is not inside the dataset root " + root.string());
  }
  return text;
}

std::vector<fs::path> ListDirectory(
    const fs::path& dir, const std::function<bool(const std::string&)>& keep) {
  std::vector<fs::path> entries = ListSourceFolder(dir, keep);
  std::sort(
      entries.begin(), entries.end(), [](const fs::path& a, const fs::path& b) {
        return a.filename().string() < b.filename().string();
      });
  return entries;
}

std::vector<std::string> ListFilesRecursively(
    const fs::path& dir, const std::function<bool(const std::string&)>& keep) {
  std::vector<std::string> files;
  std::vector<fs::path> pending = {dir};
  while (!pending.empty()) {
    const fs::path folder = std::move(pending.back());
    pending.pop_back();
    for (SourceEntry& entry : ListSourceFolderEntries(folder)) {
      if (entry.folder) {
        pending.push_back(std::move(entry.path));
      } else if (!keep || keep(entry.path.filename().string())) {
        files.push_back(entry.path.string());
      }
    }
  }
  std::sort(files.begin(), files.end());
  return files;
}

namespace {

// The real path of an existing root (FileError when it cannot be resolved).
fs::path RealRoot(const fs::path& root) {
  std::error_code error;
  fs::path real = fs::canonical(root, error);
  if (error) {
    throw FileError(root,
                    "cannot resolve the dataset root: " + error.message());
  }
  return real;
}

void CheckInsideRealRoot(const fs::path& real_root, const fs::path& path) {
  std::error_code error;
  const fs::path real = fs::weakly_canonical(path, error);
  if (error) throw FileError(path, "cannot resolve: " + error.message());
  const auto mismatch = std::mismatch(
      real_root.begin(), real_root.end(), real.begin(), real.end());
  if (mismatch.first != real_root.end()) {
    throw FileError(path,
                    "resolves to " + real.string() +
                        ", outside the dataset root " + real_root.string() +
                        " (a symbolic link?); pass --follow-symlinks to read "
                        "files outside the root");
  }
}

// Whether a file at `relative` below `root` exists and is reached through
// folders and a file none of which is a symbolic link (no "." or ".."
// either): then it lies inside the root without resolving its path, which
// costs a readlink per component of the absolute path (a metadata round
// trip each on a network file system). Folders found plain are added to
// `plain_folders` (guarded by `mutex`), so a file in a known folder costs
// one lstat. False means "resolve it" (CheckInsideRealRoot), not "outside".
bool PlainPathBelow(const fs::path& root,
                    const fs::path& relative,
                    std::mutex& mutex,
                    std::unordered_set<std::string>& plain_folders) {
  if (relative.empty() || relative.is_absolute()) return false;
  for (const fs::path& part : relative) {
    if (part.empty() || part == "." || part == "..") return false;
  }
  auto plain = [&root](const fs::path& below, bool folder) {
    struct stat st;
    if (::lstat((root / below).c_str(), &st) != 0) return false;
    return folder ? S_ISDIR(st.st_mode) : !S_ISLNK(st.st_mode);
  };
  const fs::path parent = relative.parent_path();
  bool known = parent.empty();
  if (!known) {
    const std::lock_guard<std::mutex> lock(mutex);
    known = plain_folders.count(parent.native()) != 0;
  }
  if (!known) {
    fs::path folder;
    for (const fs::path& part : parent) {
      folder /= part;
      if (!plain(folder, true)) return false;
    }
    const std::lock_guard<std::mutex> lock(mutex);
    plain_folders.insert(parent.native());
  }
  return plain(relative, false);
}

// ConfineToRoot's wrapper: checks a sample's source files, then converts.
class RootConfinedSource : public SampleSource {
 public:
  RootConfinedSource(std::unique_ptr<SampleSource> source, fs::path root)
      : source_(std::move(source)),
        root_(std::move(root)),
        real_root_(RealRoot(root_)),
        root_is_archive_(IsMountableArchive(root_)) {}

  size_t NumSamples() const override { return source_->NumSamples(); }
  PlannedSample Describe(size_t i) const override {
    return source_->Describe(i);
  }
  Sample Convert(size_t i) const override {
    const PlannedSample planned = source_->Describe(i);
    // A planned reject reads nothing: its own error is the reason.
    if (planned.planning_error) throw *planned.planning_error;
    // Members of a root that is an archive lie in it by construction; a
    // member of an archive under the root is checked by the archive's path.
    if (!root_is_archive_) {
      for (const std::string& relative : planned.source_paths) {
        const fs::path file = ArchiveOfSourceName(relative);
        if (!PlainPathBelow(root_, file, mutex_, plain_folders_)) {
          CheckInsideRealRoot(real_root_, root_ / file);
        }
      }
    }
    return source_->Convert(i);
  }
  nlohmann::json ByteOptions() const override { return source_->ByteOptions(); }

 private:
  std::unique_ptr<SampleSource> source_;
  fs::path root_;
  fs::path real_root_;
  bool root_is_archive_ = false;
  mutable std::mutex mutex_;
  mutable std::unordered_set<std::string> plain_folders_;  // below root_
};

// The damaged archives that planning found under `root` (archives are
// opened as their folders are listed), one planned reject each after the
// reader's samples: what the archive held cannot be enumerated without its
// index, so one reject names it and stands for whatever it held
// (docs/archives.md, "Bad archives"). Keyed <archive name>_unreadable, in
// the last sample's task and group so that it joins the last shard.
std::vector<PlannedSample> DamagedArchiveRejects(const SourceMount& mount,
                                                 const SampleSource& source,
                                                 const ReaderSpec& spec,
                                                 const ReaderOptions& options) {
  std::vector<PlannedSample> rejects;
  PlannedSample base;
  base.dataset = std::string(spec.name);
  base.task =
      !options.tasks.empty() ? *options.tasks.begin() : spec.tasks.front();
  if (const size_t n = source.NumSamples(); n > 0) {
    const PlannedSample last = source.Describe(n - 1);
    base.task = last.task;
    base.group = last.group;
  }
  for (const DamagedArchive& damaged : mount.DamagedArchives()) {
    const std::string name = RelativeToRoot(options.root, damaged.archive);
    PlannedSample planned = base;
    planned.key = MakeSampleKey(name + "_unreadable");
    planned.source_paths = {name};
    rejects.push_back(PlanningReject(
        std::move(planned),
        damaged.error,
        "the archive is not mounted: the samples its members would have "
        "given cannot be known without its index, so this one reject stands "
        "for them"));
  }
  return rejects;
}

// A source whose root stays mounted (formats/source_tree.h) while it lives,
// followed by the damaged archives' rejects.
class MountedSource : public SampleSource {
 public:
  MountedSource(std::shared_ptr<SourceMount> mount,
                std::unique_ptr<SampleSource> source,
                std::vector<PlannedSample> damaged_archives)
      : mount_(std::move(mount)),
        source_(std::move(source)),
        num_planned_(source_->NumSamples()),
        damaged_archives_(std::move(damaged_archives)) {}

  size_t NumSamples() const override {
    return num_planned_ + damaged_archives_.size();
  }
  PlannedSample Describe(size_t i) const override {
    return i < num_planned_ ? source_->Describe(i)
                            : damaged_archives_.at(i - num_planned_);
  }
  Sample Convert(size_t i) const override {
    if (i >= num_planned_) {
      throw *damaged_archives_.at(i - num_planned_).planning_error;
    }
    return source_->Convert(i);
  }
  nlohmann::json ByteOptions() const override { return source_->ByteOptions(); }

 private:
  std::shared_ptr<SourceMount> mount_;  // destroyed after source_
  std::unique_ptr<SampleSource> source_;
  size_t num_planned_;
  std::vector<PlannedSample> damaged_archives_;
};

}  // namespace

void CheckInsideRoot(const fs::path& root, const fs::path& path) {
  CheckInsideRealRoot(RealRoot(root), path);
}

std::unique_ptr<SampleSource> ConfineToRoot(
    std::unique_ptr<SampleSource> source, const ReaderOptions& options) {
  if (options.follow_symlinks || source == nullptr) return source;
  return std::make_unique<RootConfinedSource>(std::move(source), options.root);
}

namespace {

// {"file": its name, "sha256": of its bytes}, or "" for none (where it lies
// does not matter, what it holds does).
nlohmann::json FileIdentityJson(const fs::path& path) {
  if (path.empty()) return "";
  const Bytes bytes = ReadFileBytes(path);
  Sha256 hasher;
  hasher.Update(bytes.data(), bytes.size());
  return {{"file", path.filename().generic_string()},
          {"sha256", Sha256DigestHex(hasher.Finish())}};
}

}  // namespace

nlohmann::json ReaderIdentityJson(const ReaderOptions& options) {
  nlohmann::json tasks = nlohmann::json::array();
  for (TaskKind task : options.tasks) tasks.push_back(TaskKindName(task));
  // pairs_file (hypersim, megadepth) keeps its own key; the other declared
  // options are recorded only when given, files by their content.
  nlohmann::json declared = nlohmann::json::object();
  fs::path pairs_file;
  for (const auto& [name, value] : options.declared.items()) {
    if (name == "pairs_file") {
      pairs_file = value.get<std::string>();
    } else {
      declared[name] = value.is_string()
                           ? FileIdentityJson(value.get<std::string>())
                           : value;
    }
  }
  nlohmann::json identity = {
      {"follow_symlinks", options.follow_symlinks},
      {"tasks", tasks},
      {"split", options.split},
      {"pass", options.pass},
      {"camera", options.camera},
      {"limit", options.limit},
      {"seed", options.seed},
      {"exclusion_file", FileIdentityJson(options.exclusion_file)},
      {"split_file", FileIdentityJson(options.split_file)},
      {"pairs_file", FileIdentityJson(pairs_file)}};
  if (!declared.empty()) identity["options"] = declared;
  return identity;
}

void CheckDatasetRoot(const fs::path& root, std::string_view dataset) {
  std::error_code error;
  if (root.empty()) {
    throw std::invalid_argument("--root is required for " +
                                std::string(dataset));
  }
  if (!fs::exists(root, error)) {
    throw FileError(
        root, "dataset root of " + std::string(dataset) + " does not exist");
  }
  if (!fs::is_directory(root, error) && !IsMountableArchive(root)) {
    throw FileError(root,
                    "dataset root of " + std::string(dataset) +
                        " is neither a folder nor an archive (.zip, .tar)");
  }
}

void CheckSameSize(const cv::Size& image,
                   const cv::Size& flow,
                   const std::string& what) {
  if (image != flow) {
    throw SampleError(what + ": image is " + std::to_string(image.width) + "x" +
                      std::to_string(image.height) +
                      " but its ground truth is " + std::to_string(flow.width) +
                      "x" + std::to_string(flow.height));
  }
}

namespace {

// One row of FinalizeFlowField without branches, so that it vectorises
// (cloned for AVX-512 / AVX2 like the core kernels). |u| < max is false for
// NaN and for infinities, so it also tests finiteness. Returns how many
// pixels valid before and finite it invalidated (the bound's count).
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
__attribute__((target_clones("avx512f", "avx2", "default")))
#endif
int FinalizeFlowRow(float* __restrict flow,
                    uint8_t* __restrict valid,
                    int n,
                    float max_abs_component) {
  constexpr float kInfinity = std::numeric_limits<float>::infinity();
  int beyond = 0;
  for (int x = 0; x < n; ++x) {
    const float u = flow[2 * x];
    const float v = flow[2 * x + 1];
    // int operands: '&' keeps the test branch-free ('&&' would not).
    const int was_valid = static_cast<int>(valid[x] != kInvalid);
    const int finite = static_cast<int>(std::fabs(u) < kInfinity) &
                       static_cast<int>(std::fabs(v) < kInfinity);
    const int within = static_cast<int>(std::fabs(u) < max_abs_component) &
                       static_cast<int>(std::fabs(v) < max_abs_component);
    const bool ok = (was_valid & within) != 0;
    beyond += was_valid & finite & (within ^ 1);
    valid[x] = ok ? kValid : kInvalid;
    flow[2 * x] = ok ? u : 0.0f;
    flow[2 * x + 1] = ok ? v : 0.0f;
  }
  return beyond;
}

}  // namespace

void FinalizeFlowField(FlowField& field, float max_abs_component) {
  PANCONVERT_CHECK_MSG(field.flow.type() == CV_32FC2,
                       "FinalizeFlowField: flow must be CV_32FC2");
  if (field.valid.empty()) {
    field.valid = cv::Mat(field.flow.size(), CV_8UC1, cv::Scalar(kValid));
  }
  PANCONVERT_CHECK_MSG(
      field.valid.type() == CV_8UC1 && field.valid.size() == field.flow.size(),
      "FinalizeFlowField: valid must be CV_8UC1 of the flow's size");
  const float bound = max_abs_component > 0.0f
                          ? max_abs_component
                          : FlowValidityBound(field.flow.cols, field.flow.rows);
  for (int y = 0; y < field.flow.rows; ++y) {
    field.bound_invalidated +=
        static_cast<uint64_t>(FinalizeFlowRow(field.flow.ptr<float>(y),
                                              field.valid.ptr<uint8_t>(y),
                                              field.flow.cols,
                                              bound));
  }
}

nlohmann::json BaseSampleMeta(const PlannedSample& planned,
                              std::string_view split,
                              std::string_view reverse_key,
                              const cv::Size& size0,
                              const cv::Size& size1,
                              std::string_view valid_rule) {
  nlohmann::json meta = {
      {"dataset", planned.dataset},
      {"split", split},
      {"task", TaskKindName(planned.task)},
      {"key", planned.key},
      {"sources", planned.source_paths},
      {"size0", {size0.width, size0.height}},
      {"size1", {size1.width, size1.height}},
      {"valid_rule", valid_rule},
      {"converter_version", PANCONVERT_CONVERTER_VERSION},
  };
  if (!reverse_key.empty()) meta["reverse_key"] = reverse_key;
  return meta;
}

void RecordFlowBound(Sample& sample) {
  sample.meta["flow_bound_px"] =
      FlowValidityBound(sample.flow.flow.cols, sample.flow.flow.rows);
  sample.meta["flow_bound_invalidated"] = sample.flow.bound_invalidated;
}

std::vector<std::string> RootRelativeSourcePaths(
    const fs::path& root, std::initializer_list<fs::path> paths) {
  std::vector<std::string> relative;
  relative.reserve(paths.size());
  for (const fs::path& path : paths) {
    if (!path.empty()) relative.push_back(SourceNameUnderRoot(root, path));
  }
  return relative;
}

std::string SplitFileByteOption(const fs::path& split_file) {
  return split_file.empty() ? std::string("none")
                            : split_file.filename().generic_string();
}

nlohmann::json PoseMatrixJson(const Rigid3d& pose) {
  const Matrix4d m = pose.ToMatrix();
  nlohmann::json rows = nlohmann::json::array();
  for (int r = 0; r < 4; ++r) {
    rows.push_back({m(r, 0), m(r, 1), m(r, 2), m(r, 3)});
  }
  return rows;
}

bool IsDirectory(const fs::path& path) {
  return SourceStatus(path) == SourceKind::kFolder;
}

bool IsRegularFile(const fs::path& path) {
  return SourceStatus(path) == SourceKind::kFile;
}

nlohmann::json CameraMatrixJson(double fx, double fy, double cx, double cy) {
  return {{fx, 0.0, cx}, {0.0, fy, cy}, {0.0, 0.0, 1.0}};
}

}  // namespace panconvert

namespace panconvert {
namespace {

std::string JoinViews(const std::vector<std::string_view>& names) {
  std::string text;
  for (std::string_view name : names) {
    text += (text.empty() ? "" : ", ") + std::string(name);
  }
  return text;
}

std::string TaskNames(const std::vector<TaskKind>& tasks) {
  std::vector<std::string_view> names;
  for (TaskKind task : tasks) names.push_back(TaskKindName(task));
  return JoinViews(names);
}

// The value of declared option `spec` checked against its kind and range.
nlohmann::json CheckDeclaredValue(std::string_view dataset,
                                  const ReaderOptionSpec& spec,
                                  const nlohmann::json& value) {
  const std::string what =
      "option " + std::string(spec.name) + " of " + std::string(dataset);
  if (spec.kind == ReaderOptionSpec::Kind::kPath) {
    if (!value.is_string()) {
      throw std::invalid_argument(what + " must be a file path (a string)");
    }
    return value;
  }
  const bool integer = spec.kind == ReaderOptionSpec::Kind::kInteger;
  if (!value.is_number() || (integer && !value.is_number_integer())) {
    throw std::invalid_argument(what + " must be " +
                                (integer ? "an integer" : "a number") +
                                ", got " + value.dump());
  }
  const double number = value.get<double>();
  if (!(number >= spec.min && number <= spec.max)) {
    throw std::invalid_argument(
        what + " must lie in [" + nlohmann::json(spec.min).dump() + ", " +
        nlohmann::json(spec.max).dump() + "], got " + value.dump());
  }
  return value;
}

nlohmann::json CheckDeclaredOptions(const ReaderSpec& spec,
                                    const nlohmann::json& given) {
  if (!given.is_object()) {
    throw std::invalid_argument("the options of " + std::string(spec.name) +
                                " must be a JSON object");
  }
  nlohmann::json declared = nlohmann::json::object();
  for (const auto& [key, value] : given.items()) {
    const ReaderOptionSpec* option = spec.FindOption(key);
    if (option == nullptr) {
      std::vector<std::string_view> names;
      for (const ReaderOptionSpec& o : spec.options) names.push_back(o.name);
      throw std::invalid_argument(
          "unknown option '" + key + "' for " + std::string(spec.name) +
          (names.empty() ? std::string(" (it declares none)")
                         : " (declared: " + JoinViews(names) + ")"));
    }
    declared[key] = CheckDeclaredValue(spec.name, *option, value);
  }
  for (const ReaderOptionSpec& option : spec.options) {
    const std::string key(option.name);
    if (declared.contains(key) ||
        option.kind == ReaderOptionSpec::Kind::kPath) {
      continue;
    }
    if (option.kind == ReaderOptionSpec::Kind::kInteger) {
      declared[key] = static_cast<int64_t>(option.default_value);
    } else {
      declared[key] = option.default_value;
    }
  }
  return declared;
}

}  // namespace

const ReaderOptionSpec* ReaderSpec::FindOption(std::string_view option) const {
  for (const ReaderOptionSpec& spec : options) {
    if (spec.name == option) return &spec;
  }
  return nullptr;
}

std::string_view DatasetRoleName(DatasetRole role) {
  return role == DatasetRole::kTraining ? "training" : "evaluation";
}

ReaderOptions CheckReaderOptions(const ReaderSpec& spec,
                                 const ReaderOptions& options) {
  for (TaskKind task : options.tasks) {
    if (!spec.Emits(task)) {
      throw std::invalid_argument(
          std::string(spec.name) + " does not emit " +
          std::string(TaskKindName(task)) +
          " samples (it emits: " + TaskNames(spec.tasks) + ")");
    }
  }
  CheckChoice(spec.name, "split", options.split, spec.splits);
  CheckChoice(spec.name, "pass", options.pass, spec.passes);
  if (!spec.cameras_by_name) {
    CheckChoice(spec.name, "camera", options.camera, spec.cameras);
  }
  if (!options.exclusion_file.empty() && !spec.exclusion_file) {
    throw std::invalid_argument("--exclusion-file does not apply to " +
                                std::string(spec.name));
  }
  if (!options.split_file.empty() && !spec.split_file) {
    throw std::invalid_argument("--split-file does not apply to " +
                                std::string(spec.name));
  }
  ReaderOptions checked = options;
  checked.declared = CheckDeclaredOptions(spec, options.declared);
  return checked;
}

std::unique_ptr<SampleSource> Reader::Open(const ReaderOptions& options) const {
  const ReaderOptions checked = CheckReaderOptions(spec_, options);
  CheckDatasetRoot(checked.root, spec_.name);
  std::shared_ptr<SourceMount> mount = MountSourceTree(checked.root);
  std::unique_ptr<SampleSource> planned = ConfineToRoot(Plan(checked), checked);
  std::vector<PlannedSample> damaged =
      DamagedArchiveRejects(*mount, *planned, spec_, checked);
  return std::make_unique<MountedSource>(
      std::move(mount), std::move(planned), std::move(damaged));
}

void Reader::Synth(const SynthOptions& options) const {
  if (spec_.synth == nullptr) {
    throw std::invalid_argument(std::string(spec_.name) +
                                " has no synthetic generator");
  }
  if (options.out.empty()) {
    throw std::invalid_argument("synth " + std::string(spec_.name) +
                                ": --out is required");
  }
  if (options.sequences < 1 || options.frames < 1) {
    throw std::invalid_argument("synth " + std::string(spec_.name) +
                                ": sequences and frames must be >= 1");
  }
  if (options.archive && spec_.official_archives == nullptr) {
    throw std::invalid_argument("synth " + std::string(spec_.name) +
                                ": --archive is not offered (no archived "
                                "form of this dataset is supported)");
  }
  spec_.synth(options);
  if (options.archive) {
    PackOfficialArchives(options.out, spec_.official_archives(options.out));
  }
}

namespace {

// Removes `folder` (relative to `root`) and the folders above it while
// packing has left them empty: the generator made them for files the
// archives now hold (TartanAir's <env>/<Easy>/<PNNN> once its last
// modality is packed).
void RemoveEmptiedFolders(const fs::path& root, fs::path folder) {
  for (; !folder.empty(); folder = folder.parent_path()) {
    std::error_code error;
    if (!fs::is_empty(root / folder, error) || error) return;
    fs::remove(root / folder, error);
    if (error) return;
  }
}

}  // namespace

void PackOfficialArchives(const fs::path& root,
                          const std::vector<OfficialArchive>& archives) {
  for (const OfficialArchive& archive : archives) {
    ArchiveMembers members;
    const fs::path folder = fs::path(archive.name).parent_path();
    for (const std::string& entry : archive.entries) {
      const fs::path path = root / entry;
      const std::string name =
          archive.prefix +
          (folder.empty()
               ? entry
               : fs::path(entry).lexically_relative(folder).generic_string());
      if (IsDirectory(path)) {
        ArchiveMembers files = CollectFolderMembers(path, name + "/");
        std::move(files.begin(), files.end(), std::back_inserter(members));
      } else {
        members.emplace_back(name, ReadFileBytes(path));
      }
    }
    const fs::path target = root / archive.name;
    if (ArchiveKindOf(target) == ArchiveKind::kZip) {
      WriteZipArchive(target, members);
    } else {
      WriteTarArchive(target, members);
    }
    // The generator wrote these files; the archive now holds them.
    for (const std::string& entry : archive.entries) {
      fs::remove_all(root / entry);
      RemoveEmptiedFolders(root, fs::path(entry).parent_path());
    }
  }
}

Sample AssembleSample(const PlannedSample& planned, SampleParts parts) {
  const cv::Size size = parts.flow.flow.size();
  CheckSameSize(parts.image0.size, size, planned.key + " img0");
  if (parts.same_size_images) {
    CheckSameSize(parts.image1.size, size, planned.key + " img1");
  }
  if (!parts.flow_final) FinalizeFlowField(parts.flow);
  Sample sample;
  sample.key = planned.key;
  sample.image0 = std::move(parts.image0.bytes);
  sample.image1 = std::move(parts.image1.bytes);
  sample.image0_ext = parts.image0.ext;
  sample.image1_ext = parts.image1.ext;
  sample.flow = std::move(parts.flow);
  sample.meta = BaseSampleMeta(planned,
                               parts.split,
                               parts.reverse_key,
                               parts.image0.size,
                               parts.image1.size,
                               parts.valid_rule);
  sample.meta.update(parts.meta);
  RecordFlowBound(sample);
  return sample;
}

SampleParts ReadImagePair(const fs::path& image0, const fs::path& image1) {
  SampleParts parts;
  parts.image0 = ReadSampleImage(image0);
  parts.image1 = ReadSampleImage(image1);
  return parts;
}

nlohmann::json SelectedTaskNames(const ReaderSpec& spec,
                                 const ReaderOptions& options) {
  nlohmann::json tasks = nlohmann::json::array();
  for (TaskKind task : spec.tasks) {
    if (options.WantsTask(task)) tasks.push_back(TaskKindName(task));
  }
  return tasks;
}

nlohmann::json DefaultByteOptions(const ReaderSpec& spec,
                                  const ReaderOptions& options) {
  nlohmann::json bytes = {{"tasks", SelectedTaskNames(spec, options)},
                          {"limit", options.limit}};
  if (!spec.splits.empty()) {
    bytes["split"] = options.split.empty() ? "all" : options.split;
  }
  if (!spec.passes.empty()) {
    bytes["pass"] =
        options.pass.empty() ? std::string(spec.passes.front()) : options.pass;
  }
  if (!spec.cameras.empty()) {
    bytes["camera"] = options.camera.empty() ? "all" : options.camera;
  }
  return bytes;
}

nlohmann::json PosedSelectionByteOptions(double occlusion_threshold) {
  const PairSelectionOptions selection;
  return {{"window", selection.window},
          {"min_covisibility", selection.min_covisibility},
          {"max_covisibility", selection.max_covisibility},
          {"pairs_per_frame", selection.pairs_per_frame},
          {"occlusion_threshold", occlusion_threshold}};
}

FileError EmptyEnumerationError(const ReaderSpec& spec,
                                const ReaderOptions& options) {
  return FileError(options.root,
                   "holds no " + std::string(spec.display_name) +
                       " sample for the options given (expected layout: " +
                       std::string(spec.layout) + ")");
}

}  // namespace panconvert
