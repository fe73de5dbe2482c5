// panconvert <dataset> --root DIR --out SHARDS: one subcommand per dataset
// whose reader exists (readers/registry.cc), all with the same
// options; the reader enumerates, converters/shard_pipeline writes shards.

#include "core/text.h"
#include "tools/commands.h"
#include "tools/interrupt.h"
#include "tools/progress.h"

#include <nlohmann/json.hpp>

#include "pipeline/shard_pipeline.h"
#include "readers/hypersim.h"
#include "readers/megadepth.h"
#include "readers/reader.h"
#include "readers/registry.h"
#include <chrono>
#include <cstdint>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>
#include <unistd.h>

namespace panconvert::tools {
namespace {

// This process's peak resident memory (VmHWM of /proc/self/status) in MiB,
// or -1 where that is not readable. Not getrusage's ru_maxrss: after
// posix_spawn (vfork + exec) that is at least the parent's peak, so a
// parent holding gigabytes would make every conversion look that large.
double PeakResidentMib() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmHWM:", 0) == 0) {
      try {
        return std::stod(line.substr(6)) / 1024.0;  // "VmHWM:   1234 kB"
      } catch (const std::exception&) {
        return -1.0;
      }
    }
  }
  return -1.0;
}

struct DatasetCommandOptions {
  std::string root;
  std::string out;
  std::string tasks;
  std::string split;
  std::string pass;
  std::string camera;
  std::string exclusion_file;
  std::string split_file;
  bool follow_symlinks = false;
  uint64_t limit = 0;
  uint64_t seed = 0;
  int threads = 0;
  std::string on_error = "skip";
  uint64_t shard_samples = 1000;
  uint64_t shard_bytes = 0;
  std::string format = "tar";
  std::string flow_codec = "npy";
  std::string prefix;  // "" = the dataset name
  bool force = false;
  std::string progress = "auto";
  bool json = false;
  // Posed datasets: pair selection (core/pair_selection.h, MegaDepth SfM
  // overlap) and Hypersim's camera parameters.
  HypersimOptions hypersim;
  std::string pairs_file;
  std::string camera_parameters;
  MegaDepthPairOptions megadepth;
};

// The posed readers take their pair-selection options; the others are
// opened through the registry.
std::unique_ptr<SampleSource> OpenDatasetSource(
    const DatasetInfo& info,
    const DatasetCommandOptions& o,
    const ReaderOptions& reader_options) {
  if (info.name == "hypersim") {
    HypersimOptions hypersim = o.hypersim;
    hypersim.camera_parameters = o.camera_parameters;
    std::vector<HypersimPair> pairs;
    if (!o.pairs_file.empty()) pairs = ReadHypersimPairs(o.pairs_file);
    return OpenHypersim(
        reader_options, hypersim, o.pairs_file.empty() ? nullptr : &pairs);
  }
  if (info.name == "megadepth") {
    std::vector<MegaDepthListedPair> pairs;
    if (!o.pairs_file.empty()) pairs = ReadMegaDepthPairsFile(o.pairs_file);
    return OpenMegaDepth(
        reader_options, o.megadepth, o.pairs_file.empty() ? nullptr : &pairs);
  }
  return info.reader->open(reader_options);
}

