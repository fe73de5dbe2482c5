#pragma once

// What every dataset reader shares: the options of `panconvert <dataset>`
// and `panconvert synth <dataset>`, a SampleSource over a list of enumerated
// entries, and the small helpers that keep readers short (original image
// bytes, root-relative paths, sorted directory listings, base metadata).
//
// A reader enumerates every sample its dataset offers when it is opened
// (cheap: file names only, no pixel is read), then converts each on request,
// concurrently. Readers never re-encode PNG, JPEG or 8-bit binary PPM source
// images; other image formats (PGM, 16-bit PPM, WebP) are encoded once to PNG
// with the fixed settings of formats/image.h.

#include "core/disparity.h"
#include "core/pair_selection.h"
#include "core/pose.h"
#include "core/progress.h"
#include "formats/binary_io.h"
#include "formats/file_error.h"
#include "formats/shard_sample.h"
#include "pipeline/shard_pipeline.h"
#include "pipeline/task.h"
#include "readers/planning_rejects.h"
#include "synth/generator.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <initializer_list>
#include <memory>
#include <set>
#include <string>
#include <string_view>
#include <vector>

namespace panconvert {

// Options of `panconvert <dataset> --root DIR ...` that select samples.
struct ReaderOptions {
  std::filesystem::path root;  // the dataset's root folder, as shipped
  // Tasks to emit; empty = every task the reader offers.
  std::set<TaskKind> tasks;
  std::string split;   // "" = every split; else one of DatasetReader::splits
  std::string pass;    // "" = the reader's default pass (first of passes)
  std::string camera;  // "" = every camera; else one of cameras
  // Keep only the first `limit` samples in enumeration order (0 = all).
  uint64_t limit = 0;
  uint64_t seed = 0;
  // The authors' exclusion list (FlyingThings3D all_unused_files.txt) or
  // split file (FlyingChairs_train_val.txt); "" = the reader looks for it at
  // its documented place under root and goes on without it when absent
  // (saying so in its ByteOptions).
  std::filesystem::path exclusion_file;
  std::filesystem::path split_file;
  // --follow-symlinks: read sample files whose real path (symbolic links
  // resolved) lies outside the root. Off by default: ConfineToRoot rejects
  // such samples, so a link planted in a downloaded dataset cannot make a
  // conversion read and publish files from elsewhere (~/.ssh, /etc).
  bool follow_symlinks = false;
  // Progress of the planning that reads files (Hypersim's pair selection reads
  // every depth map: hours on the real dataset), by view; returning false
  // stops the open with ProgressCancelled. Not part of the plan's identity.
  ProgressCallback planning_progress;
  // Values of the options the reader declares (ReaderSpec::options), by
  // name; Open fills in the defaults of those not given.
  nlohmann::json declared = nlohmann::json::object();

