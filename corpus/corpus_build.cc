#include "corpus/corpus_build.h"

#include "core/sha256.h"
#include "corpus/stereo_augmentation.h"
#include "formats/atomic_file.h"
#include "formats/file_error.h"
#include "pipeline/output_folder.h"
#include "readers/reader.h"
#include "readers/registry.h"

#include <fstream>
#include <map>
#include <optional>
#include <sstream>
#include <stdexcept>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

constexpr int kCorpusVersion = 1;

std::string ReadText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError(path, "cannot read");
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

void WriteAtomically(const fs::path& path, const std::string& text) {
  AtomicFileWriter writer(path);
  writer.Write(
      ByteSpan(reinterpret_cast<const uint8_t*>(text.data()), text.size()));
  writer.Publish();
}

ReaderOptions RecipeReaderOptions(const Recipe& recipe,
                                  const RecipeDataset& dataset) {
  ReaderOptions reader;
  reader.root = dataset.root;
  reader.tasks = dataset.tasks;
  reader.split = dataset.split;
  reader.pass = dataset.pass;
  reader.camera = dataset.camera;
  reader.limit = dataset.limit;
  reader.seed = recipe.seed;
  reader.exclusion_file = dataset.exclusion_file;
  reader.split_file = dataset.split_file;
  reader.follow_symlinks = dataset.follow_symlinks;
  reader.declared = dataset.options;
  return reader;
}

PipelineOptions DatasetPipelineOptions(const Recipe& recipe,
                                       const RecipeDataset& dataset,
                                       const CorpusBuildOptions& options) {
  PipelineOptions pipeline;
  pipeline.out_dir = options.out_dir / dataset.name;
  pipeline.prefix = dataset.name;
  pipeline.flow_codec = ParseFlowCodec(recipe.flow_codec);
  pipeline.shard_samples = recipe.shard_samples;
  pipeline.threads = options.threads;
  pipeline.on_error = options.on_error;
  pipeline.force = options.force;
  pipeline.take_over = options.force;
  pipeline.cancelled = options.cancelled;
  pipeline.extra_options = {{"recipe", recipe.name},
                            {"recipe_seed", recipe.seed}};
  pipeline.selection_options =
      ReaderIdentityJson(RecipeReaderOptions(recipe, dataset));
  if (const std::string problem = pipeline.Check(); !problem.empty()) {
    throw std::invalid_argument(problem);
  }
  return pipeline;
}

struct PlannedDataset {
  const RecipeDataset* entry = nullptr;
  std::unique_ptr<SampleSource> source;
  PipelineOptions pipeline;
  uint64_t shards = 0;
  uint64_t first_global_shard = 0;
};

// corpus.json's entry for one dataset, from its index.json.
json CorpusDatasetEntry(const RecipeDataset& entry, const fs::path& out_dir) {
  const fs::path index_path = out_dir / entry.name / "index.json";
  json index;
  try {
    index = json::parse(ReadText(index_path));
  } catch (const json::exception& e) {
    throw IoError(index_path, std::string("does not parse: ") + e.what());
  }
  json shards = json::array();
  for (const json& shard : index.at("shardlist")) {
    shards.push_back(
        {{"url", entry.name + "/" + shard.at("url").get<std::string>()},
         {"nsamples", shard.at("nsamples")}});
  }
  const uint64_t samples = index.at("num_samples").get<uint64_t>();
  const uint64_t rejects = index.at("num_rejects").get<uint64_t>();
  json item = {{"name", entry.name},
               {"index", entry.name + "/index.json"},
               {"index_sha256", Sha256Hex(ReadText(index_path))},
               {"shardlist", shards},
               {"num_samples", samples},
               {"num_rejects", rejects},
               {"num_planned", index.at("num_planned")},
               {"tasks", index.at("tasks")},
               {"target_samples", entry.target_samples},
               {"weight", entry.weight},
               {"stages", entry.stages}};
  item["target_fraction"] =
      entry.target_samples > 0 ? json(static_cast<double>(samples) /
                                      static_cast<double>(entry.target_samples))
                               : json();
  return item;
}

