// panconvert <dataset> --root DIR --out SHARDS: one subcommand per reader of
// the registry (readers/registry.cc), with the common options, the choices
// its spec offers and the options it declares; the reader enumerates,
// pipeline/shard_pipeline writes shards.

#include "core/text.h"
#include "pipeline/shard_pipeline.h"
#include "readers/registry.h"
#include "tools/commands.h"
#include "tools/interrupt.h"
#include "tools/progress.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <fstream>
#include <iostream>
#include <map>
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
  // The reader's declared options as given on the command line, by name.
  std::map<std::string, std::string> declared;
};

// The declared options given, as JSON values of their kinds (a value that
// does not parse is a usage error naming the flag).
nlohmann::json DeclaredJson(const ReaderSpec& spec,
                            const std::map<std::string, std::string>& given) {
  nlohmann::json declared = nlohmann::json::object();
  for (const auto& [name, text] : given) {
    const ReaderOptionSpec& option = *spec.FindOption(name);
    if (option.kind == ReaderOptionSpec::Kind::kPath) {
      declared[name] = text;
      continue;
    }
    try {
      size_t used = 0;
      if (option.kind == ReaderOptionSpec::Kind::kInteger) {
        declared[name] = std::stoll(text, &used);
      } else {
        declared[name] = std::stod(text, &used);
      }
      if (used != text.size()) throw std::invalid_argument(text);
    } catch (const std::logic_error&) {
      throw std::invalid_argument("--" + FlagName(name) + ": '" + text +
                                  "' is not a number");
    }
  }
  return declared;
}

ReaderOptions CommandReaderOptions(const ReaderSpec& spec,
                                   const DatasetCommandOptions& o) {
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
  reader_options.declared = DeclaredJson(spec, o.declared);
  return reader_options;
}

PipelineOptions CommandPipelineOptions(const Reader& reader,
                                       const DatasetCommandOptions& o,
                                       const ReaderOptions& reader_options) {
  PipelineOptions pipeline;
  pipeline.out_dir = o.out;
  pipeline.prefix = o.prefix.empty() ? std::string(reader.name()) : o.prefix;
  pipeline.format = ParseShardFormat(o.format);
  pipeline.flow_codec = ParseFlowCodec(o.flow_codec);
  pipeline.shard_samples = o.shard_samples;
  pipeline.shard_bytes = o.shard_bytes;
  pipeline.threads = o.threads;
  pipeline.on_error = ParseOnError(o.on_error);
  pipeline.force = o.force;
  pipeline.take_over = o.force;
  pipeline.selection_options = ReaderIdentityJson(reader_options);
  pipeline.cancelled = [] { return InterruptRequested(); };
  pipeline.progress =
      MakeProgressReporter(o.progress, std::string(reader.name()));
  if (const std::string problem = pipeline.Check(); !problem.empty()) {
    throw std::invalid_argument(problem);
  }
  return pipeline;
}