  // True when `kind` is selected (empty tasks = all).
  bool WantsTask(TaskKind kind) const {
    return tasks.empty() || tasks.count(kind) > 0;
  }
  // True when `name` is selected (empty camera = all).
  bool WantsCamera(std::string_view name) const {
    return camera.empty() || camera == name;
  }
};

// The reader's options as a plan records them
// (PipelineOptions::selection_options): every option that changes which
// samples are converted or what they hold (root rule, tasks, split, pass,
// camera, limit, seed, the exclusion / split / pairs files with the SHA-256
// of their content, and the declared options given), so that a resume under
// other options re-plans instead of keeping shards converted under these.
// The root's path is not part of it: a moved dataset resumes. Throws
// FileError when a named file cannot be read.
nlohmann::json ReaderIdentityJson(const ReaderOptions& options);

enum class DatasetRole {
  kTraining,    // part of the PanMatch training mixture
  kEvaluation,  // benchmark used by reference inference
};

// One option a reader declares beyond ReaderOptions' common ones. The
// command line offers it as --NAME with '_' written '-' (--min-overlap), a
// recipe as the dataset's "options": {"NAME": value}; both reach the reader
// as ReaderOptions::declared["NAME"].
struct ReaderOptionSpec {
  enum class Kind {
    kNumber,   // a double within [min, max]
    kInteger,  // an integer within [min, max]
    kPath,     // a file; the plan records its SHA-256
  };
  std::string_view name;  // "min_overlap"
  Kind kind = Kind::kNumber;
  double default_value = 0.0;  // kNumber / kInteger; a kPath has none
  double min = 0.0;
  double max = 1e300;
  std::string_view help;
};

// One archive of a dataset's official download, as `panconvert synth
// DATASET --archive` packs the synthetic tree into it: the archive `name`
// (a path relative to the root) holds the files and folders `entries`
// (relative to the root), each member named `prefix` + its path relative
// to the archive's folder.
struct OfficialArchive {
  std::string name;                  // "FlyingChairs.zip", "tree/0.tar"
  std::vector<std::string> entries;  // {"data"}, {"tree/x_left.jpg", ...}
  std::string prefix;                // "FlyingChairs_release/" or ""
};

// The official archives of the synthetic tree at `root` (docs/archives.md).
using OfficialArchiveLayout =
    std::vector<OfficialArchive> (*)(const std::filesystem::path& root);

// What a reader is, for the registry, the command line, recipes and
// `panconvert list`: the one place each of these facts is stated. Every
// member has a default, so a reader's designated initialiser states only
// what it has (-Wmissing-field-initializers accepts an omitted member only
// when it has a default member initialiser).
struct ReaderSpec {
  // Registry name: the CLI subcommand and the samples' "dataset".
  std::string_view name = {};
  std::string_view display_name = {};
  DatasetRole role = DatasetRole::kTraining;
  std::vector<TaskKind> tasks = {};            // the tasks it emits
  std::string_view layout = {};                // native layout in one line
  std::string_view docs = {};                  // "docs/datasets/tartanair.md"
  std::vector<std::string_view> splits = {};   // accepted --split values
  std::vector<std::string_view> passes = {};   // accepted --pass values
  std::vector<std::string_view> cameras = {};  // accepted --camera values
  // --camera takes any camera name of the dataset (Hypersim's cam_NN),
  // which the reader checks against the root.
  bool cameras_by_name = false;
  // Whether ReaderOptions::exclusion_file / split_file apply (the authors'
  // exclusion list or split file).
  bool exclusion_file = false;
  bool split_file = false;
  std::vector<ReaderOptionSpec> options = {};  // reader-specific options
  // Writes a small dataset in the exact native layout (synth/).
  SynthGenerator synth = nullptr;
  // How the official download packs that layout (synth --archive); nullptr
  // when the reader has no archived form.
  OfficialArchiveLayout official_archives = nullptr;

  bool Emits(TaskKind kind) const {
    return std::find(tasks.begin(), tasks.end(), kind) != tasks.end();
  }
  // nullptr when the reader declares no option `name`.
  const ReaderOptionSpec* FindOption(std::string_view name) const;
};

// A dataset reader. The framework's Open checks the options against the
// spec and the root, then the reader plans its samples; every reader is one
// EntryReader (below), which enumerates the root into entries and converts
// one entry into a sample's parts.
class Reader {
 public:
  explicit Reader(ReaderSpec spec) : spec_(std::move(spec)) {}
  virtual ~Reader() = default;
  Reader(const Reader&) = delete;
  Reader& operator=(const Reader&) = delete;

  const ReaderSpec& spec() const { return spec_; }
  std::string_view name() const { return spec_.name; }

  // The samples under options.root: tasks, split, pass, camera, the
  // exclusion / split files and the declared options are checked against
  // the spec (std::invalid_argument naming the value), the root must be a
  // folder (FileError naming it), declared options missing from
  // options.declared take their defaults, and unless options.follow_symlinks
  // every sample's files must lie inside the root (ConfineToRoot).
  std::unique_ptr<SampleSource> Open(const ReaderOptions& options) const;

  // Writes the reader's synthetic dataset (spec().synth), packed as the
  // official archives when options.archive (spec().official_archives: the
  // packed files are removed, the archives written in their place); throws
  // std::invalid_argument when it has no generator or no archived form.
  void Synth(const SynthOptions& options) const;

 protected:
  // Enumerates and plans, after Open's checks.
  virtual std::unique_ptr<SampleSource> Plan(
      const ReaderOptions& options) const = 0;