void RunDatasetCommand(const DatasetInfo& info,
                       const DatasetCommandOptions& o,
                       int* exit_code) {
  ReaderOptions reader_options;
  reader_options.root = o.root;
  if (!o.tasks.empty()) reader_options.tasks = ParseTaskList(o.tasks);
  reader_options.split = o.split;
  reader_options.pass = o.pass;
  reader_options.camera = o.camera;
  reader_options.limit = o.limit;
  reader_options.seed = o.seed;
  reader_options.exclusion_file = o.exclusion_file;
  reader_options.split_file = o.split_file;
  reader_options.follow_symlinks = o.follow_symlinks;

  PipelineOptions pipeline;
  pipeline.out_dir = o.out;
  pipeline.prefix = o.prefix.empty() ? std::string(info.name) : o.prefix;
  pipeline.format = ParseShardFormat(o.format);
  pipeline.flow_codec = ParseFlowCodec(o.flow_codec);
  pipeline.shard_samples = o.shard_samples;
  pipeline.shard_bytes = o.shard_bytes;
  pipeline.threads = o.threads;
  pipeline.on_error = ParseOnError(o.on_error);
  pipeline.force = o.force;
  pipeline.take_over = o.force;
  pipeline.selection_options = ReaderIdentityJson(reader_options, o.pairs_file);
  pipeline.cancelled = [] { return InterruptRequested(); };
  pipeline.progress = MakeProgressReporter(o.progress, std::string(info.name));
  if (const std::string problem = pipeline.Check(); !problem.empty()) {
    throw std::invalid_argument(problem);
  }

  // Readers that read files to plan (pair selection) report it by view.
  const CommandProgress planning(
      o.progress, std::string(info.name) + " planning", "view", "scored");
  reader_options.planning_progress = planning.Callback();
  const auto start = std::chrono::steady_clock::now();
  std::unique_ptr<SampleSource> source = planning.Run(
      [&] { return OpenDatasetSource(info, o, reader_options); },
      " while planning; nothing written, run the same command again");
  source = ConfineToRoot(std::move(source), reader_options);
  const double enumerate_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  PipelineSummary summary;
  try {
    summary = RunShardPipeline(*source, pipeline);
  } catch (const PipelineCancelled& e) {
    throw Interrupted(e.what());
  }
  if (o.json) {
    nlohmann::json doc = summary.ToJson();
    doc["dataset"] = info.name;
    doc["enumerate_seconds"] = enumerate_seconds;
    if (const double peak = PeakResidentMib(); peak >= 0.0) {
      doc["peak_rss_mib"] = peak;
    }
    std::cout << doc.dump(2) << "\n";
  } else {
    std::cout << info.name << ": " << summary.BriefReport() << " -> "
              << summary.index_path.string() << "\n";
    if (summary.flow_bound_invalidated > 0) {
      std::cout << CountOf(summary.flow_bound_invalidated, "flow pixel")
                << " invalid for reaching the flow bound (2 max(W, H) of "
                   "img0; flow_bound_px in each sample's JSON)\n";
    }
    if (summary.rejected_samples > 0) {
      std::cout << "rejected samples are listed in "
                << (std::filesystem::path(o.out) / "rejects.jsonl").string()
                << "\n";
    }
  }
  *exit_code = kExitOk;
}

