// panconvert list: the dataset registry with tasks and reader status.

#include "readers/registry.h"
#include "tools/commands.h"

#include <nlohmann/json.hpp>

#include <iomanip>
#include <iostream>
#include <memory>
#include <string>

namespace panconvert::tools {
namespace {

std::string Joined(const std::vector<std::string_view>& values,
                   std::string_view separator = ", ") {
  std::string text;
  for (std::string_view v : values) {
    if (!text.empty()) text += separator;
    text += v;
  }
  return text;
}

std::vector<std::string_view> TaskNames(const ReaderSpec& spec) {
  std::vector<std::string_view> names;
  for (TaskKind kind : spec.tasks) names.push_back(TaskKindName(kind));
  return names;
}

// "emits flow; splits: Easy, Hard; cameras: left, right; synth;
// docs/datasets/x.md".
std::string ReaderText(const ReaderSpec& spec) {
  std::string text;
  auto add = [&text](const std::string& part) {
    if (part.empty()) return;
    if (!text.empty()) text += "; ";
    text += part;
  };
  add("emits " + Joined(TaskNames(spec), ","));
  if (!spec.splits.empty()) add("splits: " + Joined(spec.splits));
  if (!spec.passes.empty()) add("passes: " + Joined(spec.passes));
  if (!spec.cameras.empty()) add("cameras: " + Joined(spec.cameras));
  if (!spec.options.empty()) {
    std::vector<std::string_view> names;
    for (const ReaderOptionSpec& option : spec.options) {
      names.push_back(option.name);
    }
    add("options: " + Joined(names));
  }
  if (spec.synth != nullptr) add("synth");
  add(std::string(spec.docs));
  return text;
}

nlohmann::json SpecJson(const ReaderSpec& spec) {
  auto strings = [](const std::vector<std::string_view>& values) {
    return nlohmann::json(
        std::vector<std::string>(values.begin(), values.end()));
  };
  nlohmann::json options = nlohmann::json::array();
  for (const ReaderOptionSpec& option : spec.options) {
    options.push_back({{"name", option.name}, {"help", option.help}});
  }
  const nlohmann::json tasks = strings(TaskNames(spec));
  return {{"name", spec.name},
          {"display_name", spec.display_name},
          {"role", DatasetRoleName(spec.role)},
          {"tasks", tasks},
          {"description", spec.layout},
          {"reader",
           {{"emits", tasks},
            {"splits", strings(spec.splits)},
            {"passes", strings(spec.passes)},
            {"cameras", strings(spec.cameras)},
            {"options", options},
            {"synth", spec.synth != nullptr},
            {"docs", spec.docs}}}};
}

void PrintList() {
  for (DatasetRole role : {DatasetRole::kTraining, DatasetRole::kEvaluation}) {
    std::cout << (role == DatasetRole::kTraining ? "Training datasets:\n"
                                                 : "\nEvaluation datasets:\n");
    for (const Reader* reader : Readers()) {
      const ReaderSpec& spec = reader->spec();
      if (spec.role != role) continue;
      std::cout << "  " << std::left << std::setw(16) << spec.name
                << Joined(TaskNames(spec), ",") << "\n"
                << "      " << spec.layout << "\n"
                << "      " << ReaderText(spec) << "\n";
    }
  }
}

}  // namespace

CLI::App* AddListCommand(CLI::App& app, int* exit_code) {
  CLI::App* cmd = app.add_subcommand(
      "list",
      "List every registered dataset with its tasks, choices and options");
  AddExamples(cmd, "Examples:\n  panconvert list\n  panconvert list --json");
  auto json = std::make_shared<bool>(false);
  cmd->add_flag("--json", *json, "Print one JSON document");
  cmd->callback([json, exit_code] {
    if (*json) {
      nlohmann::json doc = nlohmann::json::array();
      for (const Reader* reader : Readers()) {
        doc.push_back(SpecJson(reader->spec()));
      }
      std::cout << doc.dump(2) << "\n";
    } else {
      PrintList();
    }
    *exit_code = kExitOk;
  });
  return cmd;
}

}  // namespace panconvert::tools