 private:
  ReaderSpec spec_;
};

// Packs the synthetic tree at `root` as `archives` (synth --archive): each
// archive written, then the entries it holds removed.
void PackOfficialArchives(const std::filesystem::path& root,
                          const std::vector<OfficialArchive>& archives);

// Throws std::invalid_argument unless every option of `options` fits `spec`
// (what Open checks before planning); fills in declared defaults.
ReaderOptions CheckReaderOptions(const ReaderSpec& spec,
                                 const ReaderOptions& options);

// "training" / "evaluation".
std::string_view DatasetRoleName(DatasetRole role);

// Throws std::invalid_argument unless `value` is empty or one of `accepted`:
// "unknown --split 'x' for tartanair (accepted: Easy, Hard)".
void CheckChoice(std::string_view dataset,
                 std::string_view option,
                 const std::string& value,
                 const std::vector<std::string_view>& accepted);

// The path of one source file of an entry, held as its string alone. A
// std::filesystem::path also keeps its parsed components: 560 heap bytes for
// a 90-character path against 96 for the string. Entry lists hold several
// paths per sample for the whole run, so with std::filesystem::path members
// they were most of the memory that grows with a dataset (CREStereo: 3.4 KB
// per sample). Converts to and from std::filesystem::path implicitly, so it
// passes to every function that takes one.
class SourcePath {
 public:
  SourcePath() = default;
  SourcePath(const std::filesystem::path& path)  // NOLINT: implicit
      : text_(path.native()) {}
  operator std::filesystem::path() const { return path(); }  // NOLINT

  std::filesystem::path path() const { return text_; }
  const std::string& string() const { return text_; }
  bool empty() const { return text_.empty(); }

