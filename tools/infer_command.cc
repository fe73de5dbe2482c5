// panconvert infer: reference inference on shards with metrics per dataset
// and task, optionally writing the predictions as shards
// (evaluate/inference.h, docs/inference.md).

#include "core/sha256.h"
#include "formats/binary_io.h"
#include "tools/commands.h"
#include "tools/progress.h"

#include "evaluate/inference.h"
#include "evaluate/matcher.h"
#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>

namespace panconvert::tools {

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
  auto path = std::make_shared<std::string>();
  auto matcher_name = std::make_shared<std::string>();
  auto model = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  auto json = std::make_shared<bool>(false);
  auto options = std::make_shared<InferenceOptions>();
  auto progress_mode = std::make_shared<std::string>("auto");
  auto dis = std::make_shared<DisMatcherOptions>();
  auto sgbm = std::make_shared<SgbmMatcherOptions>();
  auto onnx = std::make_shared<OnnxMatcherOptions>();
  cmd->add_option(
         "SHARDS", *path, "Shard folder (with index.json) or one shard file")
      ->required();
  cmd->add_option("--matcher", *matcher_name, "dis, sgbm or onnx")
      ->required()
      ->check(CLI::IsMember({"dis", "sgbm", "onnx"}));
  cmd->add_option("--model", *model, "ONNX model (with --matcher onnx)");
  cmd->add_option("--out",
                  *out,
                  "Write the predictions as shards to DIR (img0, img1, "
                  "predicted flow, valid = where defined)");
  cmd->add_flag("--force",
                options->replace_output,
                "Replace the output of another conversion that --out holds "
                "(files panconvert did not write are never replaced)");
  cmd->add_flag("--json", *json, "Print one JSON document");
  cmd->add_option("--limit",
                  options->limit,
                  "Take the first N samples of each dataset and task (0 = all)")
      ->check(NonNegative());
  cmd->add_option("--threads", options->threads, "Worker threads (0 = all)")
      ->check(NonNegative());
  cmd->add_option("--dis-preset",
                  dis->preset,
                  "DIS preset: 0 ultrafast, 1 fast, 2 medium")
      ->check(CLI::Range(0, 2));
  cmd->add_option("--num-disparities",
                  sgbm->num_disparities,
                  "SGBM disparity range (multiple of 16)")
      ->check(Positive());
  cmd->add_option("--block-size", sgbm->block_size, "SGBM block size (odd)")
      ->check(Positive());
  cmd->add_option("--size-multiple",
                  onnx->size_multiple,
                  "ONNX: pad the images to a multiple of N")
      ->check(Positive());
  cmd->add_option("--tile", onnx->tile, "ONNX: tile size (0 = no tiling)")
      ->check(NonNegative());
  cmd->add_option("--tile-overlap", onnx->tile_overlap, "ONNX: tile overlap")
      ->check(NonNegative());
  cmd->add_option("--scale", onnx->scale, "ONNX: resize the images by S first")
      ->check(Positive());
  auto model_tasks = std::make_shared<std::string>("flow,stereo,posed");
  cmd->add_option("--model-tasks",
                  *model_tasks,
                  "ONNX: the tasks the model estimates (comma-separated); "
                  "samples of other tasks are not applicable");
  cmd->add_option("--min-depth",
                  options->depth.min_depth,
                  "Depth metrics: evaluate GT depths above this")
      ->check(NonNegative());
  cmd->add_option("--max-depth",
                  options->depth.max_depth,
                  "Depth metrics: evaluate GT depths below this (default: no "
                  "limit)");
  AddProgressOption(cmd, progress_mode.get());
  cmd->callback([=] {
    std::unique_ptr<Matcher> matcher;
    std::unique_ptr<Matcher> right_matcher;
    if (*matcher_name != "onnx" && !model->empty())
      throw std::invalid_argument("--model is for --matcher onnx only");
    if (*matcher_name != "onnx" && cmd->count("--model-tasks") > 0)
      throw std::invalid_argument(
          "--model-tasks is for --matcher onnx only (what dis and sgbm "
          "estimate is fixed: docs/inference.md)");
    if (*matcher_name == "dis") {
      matcher = MakeDisMatcher(*dis);
    } else if (*matcher_name == "sgbm") {
      // One matcher per reference side: stereo samples say which they are.
      SgbmMatcherOptions left = *sgbm;
      left.reference = StereoSide::kLeftReference;
      SgbmMatcherOptions right = *sgbm;
      right.reference = StereoSide::kRightReference;
      matcher = MakeSgbmMatcher(left);
      right_matcher = MakeSgbmMatcher(right);
    } else {
      if (model->empty())
        throw std::invalid_argument("--matcher onnx needs --model M.onnx");
      const Bytes bytes = ReadFileBytes(*model);
      Sha256 hasher;
      hasher.Update(bytes.data(), bytes.size());
      options->model_sha256 = Sha256DigestHex(hasher.Finish());
      onnx->tasks = ParseMatcherTasks(*model_tasks);
      matcher = MakeOnnxMatcher(bytes, *onnx);
    }
    InferenceOptions run = *options;
    run.right_reference_matcher = right_matcher.get();
    run.out_dir = *out;
    const CommandProgress progress(
        *progress_mode, "infer", "sample", "evaluated");
    run.progress = progress.Callback();
    const InferenceReport report =
        progress.Run([&] { return EvaluateShards(*path, *matcher, run); });
    if (*json) {
      std::cout << report.ToJson().dump(2) << "\n";
    } else {
      std::cout << report.Text();
    }
    // Not one metric to report is an input problem, not a result.
    if (const std::string reason = report.NothingEvaluatedReason();
        !reason.empty()) {
      std::cerr << "error: nothing evaluated: " << reason << "\n";
      *exit_code = kExitDataError;
      return;
    }
    *exit_code = kExitOk;
  });
  return cmd;
}

}  // namespace panconvert::tools
