#pragma once

// Building a training corpus from a recipe (DESIGN.md §3,
// docs/recipes.md), on one machine or split over workers (Slurm job array,
// docs/slurm.md).
//
//   DIR/build_plan.json                 datasets in recipe order, their shard
//                                       counts and first global shard number
//   DIR/<dataset>/plan.json, <dataset>-000000.tar, ..., index.json
//   DIR/corpus.json                     written last, by the index step
//
// Planning enumerates every dataset of the recipe (file names only) and
// assigns samples to shards in enumeration order; shards never mix
// datasets. Shard s of the dataset whose first global shard number is g0 has
// global number g = g0 + s; worker i of N converts the shards with
// g mod N == i. The plan depends only on the recipe, the datasets on disk and
// the seed, so every worker computes the same plan, and 1 or N workers write
// byte-identical files. Everything resumes: rerunning converts only shards
// that do not verify.

#include "corpus/recipe.h"
#include "pipeline/shard_pipeline.h"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <functional>
#include <memory>
#include <string>

namespace panconvert {

struct CorpusBuildOptions {
  std::filesystem::path out_dir;
  enum class Step {
    kAll,     // plan, convert every shard, write the indexes
    kWorker,  // plan, convert worker_index's shards, no index
    kIndex,   // every shard must verify; write index.json files + corpus.json
  };
  Step step = Step::kAll;
  uint64_t worker_index = 0;
  uint64_t num_workers = 1;
  int threads = 0;
  OnError on_error = OnError::kSkip;
  // Rewrite shards that verify, and replace the output of another recipe or
  // conversion that the folder holds (PipelineOptions::take_over).
  bool force = false;
  // Polled while planning and converting (PipelineOptions::cancelled); true
  // stops the build with PipelineCancelled counting the corpus's shards.
  std::function<bool()> cancelled;
  // Per dataset progress (label = dataset name); may be empty.
  std::function<std::function<bool(const PipelineProgress&)>(
      const std::string& dataset)>
      make_progress;
  // Planning: called after each dataset of the recipe is enumerated and
  // planned; returning false stops the build (ProgressCancelled).
  ProgressCallback plan_progress;

  // Empty when valid, else the first problem naming the option.
  std::string Check() const;
};

// Opens the sample source of one recipe entry (the reader with the entry's
// options, hypersim/megadepth with their pairs file, the stereo augmentation
// wrapped around it where the entry asks for it).
std::unique_ptr<SampleSource> OpenRecipeDataset(const Recipe& recipe,
                                                const RecipeDataset& dataset);

// Runs one step of a build; returns a summary (per dataset: shards, written,
// kept, rejected; the corpus index path for kAll/kIndex). Locks the corpus
// folder first (pipeline/output_folder.h): exclusively for kAll and
// kIndex; shared for kWorker, plus worker_index's own slot. Throws as
// RunShardPipeline does (IoError exit 3, FileError exit 2 under
// OnError::kFail, std::invalid_argument for bad options, FolderConflict for
// a corpus.json / build_plan.json panconvert did not write or one of another
// recipe without force, FolderLocked, PipelineCancelled).
nlohmann::json BuildCorpus(const Recipe& recipe,
                           const CorpusBuildOptions& options);

}  // namespace panconvert
