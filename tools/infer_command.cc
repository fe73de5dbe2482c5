// panconvert infer: reference inference on shards with metrics per dataset
// and task, optionally writing the predictions as shards
// (evaluate/inference.h, docs/inference.md).

#include "core/sha256.h"
#include "evaluate/inference.h"
#include "evaluate/matcher.h"
#include "formats/binary_io.h"
#include "tools/commands.h"
#include "tools/progress.h"

#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>

namespace panconvert::tools {
namespace {

struct InferCommandOptions {
  std::string path;
  std::string matcher;
  std::string model;
  std::string out;
  bool json = false;
  InferenceOptions inference;
  std::string progress = "auto";
  DisMatcherOptions dis;
  SgbmMatcherOptions sgbm;
  OnnxMatcherOptions onnx;
  std::string model_tasks = "flow,stereo,posed";
  bool model_tasks_given = false;
};

void AddInputOptions(CLI::App* cmd, InferCommandOptions* o) {
  cmd->add_option(
         "SHARDS", o->path, "Shard folder (with index.json) or one shard file")
      ->required();
  cmd->add_option("--matcher", o->matcher, "dis, sgbm or onnx")
      ->required()
      ->check(CLI::IsMember({"dis", "sgbm", "onnx"}));
  cmd->add_option("--model", o->model, "ONNX model (with --matcher onnx)");
  cmd->add_option("--out",
                  o->out,
                  "Write the predictions as shards to DIR (img0, img1, "
                  "predicted flow, valid = where defined)");
  cmd->add_flag("--force",
                o->inference.replace_output,
                "Replace the output of another conversion that --out holds "
                "(files panconvert did not write are never replaced)");
  cmd->add_flag("--json", o->json, "Print one JSON document");
  cmd->add_option("--limit",
                  o->inference.limit,
                  "Take the first N samples of each dataset and task (0 = all)")
      ->check(NonNegative());
  cmd->add_option("--threads", o->inference.threads, "Worker threads (0 = all)")
      ->check(NonNegative());
}

void AddMatcherOptions(CLI::App* cmd, InferCommandOptions* o) {
  cmd->add_option("--dis-preset",
                  o->dis.preset,
                  "DIS preset: 0 ultrafast, 1 fast, 2 medium")
      ->check(CLI::Range(0, 2));
  cmd->add_option("--num-disparities",
                  o->sgbm.num_disparities,
                  "SGBM disparity range (multiple of 16)")
      ->check(Positive());
  cmd->add_option("--block-size", o->sgbm.block_size, "SGBM block size (odd)")
      ->check(Positive());
  cmd->add_option("--size-multiple",
                  o->onnx.size_multiple,
                  "ONNX: pad the images to a multiple of N")
      ->check(Positive());
  cmd->add_option("--tile", o->onnx.tile, "ONNX: tile size (0 = no tiling)")
      ->check(NonNegative());
  cmd->add_option("--tile-overlap", o->onnx.tile_overlap, "ONNX: tile overlap")
      ->check(NonNegative());
  cmd->add_option(
         "--scale", o->onnx.scale, "ONNX: resize the images by S first")
      ->check(Positive());
  cmd->add_option("--model-tasks",
                  o->model_tasks,
                  "ONNX: the tasks the model estimates (comma-separated); "
                  "samples of other tasks are not applicable");
}

void AddDepthOptions(CLI::App* cmd, InferCommandOptions* o) {
  cmd->add_option("--min-depth",
                  o->inference.depth.min_depth,
                  "Depth metrics: evaluate GT depths above this")
      ->check(NonNegative());
  cmd->add_option("--max-depth",
                  o->inference.depth.max_depth,
                  "Depth metrics: evaluate GT depths below this (default: no "
                  "limit)");
}

// The matchers --matcher names: *right_matcher is set for SGBM only (one
// matcher per reference side; stereo samples say which they are). Records
// the ONNX model's SHA-256 in o->inference.
std::unique_ptr<Matcher> MakeMatchers(InferCommandOptions* o,
                                      std::unique_ptr<Matcher>* right_matcher) {
  if (o->matcher != "onnx" && !o->model.empty())
    throw std::invalid_argument("--model is for --matcher onnx only");
  if (o->matcher != "onnx" && o->model_tasks_given)
    throw std::invalid_argument(
        "--model-tasks is for --matcher onnx only (what dis and sgbm "
        "estimate is fixed: docs/inference.md)");
  if (o->matcher == "dis") return MakeDisMatcher(o->dis);
  if (o->matcher == "sgbm") {
    SgbmMatcherOptions left = o->sgbm;
    left.reference = StereoSide::kLeftReference;
    SgbmMatcherOptions right = o->sgbm;
    right.reference = StereoSide::kRightReference;
    std::unique_ptr<Matcher> matcher = MakeSgbmMatcher(left);
    *right_matcher = MakeSgbmMatcher(right);
    return matcher;
  }
  if (o->model.empty())
    throw std::invalid_argument("--matcher onnx needs --model M.onnx");
  const Bytes bytes = ReadFileBytes(o->model);
  Sha256 hasher;
  hasher.Update(bytes.data(), bytes.size());
  o->inference.model_sha256 = Sha256DigestHex(hasher.Finish());
  o->onnx.tasks = ParseMatcherTasks(o->model_tasks);
  return MakeOnnxMatcher(bytes, o->onnx);
}

int RunInfer(InferCommandOptions* o) {
  std::unique_ptr<Matcher> right_matcher;
  const std::unique_ptr<Matcher> matcher = MakeMatchers(o, &right_matcher);
  InferenceOptions run = o->inference;
  run.right_reference_matcher = right_matcher.get();
  run.out_dir = o->out;
  const CommandProgress progress(o->progress, "infer", "sample", "evaluated");
  run.progress = progress.Callback();
  const InferenceReport report =
      progress.Run([&] { return EvaluateShards(o->path, *matcher, run); });
  if (o->json) {
    std::cout << report.ToJson().dump(2) << "\n";
  } else {
    std::cout << report.Text();
  }
  // Not one metric to report is an input problem, not a result.
  if (const std::string reason = report.NothingEvaluatedReason();
      !reason.empty()) {
    std::cerr << "error: nothing evaluated: " << reason << "\n";
    return kExitDataError;
  }
  return kExitOk;
}

}  // namespace

CLI::App* AddInferCommand(CLI::App& app, int* exit_code) {
  CLI::App* cmd = app.add_subcommand(
      "infer",
      "Run a reference matcher (DIS, SGBM or an ONNX network) on shards and "
      "report per dataset and task: flow EPE / Fl-all / 1px accuracy, "
      "disparity EPE / D1 / bad-1,2,3, depth AbsRel / SqRel / RMSE / RMSE "
      "log, pose AUC@5/10/20; --out writes the predictions as shards");
  AddExamples(
      cmd,
      "Examples:\n  panconvert infer /tmp/sintel-shards --matcher dis "
      "--limit 20\n  panconvert infer /tmp/kitti-shards --matcher sgbm --out "
      "/tmp/kitti-predictions");
  auto o = std::make_shared<InferCommandOptions>();
  AddInputOptions(cmd, o.get());
  AddMatcherOptions(cmd, o.get());
  AddDepthOptions(cmd, o.get());
  AddProgressOption(cmd, &o->progress);
  cmd->callback([o, cmd, exit_code] {
    o->model_tasks_given = cmd->count("--model-tasks") > 0;
    *exit_code = RunInfer(o.get());
  });
  return cmd;
}

}  // namespace panconvert::tools