// Per stage: the datasets and the probability that a draw of the weighted
// mixture comes from each (weight = per-sample repeat factor, as RAFT's
// "100 * sintel"): p_d = w_d n_d / sum_e w_e n_e. `datasets` holds
// CorpusDatasetEntry of each planned dataset, in the same order.
json CorpusStages(const Recipe& recipe,
                  const std::vector<PlannedDataset>& planned,
                  const json& datasets) {
  std::map<std::string, json> stage_members;
  std::map<std::string, double> stage_mass;
  for (size_t k = 0; k < planned.size(); ++k) {
    const RecipeDataset& entry = *planned[k].entry;
    const auto samples = datasets[k]["num_samples"].get<uint64_t>();
    for (const std::string& stage : entry.stages) {
      stage_members[stage].push_back(entry.name);
      stage_mass[stage] += entry.weight * static_cast<double>(samples);
    }
  }
  json stages = json::object();
  for (const std::string& stage : recipe.stages) {
    json probabilities = json::object();
    uint64_t samples = 0;
    for (const PlannedDataset& d : planned) {
      const RecipeDataset& entry = *d.entry;
      if (std::find(entry.stages.begin(), entry.stages.end(), stage) ==
          entry.stages.end())
        continue;
      for (const json& item : datasets) {
        if (item["name"] != entry.name) continue;
        const auto n = item["num_samples"].get<uint64_t>();
        samples += n;
        probabilities[entry.name] =
            stage_mass[stage] > 0
                ? entry.weight * static_cast<double>(n) / stage_mass[stage]
                : 0.0;
      }
    }
    stages[stage] = {
        {"datasets",
         stage_members.count(stage) ? stage_members[stage] : json::array()},
        {"num_samples", samples},
        {"probability", probabilities}};
  }
  return stages;
}

// corpus.json from the per-dataset index files (identical whoever wrote them).
json CorpusIndex(const Recipe& recipe,
                 const std::vector<PlannedDataset>& planned,
                 const fs::path& out_dir) {
  json datasets = json::array();
  uint64_t total_samples = 0, total_rejects = 0, total_target = 0;
  for (const PlannedDataset& d : planned) {
    json item = CorpusDatasetEntry(*d.entry, out_dir);
    total_samples += item["num_samples"].get<uint64_t>();
    total_rejects += item["num_rejects"].get<uint64_t>();
    total_target += d.entry->target_samples;
    datasets.push_back(std::move(item));
  }
  return {{"corpus_version", kCorpusVersion},
          {"recipe", recipe.name},
          {"recipe_seed", recipe.seed},
          {"datasets", datasets},
          {"stages", CorpusStages(recipe, planned, datasets)},
          {"num_samples", total_samples},
          {"num_rejects", total_rejects},
          {"target_samples", total_target}};
}

// corpus.json or build_plan.json as panconvert wrote it (nullopt when
// absent); FolderConflict naming the file for anything else.
std::optional<json> ReadOwnCorpusFile(const fs::path& path) {
  std::error_code error;
  if (!fs::exists(fs::symlink_status(path, error))) return std::nullopt;
  try {
    json doc = json::parse(ReadText(path));
    doc.at("corpus_version").get<int>();
    doc.at("recipe").get<std::string>();
    return doc;
  } catch (const std::exception& e) {
    ThrowForeignFile(path, std::string("not a corpus file: ") + e.what());
  }
}

