// panconvert demo: the embedded main job. Renders a synthetic scene, converts
// it with the core kernels, checks the result against ray-cast ground truth
// and prints a summary; --out writes pictures of the first posed pair.

#include "core/flow_color.h"
#include "formats/file_error.h"
#include "synth/synthetic_check.h"
#include "tools/commands.h"

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include <filesystem>
#include <iostream>
#include <memory>

namespace panconvert::tools {
namespace {

void WritePng(const std::filesystem::path& path, const cv::Mat& image) {
  if (!cv::imwrite(path.string(), image)) {
    throw FileError(path, "could not write PNG");
  }
}

}  // namespace

CLI::App* AddDemoCommand(CLI::App& app, int* exit_code) {
  CLI::App* cmd = app.add_subcommand(
      "demo",
      "Render a synthetic scene, convert it (depth+pose->flow, "
      "disparity->flow, "
      "flow->depth) and check it against ray-cast ground truth");
  AddExamples(cmd, "Example:\n  panconvert demo --out /tmp/demo");
  // Flag storage shared with the callback, alive as long as the app.
  auto options = std::make_shared<SyntheticCheckOptions>();
  auto out_dir = std::make_shared<std::string>();
  auto json = std::make_shared<bool>(false);
  cmd->add_flag("--json", *json, "Print one JSON document");
  cmd->add_option("--width", options->width, "Image width")
      ->check(CLI::Range(16, 4096));
  cmd->add_option("--height", options->height, "Image height")
      ->check(CLI::Range(16, 4096));
  cmd->add_option("--out", *out_dir, "Write img0/img1/flow-colour PNGs here");
  cmd->callback([=] {
    const SyntheticCheckSummary summary = RunSyntheticCheck(*options);
    if (!out_dir->empty()) {
      const std::filesystem::path dir(*out_dir);
      std::filesystem::create_directories(dir);
      WritePng(dir / "img0.png", summary.image0);
      WritePng(dir / "img1.png", summary.image1);
      WritePng(dir / "flow.png",
               FlowToColor(summary.flow.flow, summary.flow.valid));
    }
    if (*json) {
      nlohmann::json cases = nlohmann::json::array();
      for (const SyntheticCheckCase& c : summary.cases) {
        cases.push_back({{"name", c.name},
                         {"conversion", c.conversion},
                         {"pixels", c.pixels},
                         {"valid_both", c.valid_both},
                         {"unit", c.unit},
                         {"max_error", c.max_error},
                         {"max_error_exact", c.max_error_exact},
                         {"status_agreement", c.status_agreement},
                         {"passed", c.passed}});
      }
      std::cout << nlohmann::json{{"cases", cases},
                                  {"passed", summary.AllPassed()}}
                       .dump(2)
                << "\n";
    } else {
      std::cout << summary.BriefReport();
    }
    *exit_code = summary.AllPassed() ? kExitOk : kExitCheckFailed;
  });
  return cmd;
}

}  // namespace panconvert::tools
