// `panconvert build RECIPE --out DIR`: a training corpus from a recipe, on one
// machine or as one worker of a split build (docs/recipes.md, docs/slurm.md).

#include "core/text.h"
#include "corpus/corpus_build.h"
#include "corpus/recipe.h"
#include "corpus/recipe_check.h"
#include "tools/commands.h"
#include "tools/interrupt.h"
#include "tools/progress.h"

#include <nlohmann/json.hpp>

#include <iostream>
#include <memory>
#include <string>

namespace panconvert::tools {
namespace {

struct BuildCommandOptions {
  std::string recipe;
  std::string out;
  int64_t worker_index = -1;
  uint64_t num_workers = 1;
  bool index = false;
  bool check_only = false;
  int threads = 0;
  std::string on_error = "skip";
  std::string progress = "auto";
  bool force = false;
  bool json = false;
};

void PrintHuman(const nlohmann::json& summary) {
  const auto count = [](const nlohmann::json& n, const char* unit) {
    return CountOf(n.get<uint64_t>(), unit);
  };
  for (const nlohmann::json& d : summary["datasets"]) {
    std::cout << d["dataset"].get<std::string>() << ": "
              << count(d["shards"], "shard") << " (" << d["shards_kept"]
              << " kept, " << d["shards_written"] << " written), "
              << d["written_samples"] << " samples written, "
              << d["kept_samples"] << " kept, " << d["rejected_samples"]
              << " rejected\n";
  }
  if (summary.contains("corpus")) {
    // target_samples is what the recipe reports against, never a limit.
    std::cout << "corpus: " << count(summary["num_samples"], "sample") << " ("
              << summary["num_rejects"]
              << " rejected; the recipe's target_samples add up to "
              << summary["target_samples"] << ") -> "
              << summary["corpus"].get<std::string>() << "\n";
  } else {
    std::cout << "worker " << summary["worker_index"] << " of "
              << summary["num_workers"]
              << " done; run `panconvert build RECIPE --out DIR --index` once "
                 "every worker has finished\n";
  }
}

// `--check`: every dataset enumerated as the build would open it; exit 2
// when a root is missing or empty (all are listed).
int CheckOnly(const Recipe& recipe, const BuildCommandOptions& o) {
  const RecipeCheck check =
      CheckRecipeOnDisk(recipe, o.out, [] { return !InterruptRequested(); });
  if (!check.complete) {
    throw Interrupted(std::to_string(check.datasets.size()) + " of " +
                      std::to_string(recipe.datasets.size()) +
                      " datasets checked; nothing was written");
  }
  if (o.json) {
    std::cout << check.ToJson().dump(2) << "\n";
  } else {
    std::cout << o.recipe << ": recipe '" << recipe.name << "'\n"
              << check.Table();
    if (check.ok()) {
      std::cout << "every dataset's root enumerates; ready to build\n";
    }
  }
  return check.ok() ? kExitOk : kExitDataError;
}

// The corpus build's options from the flags (--index, --worker-index and
// the rest); the progress reporters are the caller's.
CorpusBuildOptions CorpusOptions(const BuildCommandOptions& o) {
  CorpusBuildOptions options;
  options.out_dir = o.out;
  if (o.index && o.worker_index >= 0) {
    throw std::invalid_argument(
        "--index and --worker-index exclude each other");
  }
  if (o.index) {
    options.step = CorpusBuildOptions::Step::kIndex;
  } else if (o.worker_index >= 0) {
    options.step = CorpusBuildOptions::Step::kWorker;
    options.worker_index = static_cast<uint64_t>(o.worker_index);
  }
  options.num_workers = o.num_workers;
  options.threads = o.threads;
  options.on_error = ParseOnError(o.on_error);
  options.force = o.force;
  options.cancelled = [] { return InterruptRequested(); };
  return options;
}

int RunBuild(const BuildCommandOptions& o) {
  const Recipe recipe = LoadRecipe(o.recipe);
  if (o.check_only) return CheckOnly(recipe, o);
  CorpusBuildOptions options = CorpusOptions(o);
  const std::string progress = o.progress;
  const CommandProgress planning(progress, "plan", "dataset", "planned");
  options.plan_progress = planning.Callback();
  options.make_progress = [progress](const std::string& dataset) {
    return MakeProgressReporter(progress, dataset);
  };
  nlohmann::json summary;
  try {
    summary = BuildCorpus(recipe, options);
  } catch (const PipelineCancelled& e) {
    throw Interrupted(e.what());  // the corpus's shard counts
  } catch (const ProgressCancelled&) {
    throw Interrupted(planning.HowFar() + "; nothing converted yet");
  }
  if (o.json) {
    std::cout << summary.dump(2) << "\n";
  } else {
    PrintHuman(summary);
  }
  return kExitOk;
}

void AddBuildOptions(CLI::App* cmd, BuildCommandOptions* o) {
  cmd->add_option("recipe", o->recipe, "Recipe JSON (manifests/*.json)")
      ->required();
  cmd->add_option("--out", o->out, "Output folder of the corpus")->required();
  cmd->add_option("--worker-index",
                  o->worker_index,
                  "Convert only this worker's shards (0-based; with "
                  "--num-workers; no index is written)")
      ->check(NonNegative());
  cmd->add_option("--num-workers",
                  o->num_workers,
                  "Number of workers sharing the build (global shard g goes "
                  "to worker g mod N)")
      ->check(Positive());
  cmd->add_flag("--index",
                o->index,
                "After every worker: check that each planned shard is "
                "published and write the indexes (exit 3 naming missing "
                "shards)");
  cmd->add_flag("--check",
                o->check_only,
                "Only check: load the recipe, open and enumerate every "
                "dataset on disk as the build would (no conversion), print "
                "samples per task and rejects so far, list every missing or "
                "empty root (exit 2)");
  cmd->add_option("--threads", o->threads, "Threads (0 = all cores)")
      ->check(NonNegative());
  cmd->add_option("--on-error",
                  o->on_error,
                  "skip: bad samples go to rejects.jsonl; fail: stop at the "
                  "first (exit 2)")
      ->check(CLI::IsMember({"skip", "fail"}));
  AddProgressOption(cmd, &o->progress);
  cmd->add_flag("--force",
                o->force,
                "Rewrite shards that verify, and replace the output of "
                "another recipe or conversion that --out holds");
  cmd->add_flag("--json", o->json, "Print the summary as one JSON document");
}

}  // namespace

CLI::App* AddBuildCommand(CLI::App& app, int* exit_code) {
  auto o = std::make_shared<BuildCommandOptions>();
  CLI::App* cmd = app.add_subcommand(
      "build",
      "Build a training corpus from a recipe (manifests/panmatch.json): plan "
      "every dataset, convert its shards (all, or one worker's share), write "
      "DIR/<dataset>/index.json and DIR/corpus.json; see docs/recipes.md");
  AddExamples(
      cmd,
      "Examples:\n  panconvert build manifests/panmatch.json --out "
      "/data/corpus --check\n  panconvert build manifests/panmatch.json "
      "--out /data/corpus\n  panconvert build manifests/panmatch.json --out "
      "/data/corpus --worker-index 0 --num-workers 8  (docs/slurm.md)");
  AddBuildOptions(cmd, o.get());
  cmd->callback([o, exit_code] { *exit_code = RunBuild(*o); });
  return cmd;
}

}  // namespace panconvert::tools
