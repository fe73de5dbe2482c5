// What every registered reader must do, checked on its own synthetic tree:
// synth -> open -> convert -> verify -> validate without a failure; a
// missing or empty root is a FileError naming it; an unknown split, pass or
// camera and a task the reader does not emit are std::invalid_argument; a
// deleted or truncated source file of the first sample becomes a reject
// naming the file, and no sample that does not use the file is lost.

#include "evaluate/validation.h"
#include "formats/file_error.h"
#include "formats/shard_reader.h"
#include "formats/test_util.h"
#include "pipeline/shard_pipeline.h"
#include "readers/reader.h"
#include "readers/reader_test_util.h"
#include "readers/registry.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

// ---------------------------------------------------------------------------
// The registry as this suite uses it: every use of the registry's API is in
// these four functions.

// The names of the registered datasets that have a reader, in registry order.
std::vector<std::string> RegisteredReaders() {
  std::vector<std::string> names;
  for (const Reader* reader : Readers()) names.emplace_back(reader->name());
  return names;
}

std::unique_ptr<SampleSource> OpenReader(const std::string& dataset,
                                         const ReaderOptions& options) {
  return GetReader(dataset).Open(options);
}

void SynthDataset(const std::string& dataset, const SynthOptions& options) {
  GetReader(dataset).Synth(options);
}

// The tasks the reader emits.
std::set<TaskKind> EmittedTasks(const std::string& dataset) {
  const std::vector<TaskKind>& tasks = GetReader(dataset).spec().tasks;
  return {tasks.begin(), tasks.end()};
}

// ---------------------------------------------------------------------------

// Datasets whose first sample's first source file is one without which
// nothing can be enumerated, so that open() fails naming it when it is
// missing or truncated, with the reason. None.
const std::map<std::string, std::string>& EnumerationFiles() {
  static const std::map<std::string, std::string> files = {};
  return files;
}

// Datasets whose first sample's first source file is all there is of a part
// of the dataset, so that without it that part is absent, as in a download
// without it, and no reject can name it: a missing file is then checked
// only for the samples that do not read it. With the reason.
const std::map<std::string, std::string>& SelfContainedFiles() {
  static const std::map<std::string, std::string> files = {
      {"cvo",
       "cvo_<split>.lmdb holds every sample of its split; without it the "
       "split is absent, as in a download of the other split alone"}};
  return files;
}

// Samples of each task checked by warping.
constexpr uint64_t kValidatedPerTask = 1;

std::string Name(const ::testing::TestParamInfo<std::string>& info) {
  return info.param;
}

ReaderOptions Options(const fs::path& root) {
  ReaderOptions options;
  options.root = root;
  return options;
}

// The tasks of the samples `source` enumerates.
std::set<TaskKind> TasksOf(const SampleSource& source) {
  std::set<TaskKind> tasks;
  for (size_t i = 0; i < source.NumSamples(); ++i) {
    tasks.insert(source.Describe(i).task);
  }
  return tasks;
}

// The dataset's synthetic tree with the fewest frames (from 2: a flow pair
// needs two) that gives at least two samples and a sample of every task the
// reader emits. Rendering is most of the suite's time.
const fs::path& SynthRoot(const std::string& dataset) {
  return testing::CachedSynthTree(dataset, [&](const fs::path& dir) {
    constexpr int kMaxFrames = 4;
    for (int frames = 2; frames <= kMaxFrames; ++frames) {
      fs::remove_all(dir);
      SynthOptions synth;
      synth.out = dir;
      synth.frames = frames;
      SynthDataset(dataset, synth);
      const std::unique_ptr<SampleSource> source =
          OpenReader(dataset, Options(dir));
      if (source->NumSamples() >= 2 &&
          TasksOf(*source) == EmittedTasks(dataset)) {
        return;
      }
    }
    ADD_FAILURE() << dataset << ": " << kMaxFrames
                  << " synthetic frames give fewer than 2 samples or miss a "
                     "task the reader emits";
  });
}

std::string Message(const std::exception& e) { return std::string(e.what()); }

// The rejects.jsonl of a run, one object per line.
std::vector<nlohmann::json> ReadRejects(const fs::path& out) {
  std::vector<nlohmann::json> rejects;
  std::ifstream file(out / "rejects.jsonl");
  std::string line;
  while (std::getline(file, line)) {
    if (!line.empty()) rejects.push_back(nlohmann::json::parse(line));
  }
  return rejects;
}

// The file a damage test breaks: the first of Describe(0).source_paths that
// names a regular file under the root. A source path "FILE:MEMBER" names a
// member of the container FILE (CVO's LMDB database), which is then the one
// broken.
struct DamagedFile {
  std::string source_path;  // as the samples list it: errors must name it
  std::string file;         // relative to the root
};

