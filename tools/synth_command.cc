// panconvert synth <dataset> --out DIR: a small dataset in the exact native
// layout, rendered by the ray caster (synth/synth_scene.h), so readers
// can be tried and tested without the real data.

#include "pipeline/output_folder.h"
#include "readers/reader.h"
#include "readers/registry.h"
#include "tools/commands.h"
#include "tools/interrupt.h"
#include "tools/progress.h"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <iostream>
#include <memory>
#include <string>

namespace panconvert::tools {
namespace {

struct SynthCommandOptions {
  std::string dataset;
  std::string out;
  uint64_t seed = 0;
  int sequences = 1;
  int frames = 3;
  bool force = false;
  bool tfds = false;
  bool archive = false;
  bool json = false;
  std::string progress = "auto";
};

uint64_t CountFiles(const std::filesystem::path& dir, uint64_t* bytes) {
  uint64_t files = 0;
  *bytes = 0;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(dir)) {
    if (!entry.is_regular_file()) continue;
    ++files;
    *bytes += entry.file_size();
  }
  return files;
}

// The datasets that have a generator, for the command's help text.
std::string SynthDatasetNames() {
  std::string names;
  for (const Reader* reader : Readers()) {
    if (reader->spec().synth == nullptr) continue;
    names += (names.empty() ? "" : ", ") + std::string(reader->name());
  }
  return names;
}

void AddSynthOptions(CLI::App* cmd, SynthCommandOptions* o) {
  cmd->add_option("DATASET", o->dataset, "Registry name (panconvert list)")
      ->required();
  cmd->add_option("--out", o->out, "Folder to write (the dataset root)")
      ->required();
  cmd->add_option("--seed", o->seed, "Seed of the camera trajectories")
      ->check(NonNegative());
  cmd->add_option(
         "--sequences", o->sequences, "Sequences / scenes to write (>= 1)")
      ->check(Positive());
  cmd->add_option("--frames", o->frames, "Frames per sequence (>= 2)")
      ->check(Positive());
  cmd->add_flag("--force",
                o->force,
                "Write into a folder that is not empty and holds no synthetic "
                "tree of DATASET (files synth did not write are never "
                "replaced)");
  cmd->add_flag("--tfds",
                o->tfds,
                "Write the dataset's published TensorFlow Datasets form "
                "instead of its raw layout (kubric: MOVi's TFRecord shards)");
  cmd->add_flag("--archive",
                o->archive,
                "Pack the tree as the dataset's official archives (names and "
                "inner paths as shipped; docs/archives.md)");
  cmd->add_flag("--json", o->json, "Print one JSON document");
  AddProgressOption(cmd, &o->progress);
}

// What was written and how to convert it, as one JSON document or a line.
void PrintSynthResult(const Reader& reader,
                      const std::filesystem::path& root,
                      bool json) {
  uint64_t bytes = 0;
  const uint64_t files = CountFiles(root, &bytes);
  if (json) {
    std::cout << nlohmann::json{{"dataset", reader.name()},
                                {"root", root.string()},
                                {"files", files},
                                {"bytes", bytes}}
                     .dump(2)
              << "\n";
  } else {
    std::cout << "wrote a synthetic " << reader.spec().display_name << " ("
              << files << " files, " << bytes << " bytes) to " << root.string()
              << "; convert it with: panconvert " << reader.name() << " --root "
              << root.string() << " --out SHARDS\n";
  }
}

void RunSynth(const SynthCommandOptions& o) {
  const Reader& reader = GetReader(o.dataset);
  if (o.sequences < 1 || o.frames < 2) {
    throw std::invalid_argument("--sequences must be >= 1, --frames >= 2");
  }
  if (o.tfds && reader.name() != "kubric") {
    throw std::invalid_argument("--tfds applies to kubric only");
  }
  SynthOptions options;
  options.tfds = o.tfds;
  options.out = o.out;
  options.seed = o.seed;
  options.sequences = o.sequences;
  options.frames = o.frames;
  options.archive = o.archive;
  SynthMarker marker;
  marker.dataset = std::string(reader.name());
  marker.options = {
      {"seed", o.seed}, {"sequences", o.sequences}, {"frames", o.frames}};
  if (o.tfds) marker.options["tfds"] = true;
  if (o.archive) marker.options["archive"] = true;
  const CommandProgress progress(
      o.progress, "synth " + o.dataset, "frame", "written");
  // The generator writes into a staging folder inside --out that
  // PublishSynthTree removes however it ends: an interrupted synth leaves
  // nothing behind.
  bool published = false;
  try {
    published = PublishSynthTree(
        options.out,
        marker,
        o.force,
        [&](const std::filesystem::path& staging) {
          SynthOptions staged = options;
          staged.out = staging;
          staged.progress = progress.Callback();
          reader.Synth(staged);
        },
        [] { return InterruptRequested(); });
  } catch (const ProgressCancelled&) {
    published = false;
  }
  if (!published) {
    throw Interrupted(progress.HowFar() + "; nothing written to " +
                      options.out.string() + "; run the same command again");
  }
  PrintSynthResult(reader, options.out, o.json);
}

}  // namespace

CLI::App* AddSynthCommand(CLI::App& app, int* exit_code) {
  CLI::App* cmd = app.add_subcommand(
      "synth",
      "Write a small dataset in a dataset's exact native layout and "
      "encodings, rendered by the ray caster (exact ground truth); then "
      "`panconvert <dataset> --root DIR` reads it. Datasets: " +
          SynthDatasetNames());
  AddExamples(
      cmd,
      "Examples:\n  panconvert synth sintel --out /tmp/sintel\n  panconvert "
      "synth tartanair --out /tmp/tartanair --sequences 2 --frames 5");
  // Shared with the callback, which runs after AddSynthCommand returns.
  auto o = std::make_shared<SynthCommandOptions>();
  AddSynthOptions(cmd, o.get());
  cmd->callback([o, exit_code] {
    RunSynth(*o);
    *exit_code = kExitOk;
  });
  return cmd;
}

}  // namespace panconvert::tools