// Locks the corpus folder (shared plus the worker's own slot for a worker)
// and checks that its build_plan.json and corpus.json, where present, are
// panconvert's and of this recipe (unless force).
OutputFolderLock LockCorpusFolder(const Recipe& recipe,
                                  const CorpusBuildOptions& options) {
  using Step = CorpusBuildOptions::Step;
  OutputFolderLock lock(options.out_dir,
                        options.step == Step::kWorker
                            ? OutputFolderLock::Mode::kShared
                            : OutputFolderLock::Mode::kExclusive);
  if (options.step == Step::kWorker) {
    lock.LockWorkerSlot(options.worker_index);
  }
  const std::optional<json> earlier =
      ReadOwnCorpusFile(options.out_dir / "build_plan.json");
  ReadOwnCorpusFile(options.out_dir / "corpus.json");
  if (earlier && earlier->at("recipe") != recipe.name && !options.force) {
    throw FolderConflict(
        options.out_dir.string() + " holds the corpus of recipe '" +
        earlier->at("recipe").get<std::string>() + "' (asked: '" + recipe.name +
        "'); use another --out, or --force to replace it");
  }
  return lock;
}

// Shards of `d` that this step converts (all, or the worker's share).
uint64_t ShardsHandled(const PlannedDataset& d,
                       const CorpusBuildOptions& options) {
  if (options.step != CorpusBuildOptions::Step::kWorker) return d.shards;
  uint64_t n = 0;
  for (uint64_t s = 0; s < d.shards; ++s) {
    n += (d.first_global_shard + s) % options.num_workers ==
         options.worker_index;
  }
  return n;
}

}  // namespace

std::string CorpusBuildOptions::Check() const {
  if (out_dir.empty()) return "--out is required";
  if (num_workers < 1) return "--num-workers must be >= 1";
  if (worker_index >= num_workers) {
    return "--worker-index must be in [0, " + std::to_string(num_workers - 1) +
           "]";
  }
  if (step != Step::kWorker && num_workers != 1) {
    return "--num-workers needs --worker-index";
  }
  return {};
}

std::unique_ptr<SampleSource> OpenRecipeDataset(const Recipe& recipe,
                                                const RecipeDataset& dataset) {
  std::unique_ptr<SampleSource> source =
      GetReader(dataset.name).Open(RecipeReaderOptions(recipe, dataset));
  if (dataset.stereo_augmentation) {
    source = AugmentStereoSamples(
        std::move(source), *dataset.stereo_augmentation, recipe.seed);
  }
  return source;
}