std::optional<DamagedFile> FirstSampleFile(const SampleSource& source,
                                           const fs::path& root) {
  auto is_file = [&](const std::string& path) {
    return fs::is_regular_file(fs::symlink_status(root / path));
  };
  for (const std::string& path : source.Describe(0).source_paths) {
    if (is_file(path)) return DamagedFile{path, path};
    const size_t colon = path.rfind(':');
    if (colon != std::string::npos && is_file(path.substr(0, colon))) {
      return DamagedFile{path.substr(0, colon), path.substr(0, colon)};
    }
  }
  return std::nullopt;
}

// Keys of the samples, and of those that read `file` (a source path that is
// `file` or a member of it).
struct SampleKeys {
  std::vector<std::string> all;
  std::set<std::string> using_file;
};

SampleKeys KeysOf(const SampleSource& source, const std::string& file) {
  SampleKeys keys;
  for (size_t i = 0; i < source.NumSamples(); ++i) {
    const PlannedSample planned = source.Describe(i);
    keys.all.push_back(planned.key);
    for (const std::string& path : planned.source_paths) {
      if (path == file || path.starts_with(file + ":")) {
        keys.using_file.insert(planned.key);
      }
    }
  }
  return keys;
}

class ReaderConformance : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override { work_ = testing::TestDir(); }
  void TearDown() override { fs::remove_all(work_); }

  const std::string& dataset() const { return GetParam(); }

  PipelineSummary Convert(const SampleSource& source,
                          const fs::path& out,
                          OnError on_error) const {
    PipelineOptions pipeline;
    pipeline.out_dir = out;
    pipeline.prefix = dataset();
    pipeline.format = ShardFormat::kTar;
    pipeline.threads = 2;
    pipeline.on_error = on_error;
    return RunShardPipeline(source, pipeline);
  }

  // Validates the shards at `out` (as `panconvert validate` does): every one
  // of the `samples` checked, none failed.
  void ExpectValidates(const fs::path& out, uint64_t samples) const {
    ValidationOptions validation;
    validation.threads = 2;
    const ValidationReport report = ValidateShards(out, validation);
    EXPECT_FALSE(report.any_failed()) << report.Text();
    ASSERT_EQ(report.datasets.size(), 1u);
    const DatasetValidation& result = report.datasets.front();
    EXPECT_EQ(result.name, dataset());
    EXPECT_EQ(result.checked, samples);
    EXPECT_EQ(result.failed, 0u) << report.Text();
    EXPECT_EQ(result.errors, 0u) << report.Text();
  }

  // Copies the synthetic tree, removes or truncates to half its size the
  // first sample's first regular file and expects a reject naming it (or, for
  // EnumerationFiles, an open() naming it) while every sample that does not
  // read the file still converts.
  enum class Damage { kRemoved, kTruncated };
  void ExpectDamageNamed(Damage damage);

  fs::path work_;
};

TEST_P(ReaderConformance, SynthConvertsVerifiesAndValidates) {
  const fs::path& root = SynthRoot(dataset());
  const std::unique_ptr<SampleSource> source =
      OpenReader(dataset(), Options(root));
  ASSERT_GE(source->NumSamples(), 2u);
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    const PlannedSample planned = source->Describe(i);
    EXPECT_FALSE(planned.planning_error)
        << planned.key << ": " << planned.planning_error->what();
  }
  const fs::path out = work_ / "out";
  try {
    const PipelineSummary summary = Convert(*source, out, OnError::kFail);
    EXPECT_EQ(summary.written_samples, source->NumSamples());
    EXPECT_EQ(summary.rejected_samples, 0u);
  } catch (const std::exception& e) {
    FAIL() << "conversion failed: " << Message(e);
  }
  const VerifyReport verify = VerifyShards(out);
  EXPECT_TRUE(verify.ok()) << verify.ToJson().dump(2);

  // Validation by warping is most of the cost at native image sizes: the
  // first sample of each task, converted alone, is checked.
  for (TaskKind task : TasksOf(*source)) {
    ReaderOptions options = Options(root);
    options.tasks = {task};
    options.limit = kValidatedPerTask;
    const fs::path task_out = work_ / std::string(TaskKindName(task));
    const std::unique_ptr<SampleSource> task_source =
        OpenReader(dataset(), options);
    ASSERT_EQ(Convert(*task_source, task_out, OnError::kFail).written_samples,
              task_source->NumSamples());
    ExpectValidates(task_out, task_source->NumSamples());
  }
}

TEST_P(ReaderConformance, BadRootIsFileErrorNamingIt) {
  const fs::path missing = work_ / "missing";
  const fs::path empty = work_ / "empty";
  fs::create_directories(empty);
  for (const fs::path& root : {missing, empty}) {
    try {
      OpenReader(dataset(), Options(root));
      ADD_FAILURE() << "opened " << root;
    } catch (const FileError& e) {
      EXPECT_NE(Message(e).find(root.string()), std::string::npos)
          << Message(e);
    } catch (const std::exception& e) {
      ADD_FAILURE() << root << ": not a FileError: " << Message(e);
    }
  }
}

