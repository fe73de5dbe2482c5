// panconvert info FILE: what any supported file holds.

#include "formats/format_registry.h"
#include "formats/info.h"
#include "tools/commands.h"

#include <nlohmann/json.hpp>

#include <iostream>
#include <memory>
#include <string>

namespace panconvert::tools {

CLI::App* AddInfoCommand(CLI::App& app, int* exit_code) {
  const std::string formats = FormatNames();
  CLI::App* cmd = app.add_subcommand(
      "info",
      "Print what a file holds: format, dimensions, channels, dtype, value "
      "range, invalid/NaN/Inf counts, parsed cameras (docs/formats.md)");
  AddExamples(cmd,
              "Examples:\n  panconvert info frame_0001.flo\n  panconvert info "
              "depth.pfm --json");
  auto file = std::make_shared<std::string>();
  auto format = std::make_shared<std::string>();
  auto json = std::make_shared<bool>(false);
  cmd->add_option("FILE", *file, "The file to describe")->required();
  cmd->add_option("--format",
                  *format,
                  "Read as this format instead of detecting it: " + formats);
  cmd->add_flag("--json", *json, "Print one JSON document");
  cmd->callback([=] {
    const nlohmann::json info = InfoFile(*file, *format);
    if (*json) {
      std::cout << info.dump(2) << "\n";
    } else {
      std::cout << InfoText(info);
    }
    *exit_code = kExitOk;
  });
  return cmd;
}

}  // namespace panconvert::tools