 private:
  std::string text_;
};

// Records the flow validity bound in the sample's JSON: "flow_bound_px"
// (FlowValidityBound of the flow's size, which is img0's) and
// "flow_bound_invalidated" (sample.flow.bound_invalidated), summed per run
// by the pipeline.
void RecordFlowBound(Sample& sample);

// Keeps the first `limit` entries (0 = all).
template <typename Entry>
void ApplyLimit(std::vector<Entry>& entries, uint64_t limit) {
  if (limit > 0 && entries.size() > limit) entries.resize(limit);
}

// ---------------------------------------------------------------------------
// Helpers.

// An image as a sample stores it.
struct SampleImage {
  Bytes bytes;      // original PNG/JPEG/PPM bytes, or PNG encoded from PGM etc.
  std::string ext;  // "png", "jpg" or "ppm"
  cv::Size size;    // from the header
  bool reencoded = false;  // true when the source bytes were not kept
};

// Reads an image file for a sample: PNG, JPEG and 8-bit binary PPM bytes are
// kept as they are (size from the header, after the truncation checks of
// formats/image.h; a P6 file must pass CheckStorablePpm); other formats
// OpenCV decodes (PGM, 16-bit PPM, WebP) are decoded and encoded to PNG once.
// Throws FileError naming the path.
SampleImage ReadSampleImage(const std::filesystem::path& path);

// `path` relative to `root` with '/' separators (for metadata and rejects);
// throws FileError when `path` is not inside `root`.
std::string RelativeToRoot(const std::filesystem::path& root,
                           const std::filesystem::path& path);

// A sample source's name for `path`: RelativeToRoot, except that a member
// of an archive under the root is named "ARCHIVE!MEMBER" with ARCHIVE
// relative to the root (formats/source_tree.h, ArchiveSourceName).
std::string SourceNameUnderRoot(const std::filesystem::path& root,
                                const std::filesystem::path& path);

// Entries of `dir` (files and folders) whose name satisfies `keep`, sorted by
// name (byte order), so enumeration is deterministic. Throws FileError when
// `dir` is not a readable folder.
std::vector<std::filesystem::path> ListDirectory(
    const std::filesystem::path& dir,
    const std::function<bool(const std::string& name)>& keep = {});

// Every file under `dir` in its source tree (folders walked recursively,
// archives under it mounted as formats/source_tree.h says) whose name
// satisfies `keep`, as path strings (a fraction of a std::filesystem::path's
// memory, for folders of 10^5 files), sorted. Throws FileError when `dir`
// is not a readable folder.
std::vector<std::string> ListFilesRecursively(
    const std::filesystem::path& dir,
    const std::function<bool(const std::string& name)>& keep = {});

// Throws FileError naming `path` unless its real path (every symbolic link
// resolved; missing trailing parts allowed) lies inside the real path of
// `root`. The reason says where it resolves and names --follow-symlinks.
void CheckInsideRoot(const std::filesystem::path& root,
                     const std::filesystem::path& path);

// The root rule of every reader (docs/cli.md, --follow-symlinks): returns
// `source` itself when options.follow_symlinks is set; otherwise a source
// whose Convert(i) first checks each of Describe(i).source_paths (relative
// to options.root) with CheckInsideRoot, so a sample that would read a file
// outside the root is rejected with a FileError naming that file (a reject,
// or exit 2 with --on-error fail) instead of being read. Enumeration is not
// affected: listing a linked folder reads names only.
std::unique_ptr<SampleSource> ConfineToRoot(
    std::unique_ptr<SampleSource> source, const ReaderOptions& options);

// Throws FileError naming `root` unless it is an existing folder.
void CheckDatasetRoot(const std::filesystem::path& root,
                      std::string_view dataset);

// Throws SampleError naming `what` unless `image` has the flow's size.
void CheckSameSize(const cv::Size& image,
                   const cv::Size& flow,
                   const std::string& what);

// The last step of every reader's valid rule: marks invalid each pixel whose
// flow is not finite or has |u| or |v| >= max_abs_component (0 = the flow
// validity bound of the field's size, FlowValidityBound: 2 max(W, H) of
// img0), then sets the flow to (0, 0) at every invalid pixel, as a FlowField
// must hold. Adds to field.bound_invalidated the pixels, valid before and
// finite, that the bound invalidated. Throws std::invalid_argument on a
// malformed field. DisparityToFlow's output with its default bound needs no
// call: it already holds these rules (core/disparity.h).
void FinalizeFlowField(FlowField& field, float max_abs_component = 0.0f);

// The metadata every sample carries (DESIGN.md §3): dataset, split, task,
// key, reverse_key (omitted when empty), source paths, size0 / size1 ([W,
// H]), valid_rule and converter_version. Readers add camera, baseline, pass,
// etc.
nlohmann::json BaseSampleMeta(const PlannedSample& planned,
                              std::string_view split,
                              std::string_view reverse_key,
                              const cv::Size& size0,
                              const cv::Size& size1,
                              std::string_view valid_rule);

// A pose (e.g. T_10 = cam1_from_cam0) as its 4x4 matrix, row-major nested
// JSON arrays.
nlohmann::json PoseMatrixJson(const Rigid3d& pose);

// Existence tests that never throw (false on any error), for enumerating
// dataset folders.
bool IsDirectory(const std::filesystem::path& path);
bool IsRegularFile(const std::filesystem::path& path);

// [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] as nested JSON arrays.
nlohmann::json CameraMatrixJson(double fx, double fy, double cx, double cy);

// ---------------------------------------------------------------------------
// Entry building that several readers share.

// An entry's planned source paths: each of `paths` RelativeToRoot, in the
// order given; an empty one (an optional file that is absent) is left out.
std::vector<std::string> RootRelativeSourcePaths(
    const std::filesystem::path& root,
    std::initializer_list<std::filesystem::path> paths);

// Appends the samples of one rectified stereo pair, left view first: each
// view that has ground truth (`has_left`, `has_right`) and that --camera
// selects, as `make_entry(reference)` builds it, keyed MakeSampleKey(stem +
// "_l2r") for the left view (img0 = left) and stem + "_r2l" for the right
// one; its reverse_key is the other view's key when the other view has
// ground truth, selected or not (the key names the sample a conversion of
// both cameras holds). Entry has the members `planned` and `reverse_key`.
template <typename Entry, typename MakeEntry>
void AppendStereoViews(std::vector<Entry>& entries,
                       const ReaderOptions& options,
                       const std::string& stem,
                       bool has_left,
                       bool has_right,
                       const MakeEntry& make_entry) {
  for (const StereoReference reference :
       {StereoReference::kLeft, StereoReference::kRight}) {
    const bool left = reference == StereoReference::kLeft;
    if (!(left ? has_left : has_right)) continue;
    if (!options.WantsCamera(left ? "left" : "right")) continue;
    Entry entry = make_entry(reference);
    entry.planned.key = MakeSampleKey(stem + (left ? "_l2r" : "_r2l"));
    if (left ? has_right : has_left) {
      entry.reverse_key = MakeSampleKey(stem + (left ? "_r2l" : "_l2r"));
    }
    entries.push_back(std::move(entry));
  }
}

// The "split_file" byte option of a reader with an authors' split file:
// the file's name, or "none" when the reader found none.
std::string SplitFileByteOption(const std::filesystem::path& split_file);

// ---------------------------------------------------------------------------
// The reader framework: a reader enumerates entries and converts one entry
// into SampleParts; EntryReader does the rest, once for every reader.

// What a reader's conversion of one entry gives: the two images as stored,
// the flow field of img0's size, the sample's split / reverse key / valid
// rule and the metadata fields beyond BaseSampleMeta's.
struct SampleParts {
  SampleImage image0;
  SampleImage image1;
  FlowField flow;
  std::string split;
  std::string reverse_key;  // "" = none
  std::string_view valid_rule;
  nlohmann::json meta = nlohmann::json::object();  // added to the base meta
  // DisparityToFlow's output already holds FinalizeFlowField's rules, and
  // so does DepthPoseToFlow's where ReprojectPosedPair says so.
  bool flow_final = false;
  // img1 must have img0's size (rectified stereo, flow between frames of
  // one camera); posed pairs of two cameras may differ.
  bool same_size_images = true;
};

// Parts holding the two images of a pair as ReadSampleImage reads them: the
// first step of a reader's Convert.
SampleParts ReadImagePair(const std::filesystem::path& image0,
                          const std::filesystem::path& image1);

// The sample of `planned` from `parts`: img0 (and img1 when
// parts.same_size_images) checked against the flow's size (SampleError),
// the flow finalised (FinalizeFlowField) unless parts.flow_final, the base
// metadata with parts.meta merged over it, and the flow bound recorded.
Sample AssembleSample(const PlannedSample& planned, SampleParts parts);

// The names of the spec's tasks that `options` selects, in the spec's
// order: the byte options' "tasks" of every reader.
nlohmann::json SelectedTaskNames(const ReaderSpec& spec,
                                 const ReaderOptions& options);

// The byte options most readers record: tasks (the spec's tasks that
// options selects), split, pass, camera and limit, each when the spec has
// the choice.
nlohmann::json DefaultByteOptions(const ReaderSpec& spec,
                                  const ReaderOptions& options);

// The "posed" byte options of a reader whose posed pairs SelectPosedPairs
// chooses with its defaults (window, covisibility range, pairs per frame)
// and whose flow by reprojection uses `occlusion_threshold`.
nlohmann::json PosedSelectionByteOptions(double occlusion_threshold);

// FileError naming options.root: it holds no sample of the reader, whose
// layout the reason quotes.
FileError EmptyEnumerationError(const ReaderSpec& spec,
                                const ReaderOptions& options);

// A reader over entries of type Entry, each with a member
// `PlannedSample planned` (key, task, group, source paths and estimated
// bytes filled in by Enumerate; the framework sets the dataset).
template <typename Entry>
class EntryReader : public Reader {
 public:
  using Reader::Reader;

