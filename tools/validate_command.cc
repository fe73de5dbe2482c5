// panconvert validate / show: validation of shards by warping and one sample
// panel (evaluate/validation.h, docs/validation.md).

#include "evaluate/panel.h"
#include "evaluate/validation.h"
#include "formats/binary_io.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "tools/commands.h"
#include "tools/progress.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <cstdio>
#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace panconvert::tools {

CLI::App* AddValidateCommand(CLI::App& app, int* exit_code) {
  CLI::App* cmd = app.add_subcommand(
      "validate",
      "Check ground truth by warping: per dataset, does the stored flow "
      "explain the images better than zero flow and the plausible wrong "
      "conventions? (exit 4 when a dataset fails)");
  AddExamples(
      cmd,
      "Examples:\n  panconvert validate /tmp/sintel-shards --sample 100\n"
      "  panconvert validate /tmp/sintel-shards --report /tmp/report");
  auto path = std::make_shared<std::string>();
  auto report_dir = std::make_shared<std::string>();
  auto json = std::make_shared<bool>(false);
  auto options = std::make_shared<ValidationOptions>();
  auto progress_mode = std::make_shared<std::string>("auto");
  cmd->add_option("SHARDS",
                  *path,
                  "Shard folder (with index.json), corpus folder (every "
                  "dataset; one line each) or one shard file")
      ->required();
  cmd->add_option("--report",
                  *report_dir,
                  "Write DIR/index.html and PNG panels of the worst samples");
  cmd->add_flag("--json", *json, "Print one JSON document");
  cmd->add_option("--sample",
                  options->samples_per_dataset,
                  "Check N random samples per dataset (0 = all)")
      ->check(NonNegative());
  cmd->add_option("--seed", options->seed, "Seed of the --sample choice")
      ->check(NonNegative());
  cmd->add_option("--threads", options->threads, "Worker threads (0 = all)")
      ->check(NonNegative());
  AddProgressOption(cmd, progress_mode.get());
  cmd->callback([=] {
    const CommandProgress progress(
        *progress_mode, "validate", "sample", "validated");
    ValidationOptions run = *options;
    run.progress = progress.Callback();
    const ValidationReport report =
        progress.Run([&] { return ValidateShards(*path, run); });
    if (!report_dir->empty()) {
      WriteValidationReport(report, ShardSamples(*path), *report_dir);
    }
    if (*json) {
      std::cout << report.ToJson().dump(2) << "\n";
    } else {
      std::cout << (report.target_kind == ShardTargetKind::kCorpus
                        ? report.Summary()
                        : report.Text());
      if (!report_dir->empty())
        std::cout << "report: " << *report_dir << "/index.html\n";
    }
    *exit_code = report.any_failed() ? kExitCheckFailed : kExitOk;
  });
  return cmd;
}

namespace {

// The ground truth of a predicted sample: the same key in the GT shards, on
// the prediction's grid.
FlowField GroundTruthOf(const std::string& gt_path,
                        const std::string& key,
                        const Sample& predicted) {
  if (PredictingMatcher(predicted.meta).empty()) {
    throw std::invalid_argument(
        "--gt compares a prediction (panconvert infer --out) with its ground "
        "truth, but " +
        key + "'s flow is not a prediction (no \"prediction\" in " + key +
        ".json)");
  }
  Sample truth = ShardSamples(gt_path).GetSample(key);
  const cv::Size pred = predicted.flow.flow.size();
  const cv::Size gt = truth.flow.flow.size();
  if (pred != gt) {
    throw FileError(gt_path,
                    key + ": GT flow is " + std::to_string(gt.width) + "x" +
                        std::to_string(gt.height) + ", the prediction " +
                        std::to_string(pred.width) + "x" +
                        std::to_string(pred.height));
  }
  return std::move(truth.flow);
}

std::string JoinTiles(const std::vector<std::string>& tiles) {
  std::string text;
  for (const std::string& tile : tiles)
    text += (text.empty() ? "" : " | ") + tile;
  return text;
}

}  // namespace

CLI::App* AddShowCommand(CLI::App& app, int* exit_code) {
  CLI::App* cmd = app.add_subcommand(
      "show",
      "Write one sample's panel: img0, img1, flow colour, img1 warped into "
      "img0, census error, valid mask, with a legend; for predictions "
      "(infer --out) with --gt DIR, also the end-point error against the "
      "ground truth");
  AddExamples(cmd,
              "Examples:\n  panconvert show /tmp/sintel-shards KEY --out "
              "panel.png\n  panconvert show /tmp/pred KEY --gt "
              "/tmp/sintel-shards --out panel.png");
  auto path = std::make_shared<std::string>();
  auto key = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  auto gt = std::make_shared<std::string>();
  cmd->add_option("SHARDS",
                  *path,
                  "Shard folder (with index.json), corpus folder or one "
                  "shard file")
      ->required();
  cmd->add_option("KEY",
                  *key,
                  "Sample key (`panconvert inspect SHARDS --keys` lists them; "
                  "an unknown key exits 2 naming the nearest)")
      ->required();
  cmd->add_option("--out", *out, "Output PNG")->required();
  cmd->add_option("--gt",
                  *gt,
                  "Ground-truth shards of a prediction folder: adds an "
                  "end-point-error tile (px colour bar, mean EPE)");
  cmd->callback([=] {
    const ShardSamples samples(*path);
    const Sample sample = samples.GetSample(*key);
    const DecodedPair images = DecodeSampleImages(sample);
    const ConventionCheck check =
        CheckConventions(images.image0, images.image1, sample.flow);
    std::string dataset = "unknown";
    if (sample.meta.contains("dataset") && sample.meta["dataset"].is_string())
      dataset = sample.meta["dataset"].get<std::string>();
    const std::string matcher = PredictingMatcher(sample.meta);
    PanelOptions options;
    options.predicted_flow = !matcher.empty();
    if (!gt->empty()) options.ground_truth = GroundTruthOf(*gt, *key, sample);
    std::string title = *key + "  (" + dataset + ")";
    if (!matcher.empty()) title += "  predicted by " + matcher;
    const cv::Mat panel = MakeSamplePanel(
        images.image0, images.image1, sample.flow, check, title, options);
    WriteFileBytes(*out, EncodePng(panel));
    std::cout << *key << ": " << VerdictName(check.verdict) << " - "
              << check.reason << "\n";
    std::cout << "tiles: " << JoinTiles(SamplePanelTiles(options)) << "\n";
    if (options.ground_truth) {
      const EndPointError epe =
          ComputeEndPointError(sample.flow, *options.ground_truth);
      char line[160];
      std::snprintf(line,
                    sizeof(line),
                    "end-point error vs GT: mean %.4f px over %lld of %lld "
                    "GT-valid pixels (colour bar 0 - %g px)",
                    epe.mean,
                    static_cast<long long>(epe.pixels),
                    static_cast<long long>(epe.gt_pixels),
                    epe.scale_px);
      std::cout << line << "\n";
    }
    std::cout << "wrote " << *out << "\n";
    *exit_code = kExitOk;
  });
  return cmd;
}

}  // namespace panconvert::tools
