// panconvert validate / show: validation of shards by warping and one sample
// panel (converters/validation.h, docs/validation.md).

#include "converters/panel.h"
#include "converters/validation.h"
#include "formats/binary_io.h"
#include "formats/image.h"
#include "tools/commands.h"
#include "tools/progress.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <iostream>
#include <memory>
#include <string>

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
  cmd->add_option(
         "SHARDS", *path, "Shard folder (with index.json) or one shard file")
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
      std::cout << report.Text();
      if (!report_dir->empty())
        std::cout << "report: " << *report_dir << "/index.html\n";
    }
    *exit_code = report.any_failed() ? kExitCheckFailed : kExitOk;
  });
  return cmd;
}

CLI::App* AddShowCommand(CLI::App& app, int* exit_code) {
  CLI::App* cmd = app.add_subcommand(
      "show",
      "Write one sample's panel: img0, img1, flow colour, img1 warped into "
      "img0, census error, valid mask, with a legend");
  AddExamples(
      cmd,
      "Example:\n  panconvert show /tmp/sintel-shards KEY --out panel.png");
  auto path = std::make_shared<std::string>();
  auto key = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  cmd->add_option(
         "SHARDS", *path, "Shard folder (with index.json) or one shard file")
      ->required();
  cmd->add_option("KEY", *key, "Sample key")->required();
  cmd->add_option("--out", *out, "Output PNG")->required();
  cmd->callback([=] {
    const ShardSamples samples(*path);
    const Sample sample = samples.GetSample(*key);
    const DecodedPair images = DecodeSampleImages(sample);
    const ConventionCheck check =
        CheckConventions(images.image0, images.image1, sample.flow);
    std::string dataset = "unknown";
    if (sample.meta.contains("dataset") && sample.meta["dataset"].is_string())
      dataset = sample.meta["dataset"].get<std::string>();
    const cv::Mat panel = MakeSamplePanel(images.image0,
                                          images.image1,
                                          sample.flow,
                                          check,
                                          *key + "  (" + dataset + ")");
    WriteFileBytes(*out, EncodePng(panel));
    std::cout << *key << ": " << VerdictName(check.verdict) << " - "
              << check.reason << "\nwrote " << *out << "\n";
    *exit_code = kExitOk;
  });
  return cmd;
}

}  // namespace panconvert::tools