CLI::App* AddDatasetCommand(CLI::App& app,
                            const DatasetInfo& info,
                            int* exit_code) {
  const DatasetReader& reader = *info.reader;
  std::string help = "Convert " + std::string(info.display_name) +
                     " from its native layout into shards (" +
                     std::string(info.description) + ")";
  if (!reader.docs.empty()) help += "; see " + std::string(reader.docs);
  CLI::App* cmd = app.add_subcommand(std::string(info.name), help);
  const std::string name(info.name);
  AddExamples(cmd,
              reader.synth != nullptr
                  ? "Examples:\n  panconvert synth " + name + " --out /tmp/" +
                        name + "\n  panconvert " + name + " --root /tmp/" +
                        name + " --out /tmp/" + name + "-shards"
                  : "Example:\n  panconvert " + name + " --root /data/" + name +
                        " --out /data/" + name + "-shards");
  auto o = std::make_shared<DatasetCommandOptions>();
  auto list = [](const std::vector<std::string_view>& values) {
    std::string text;
    for (std::string_view v : values)
      text += (text.empty() ? "" : ", ") + std::string(v);
    return text.empty() ? std::string("none") : text;
  };
  cmd->add_option("--root", o->root, "Dataset root folder, as shipped")
      ->required();
  cmd->add_option("--out", o->out, "Output shard folder")->required();
  cmd->add_option("--tasks",
                  o->tasks,
                  "Comma-separated subset of flow,stereo,posed (default: all "
                  "the reader supports)");
  // Only the choices this reader has (readers/registry.cc).
  if (!reader.splits.empty()) {
    cmd->add_option("--split",
                    o->split,
                    "Split: " + list(reader.splits) + " (default: all)");
  }
  if (!reader.passes.empty()) {
    cmd->add_option(
        "--pass",
        o->pass,
        "Render pass: " + list(reader.passes) + " (default: the first)");
  }
  if (!reader.cameras.empty()) {
    cmd->add_option("--camera",
                    o->camera,
                    "Camera: " + list(reader.cameras) + " (default: all)");
  }
  if (reader.exclusion_file) {
    cmd->add_option("--exclusion-file",
                    o->exclusion_file,
                    "The authors' exclusion list (default: its documented "
                    "place under --root)");
  }
  if (reader.split_file) {
    cmd->add_option("--split-file",
                    o->split_file,
                    "The authors' split file (default: its documented place "
                    "under --root)");
  }
  cmd->add_flag("--follow-symlinks",
                o->follow_symlinks,
                "Read sample files whose real path lies outside --root "
                "(default: such samples are rejected)");
  cmd->add_option("--limit",
                  o->limit,
                  "Convert only the first N enumerated samples (0 = all)")
      ->check(NonNegative());
  cmd->add_option("--seed",
                  o->seed,
                  "Seed (recorded; changes bytes where "
                  "the reader samples)")
      ->check(NonNegative());
  cmd->add_option("--threads", o->threads, "Worker threads (0 = all cores)")
      ->check(NonNegative());
  cmd->add_option("--on-error",
                  o->on_error,
                  "skip: record bad samples in rejects.jsonl; fail: stop at "
                  "the first (exit 2)")
      ->check(CLI::IsMember({"skip", "fail"}));
  cmd->add_option("--shard-samples", o->shard_samples, "Samples per shard")
      ->check(Positive());
  cmd->add_option("--shard-bytes",
                  o->shard_bytes,
                  "Byte budget per shard, estimated at planning (0 = none)")
      ->check(NonNegative());
  cmd->add_option("--format", o->format, "Shard format: tar or hdf5")
      ->check(CLI::IsMember({"tar", "hdf5"}));
  cmd->add_option("--flow-codec",
                  o->flow_codec,
                  "Flow member: npy (lossless) or kitti16 (1/64 px, tar "
                  "only)")
      ->check(CLI::IsMember({"npy", "kitti16"}));
  cmd->add_option(
      "--prefix", o->prefix, "Shard name prefix (default: the dataset name)");
  cmd->add_flag("--force",
                o->force,
                "Rewrite every shard, even verified ones, and replace the "
                "output of another conversion that --out holds");
  AddProgressOption(cmd, &o->progress);
  cmd->add_flag("--json", o->json, "Print one JSON document");
  if (info.name == "hypersim") {
    PairSelectionOptions& pairs = o->hypersim.pairs;
    cmd->add_option("--camera-parameters",
                    o->camera_parameters,
                    "metadata_camera_parameters.csv of the dataset's contrib "
                    "folder (default: <root>/metadata_camera_parameters.csv)");
    cmd->add_option("--pairs-file",
                    o->pairs_file,
                    "Convert exactly these pairs (from `panconvert pairs "
                    "hypersim`), both directions");
    cmd->add_option("--window", pairs.window, "Candidate frames within +-N")
        ->check(Positive());
    cmd->add_option("--min-covisibility",
                    pairs.min_covisibility,
                    "Lower end of the covisibility range")
        ->check(CLI::Range(0.0, 1.0));
    cmd->add_option("--max-covisibility",
                    pairs.max_covisibility,
                    "Upper end of the covisibility range")
        ->check(CLI::Range(0.0, 1.0));
    cmd->add_option("--max-rotation",
                    pairs.max_rotation_degrees,
                    "Largest relative rotation, degrees")
        ->check(NonNegative());
    cmd->add_option(
           "--min-baseline", pairs.min_baseline, "Smallest baseline, metres")
        ->check(NonNegative());
    cmd->add_option(
           "--pairs-per-frame", pairs.pairs_per_frame, "Pairs kept per frame")
        ->check(Positive());
    cmd->add_option("--occlusion-threshold",
                    o->hypersim.occlusion_threshold,
                    "Relative depth tolerance of the occlusion test")
        ->check(NonNegative());
  } else if (info.name == "megadepth") {
    cmd->add_option("--min-overlap",
                    o->megadepth.min_overlap,
                    "Lower end of the D2-Net SfM overlap range")
        ->check(CLI::Range(0.0, 1.0));
    cmd->add_option("--max-overlap",
                    o->megadepth.max_overlap,
                    "Upper end of the D2-Net SfM overlap range")
        ->check(CLI::Range(0.0, 1.0));
    cmd->add_option("--pairs-per-image",
                    o->megadepth.max_pairs_per_image,
                    "Pairs kept per image (0 = no cap)")
        ->check(NonNegative());
    cmd->add_option("--pairs-file",
                    o->pairs_file,
                    "Convert exactly these pairs (from `panconvert pairs "
                    "megadepth`), both directions");
  }
  const DatasetInfo* info_ptr = &info;
  cmd->callback([info_ptr, o, exit_code] {
    RunDatasetCommand(*info_ptr, *o, exit_code);
  });
  return cmd;
}

}  // namespace

CLI::App* AddDatasetCommands(CLI::App& app, int* exit_code) {
  CLI::App* last = nullptr;
  for (const DatasetInfo& info : Datasets()) {
    if (info.reader == nullptr || info.reader->open == nullptr) continue;
    last = AddDatasetCommand(app, info, exit_code);
  }
  return last;
}

}  // namespace panconvert::tools