namespace {

// Every dataset of the recipe enumerated and its shards planned, numbered
// globally in recipe order (the workers' assignment).
struct CorpusPlan {
  std::vector<PlannedDataset> datasets;
  uint64_t shards = 0;
  json build_plan;  // build_plan.json
};

CorpusPlan PlanCorpus(const Recipe& recipe, const CorpusBuildOptions& options) {
  CorpusPlan corpus;
  json plan_datasets = json::array();
  ProgressCounter planning(options.plan_progress, recipe.datasets.size());
  for (const RecipeDataset& entry : recipe.datasets) {
    if (options.cancelled && options.cancelled()) {
      throw PipelineCancelled(
          "stopped while planning (" + std::to_string(corpus.datasets.size()) +
          " of " + std::to_string(recipe.datasets.size()) +
          " datasets planned, nothing written yet); run the same command "
          "again to resume");
    }
    planning.ThrowIfStopped();
    PlannedDataset d;
    d.entry = &entry;
    d.source = OpenRecipeDataset(recipe, entry);
    d.pipeline = DatasetPipelineOptions(recipe, entry, options);
    const ShardPlan plan = PlanShards(*d.source, d.pipeline);
    d.shards = plan.shards.size();
    d.first_global_shard = corpus.shards;
    corpus.shards += d.shards;
    plan_datasets.push_back({{"name", entry.name},
                             {"samples", d.source->NumSamples()},
                             {"shards", d.shards},
                             {"first_global_shard", d.first_global_shard},
                             {"plan_sha256", plan.sha256}});
    corpus.datasets.push_back(std::move(d));
    planning.Advance();
  }
  planning.ThrowIfStopped();
  corpus.build_plan = {{"corpus_version", kCorpusVersion},
                       {"recipe", recipe.name},
                       {"recipe_seed", recipe.seed},
                       {"datasets", plan_datasets},
                       {"shards", corpus.shards},
                       {"assignment", "global shard g -> worker g mod N"}};
  return corpus;
}

// Writes `text` to `path` unless the file already holds exactly it (every
// worker writes the same bytes).
void WriteIfDifferent(const fs::path& path, const std::string& text) {
  std::ifstream existing(path, std::ios::binary);
  std::ostringstream held;
  if (existing) held << existing.rdbuf();
  if (!existing || held.str() != text) WriteAtomically(path, text);
}

// The pipeline options of `d` for this step: a worker converts its share
// and writes no index; the index step only checks and indexes.
PipelineOptions StepPipelineOptions(const PlannedDataset& d,
                                    const CorpusBuildOptions& options) {
  using Step = CorpusBuildOptions::Step;
  using IndexStep = PipelineOptions::IndexStep;
  PipelineOptions pipeline = d.pipeline;
  if (options.step == Step::kWorker) {
    const uint64_t base = d.first_global_shard;
    const uint64_t n = options.num_workers, i = options.worker_index;
    pipeline.owns_shard = [base, n, i](uint64_t s) {
      return (base + s) % n == i;
    };
    pipeline.index_step = IndexStep::kSkip;
  } else if (options.step == Step::kIndex) {
    pipeline.index_step = IndexStep::kOnly;
  }
  if (options.make_progress && options.step != Step::kIndex) {
    pipeline.progress = options.make_progress(d.entry->name);
  }
  return pipeline;
}

// Converts (or checks, for the index step) dataset by dataset; returns each
// dataset's pipeline summary.
json ConvertDatasets(std::vector<PlannedDataset>& planned,
                     const CorpusBuildOptions& options) {
  json summary_datasets = json::array();
  uint64_t shards_total = 0;
  for (const PlannedDataset& d : planned)
    shards_total += ShardsHandled(d, options);
  uint64_t shards_done = 0;  // of the datasets finished so far
  for (PlannedDataset& d : planned) {
    const PipelineOptions pipeline = StepPipelineOptions(d, options);
    PipelineSummary s;
    try {
      s = RunShardPipeline(*d.source, pipeline);
    } catch (const PipelineCancelled& e) {
      throw PipelineCancelled(shards_done + e.shards_complete(), shards_total);
    }
    shards_done += ShardsHandled(d, options);
    json item = s.ToJson();
    item["dataset"] = d.entry->name;
    summary_datasets.push_back(item);
  }
  return summary_datasets;
}

}  // namespace

nlohmann::json BuildCorpus(const Recipe& recipe,
                           const CorpusBuildOptions& options) {
  if (const std::string problem = options.Check(); !problem.empty()) {
    throw std::invalid_argument(problem);
  }
  using Step = CorpusBuildOptions::Step;
  const OutputFolderLock lock = LockCorpusFolder(recipe, options);
  const fs::path corpus_path = options.out_dir / "corpus.json";
  CorpusPlan corpus = PlanCorpus(recipe, options);
  WriteIfDifferent(options.out_dir / "build_plan.json",
                   corpus.build_plan.dump(1) + "\n");
  if (options.step != Step::kIndex) {
    std::error_code ignored;
    if (fs::exists(corpus_path, ignored)) fs::remove(corpus_path, ignored);
  }
  json summary = {{"recipe", recipe.name},
                  {"step",
                   options.step == Step::kAll      ? "all"
                   : options.step == Step::kWorker ? "worker"
                                                   : "index"},
                  {"datasets", ConvertDatasets(corpus.datasets, options)},
                  {"shards", corpus.shards}};
  if (options.step == Step::kWorker) {
    summary["worker_index"] = options.worker_index;
    summary["num_workers"] = options.num_workers;
    return summary;
  }
  // The corpus index, last.
  const json corpus_index =
      CorpusIndex(recipe, corpus.datasets, options.out_dir);
  WriteAtomically(corpus_path, corpus_index.dump(1) + "\n");
  summary["corpus"] = corpus_path.string();
  summary["num_samples"] = corpus_index["num_samples"];
  summary["num_rejects"] = corpus_index["num_rejects"];
  summary["target_samples"] = corpus_index["target_samples"];
  return summary;
}

}  // namespace panconvert