TEST_P(ReaderConformance, UnknownChoiceIsInvalidArgumentNamingIt) {
  const std::string bad = "no_such_value";
  const std::vector<std::pair<std::string, std::string ReaderOptions::*>>
      choices = {{"split", &ReaderOptions::split},
                 {"pass", &ReaderOptions::pass},
                 {"camera", &ReaderOptions::camera}};
  for (const auto& [option, member] : choices) {
    ReaderOptions options = Options(SynthRoot(dataset()));
    options.*member = bad;
    try {
      OpenReader(dataset(), options);
      ADD_FAILURE() << "--" << option << " " << bad << " accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(Message(e).find(bad), std::string::npos) << Message(e);
    } catch (const std::exception& e) {
      ADD_FAILURE() << "--" << option
                    << ": not std::invalid_argument: " << Message(e);
    }
  }
}

TEST_P(ReaderConformance, TaskNotEmittedIsInvalidArgument) {
  const std::set<TaskKind> emitted = EmittedTasks(dataset());
  for (TaskKind task : {TaskKind::kFlow, TaskKind::kStereo, TaskKind::kPosed}) {
    if (emitted.count(task) > 0) continue;
    ReaderOptions options = Options(SynthRoot(dataset()));
    options.tasks = {task};
    EXPECT_THROW(OpenReader(dataset(), options), std::invalid_argument)
        << TaskKindName(task);
  }
}

void ReaderConformance::ExpectDamageNamed(Damage damage) {
  const fs::path& clean_root = SynthRoot(dataset());
  const std::unique_ptr<SampleSource> clean =
      OpenReader(dataset(), Options(clean_root));
  ASSERT_GT(clean->NumSamples(), 0u);
  const std::optional<DamagedFile> damaged =
      FirstSampleFile(*clean, clean_root);
  ASSERT_TRUE(damaged) << "no regular file among the source paths of "
                       << clean->Describe(0).key;
  const std::string& file = damaged->source_path;
  const SampleKeys keys = KeysOf(*clean, file);

  const fs::path root = work_ / "root";
  fs::copy(clean_root, root, fs::copy_options::recursive);
  const fs::path damaged_file = root / damaged->file;
  if (damage == Damage::kRemoved) {
    fs::remove(damaged_file);
  } else {
    fs::resize_file(damaged_file, fs::file_size(damaged_file) / 2);
  }
  std::unique_ptr<SampleSource> source;
  try {
    source = OpenReader(dataset(), Options(root));
  } catch (const FileError& e) {
    EXPECT_NE(Message(e).find(file), std::string::npos) << Message(e);
    EXPECT_EQ(EnumerationFiles().count(dataset()), 1u)
        << "open() failed instead of rejecting the samples of " << file << ": "
        << Message(e);
    return;
  }
  const fs::path out = work_ / "out";
  const PipelineSummary summary = Convert(*source, out, OnError::kSkip);
  EXPECT_EQ(summary.written_samples + summary.rejected_samples,
            source->NumSamples());
  size_t naming = 0;
  std::string reasons;
  for (const nlohmann::json& reject : ReadRejects(out)) {
    const std::string reason = reject.at("reason").get<std::string>();
    naming += reason.find(file) != std::string::npos ? 1 : 0;
    reasons += "\n  " + reject.at("key").get<std::string>() + ": " + reason;
  }
  const bool traceless =
      damage == Damage::kRemoved && SelfContainedFiles().count(dataset()) > 0;
  if (!traceless) {
    EXPECT_GE(naming, 1u) << "no reject names " << file
                          << "; rejects:" << reasons;
  }
  const ShardDataset shards(out);
  for (const std::string& key : keys.all) {
    if (keys.using_file.count(key) > 0) continue;
    EXPECT_TRUE(shards.Contains(key)) << key << " does not read " << file
                                      << " but was lost; rejects:" << reasons;
  }
  // Nothing new either: a missing frame must not pair its neighbours.
  const std::set<std::string> clean_keys(keys.all.begin(), keys.all.end());
  for (const std::string& key : shards.keys()) {
    EXPECT_EQ(clean_keys.count(key), 1u)
        << key << " is converted from the damaged tree only";
  }
}

TEST_P(ReaderConformance, MissingFileIsRejectNamingIt) {
  ExpectDamageNamed(Damage::kRemoved);
}

TEST_P(ReaderConformance, TruncatedFileIsRejectNamingIt) {
  ExpectDamageNamed(Damage::kTruncated);
}

INSTANTIATE_TEST_SUITE_P(Registry,
                         ReaderConformance,
                         ::testing::ValuesIn(RegisteredReaders()),
                         Name);

}  // namespace
}  // namespace panconvert