 protected:
  // Every sample under options.root in a deterministic order, planned
  // rejects included (PlanningReject). Throws FileError naming the file or
  // folder that makes the root unusable.
  virtual std::vector<Entry> Enumerate(const ReaderOptions& options) const = 0;
  // Reads and converts one entry; throws FileError / SampleError for bad
  // input. Called concurrently.
  virtual SampleParts Convert(const Entry& entry) const = 0;
  // Recorded in plan.json and index.json (SampleSource::ByteOptions).
  virtual nlohmann::json ByteOptions(const ReaderOptions& options) const {
    return DefaultByteOptions(spec(), options);
  }
  // What the byte options record of the enumeration itself (how many
  // samples an exclusion list removed), which `options` alone cannot say.
  struct Enumeration {
    std::vector<Entry> entries;
    // Merged over ByteOptions(options), key by key.
    nlohmann::json byte_facts = nlohmann::json::object();
  };
  // Enumerate(options) with no facts; a reader with facts overrides this.
  virtual Enumeration EnumerateWithFacts(const ReaderOptions& options) const {
    return {Enumerate(options), nlohmann::json::object()};
  }

 private:
  class Source : public SampleSource {
   public:
    Source(const EntryReader& reader,
           std::vector<Entry> entries,
           nlohmann::json byte_options)
        : reader_(reader),
          entries_(std::move(entries)),
          byte_options_(std::move(byte_options)) {}
    size_t NumSamples() const override { return entries_.size(); }
    PlannedSample Describe(size_t i) const override {
      return entries_.at(i).planned;
    }
    Sample Convert(size_t i) const override {
      const Entry& entry = entries_.at(i);
      if (entry.planned.planning_error) throw *entry.planned.planning_error;
      return AssembleSample(entry.planned, reader_.Convert(entry));
    }
    nlohmann::json ByteOptions() const override { return byte_options_; }

   private:
    const EntryReader& reader_;
    std::vector<Entry> entries_;
    nlohmann::json byte_options_;
  };

  std::unique_ptr<SampleSource> Plan(const ReaderOptions& options) const final {
    Enumeration enumeration = EnumerateWithFacts(options);
    std::vector<Entry>& entries = enumeration.entries;
    if (entries.empty()) throw EmptyEnumerationError(spec(), options);
    ApplyLimit(entries, options.limit);
    for (Entry& entry : entries) entry.planned.dataset = std::string(name());
    nlohmann::json byte_options = ByteOptions(options);
    byte_options.update(enumeration.byte_facts);
    return std::make_unique<Source>(
        *this, std::move(entries), std::move(byte_options));
  }
};

}  // namespace panconvert