void PrintSummary(const Reader& reader,
                  const DatasetCommandOptions& o,
                  const PipelineSummary& summary,
                  double enumerate_seconds) {
  if (o.json) {
    nlohmann::json doc = summary.ToJson();
    doc["dataset"] = reader.name();
    doc["enumerate_seconds"] = enumerate_seconds;
    if (const double peak = PeakResidentMib(); peak >= 0.0) {
      doc["peak_rss_mib"] = peak;
    }
    std::cout << doc.dump(2) << "\n";
    return;
  }
  std::cout << reader.name() << ": " << summary.BriefReport() << " -> "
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

void RunDatasetCommand(const Reader& reader,
                       const DatasetCommandOptions& o,
                       int* exit_code) {
  ReaderOptions reader_options = CommandReaderOptions(reader.spec(), o);
  const PipelineOptions pipeline =
      CommandPipelineOptions(reader, o, reader_options);
  // Readers that read files to plan (pair selection) report it by view.
  const CommandProgress planning(
      o.progress, std::string(reader.name()) + " planning", "view", "scored");
  reader_options.planning_progress = planning.Callback();
  const auto start = std::chrono::steady_clock::now();
  std::unique_ptr<SampleSource> source = planning.Run(
      [&] { return reader.Open(reader_options); },
      " while planning; nothing written, run the same command again");
  const double enumerate_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  PipelineSummary summary;
  try {
    summary = RunShardPipeline(*source, pipeline);
  } catch (const PipelineCancelled& e) {
    throw Interrupted(e.what());
  }
  PrintSummary(reader, o, summary, enumerate_seconds);
  *exit_code = kExitOk;
}

std::string Listed(const std::vector<std::string_view>& values) {
  std::string text;
  for (std::string_view v : values) {
    text += (text.empty() ? "" : ", ") + std::string(v);
  }
  return text.empty() ? std::string("none") : text;
}

// --tasks, and --split / --pass / --camera / --exclusion-file /
// --split-file where the spec has them.
void AddSelectionOptions(CLI::App* cmd,
                         const ReaderSpec& spec,
                         DatasetCommandOptions* o) {
  cmd->add_option("--tasks",
                  o->tasks,
                  "Comma-separated subset of flow,stereo,posed (default: all "
                  "the reader supports)");
  if (!spec.splits.empty()) {
    cmd->add_option("--split",
                    o->split,
                    "Split: " + Listed(spec.splits) + " (default: all)");
  }
  if (!spec.passes.empty()) {
    cmd->add_option(
        "--pass",
        o->pass,
        "Render pass: " + Listed(spec.passes) + " (default: the first)");
  }
  if (!spec.cameras.empty()) {
    cmd->add_option("--camera",
                    o->camera,
                    "Camera: " + Listed(spec.cameras) + " (default: all)");
  } else if (spec.cameras_by_name) {
    cmd->add_option(
        "--camera", o->camera, "Camera name, e.g. cam_00 (default: all)");
  }
  if (spec.exclusion_file) {
    cmd->add_option("--exclusion-file",
                    o->exclusion_file,
                    "The authors' exclusion list (default: its documented "
                    "place under --root)");
  }
  if (spec.split_file) {
    cmd->add_option("--split-file",
                    o->split_file,
                    "The authors' split file (default: its documented place "
                    "under --root)");
  }
}

// One --NAME per option the reader declares; only the options given reach
// ReaderOptions::declared (the reader's defaults apply to the others).
void AddDeclaredOptions(CLI::App* cmd,
                        const ReaderSpec& spec,
                        DatasetCommandOptions* o) {
  using Kind = ReaderOptionSpec::Kind;
  for (const ReaderOptionSpec& option : spec.options) {
    const std::string name(option.name);
    std::string help(option.help);
    if (option.kind == Kind::kInteger) {
      help += " (default: " +
              std::to_string(static_cast<int64_t>(option.default_value)) + ")";
    } else if (option.kind == Kind::kNumber) {
      help += " (default: " + nlohmann::json(option.default_value).dump() + ")";
    }
    cmd->add_option_function<std::string>(
           "--" + FlagName(name),
           [o, name](const std::string& value) { o->declared[name] = value; },
           help)
        ->type_name(option.kind == Kind::kPath      ? "FILE"
                    : option.kind == Kind::kInteger ? "INT"
                                                    : "FLOAT");
  }
}

void AddOutputOptions(CLI::App* cmd, DatasetCommandOptions* o) {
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
}

CLI::App* AddDatasetCommand(CLI::App& app,
                            const Reader& reader,
                            int* exit_code) {
  const ReaderSpec& spec = reader.spec();
  const std::string name(spec.name);
  std::string help = "Convert " + std::string(spec.display_name) +
                     " from its native layout into shards (" +
                     std::string(spec.layout) + ")";
  if (!spec.docs.empty()) help += "; see " + std::string(spec.docs);
  CLI::App* cmd = app.add_subcommand(name, help);
  AddExamples(cmd,
              spec.synth != nullptr
                  ? "Examples:\n  panconvert synth " + name + " --out /tmp/" +
                        name + "\n  panconvert " + name + " --root /tmp/" +
                        name + " --out /tmp/" + name + "-shards"
                  : "Example:\n  panconvert " + name + " --root /data/" + name +
                        " --out /data/" + name + "-shards");
  auto o = std::make_shared<DatasetCommandOptions>();
  cmd->add_option("--root", o->root, "Dataset root folder, as shipped")
      ->required();
  cmd->add_option("--out", o->out, "Output shard folder")->required();
  AddSelectionOptions(cmd, spec, o.get());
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
  AddOutputOptions(cmd, o.get());
  AddDeclaredOptions(cmd, spec, o.get());
  const Reader* reader_ptr = &reader;
  cmd->callback([reader_ptr, o, exit_code] {
    RunDatasetCommand(*reader_ptr, *o, exit_code);
  });
  return cmd;
}

}  // namespace

std::string FlagName(std::string_view option) {
  std::string flag(option);
  std::replace(flag.begin(), flag.end(), '_', '-');
  return flag;
}

CLI::App* AddDatasetCommands(CLI::App& app, int* exit_code) {
  CLI::App* last = nullptr;
  for (const Reader* reader : Readers()) {
    last = AddDatasetCommand(app, *reader, exit_code);
  }
  return last;
}

}  // namespace panconvert::tools
