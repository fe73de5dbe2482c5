// panconvert list: the dataset registry with tasks and reader status.

#include "tools/commands.h"

#include <nlohmann/json.hpp>

#include "readers/reader.h"
#include "readers/registry.h"
#include <iomanip>
#include <iostream>
#include <memory>
#include <string>

namespace panconvert::tools {
namespace {

std::string TaskList(const DatasetInfo& info) {
  std::string tasks;
  for (TaskKind kind : info.tasks) {
    if (!tasks.empty()) tasks += ",";
    tasks += TaskKindName(kind);
  }
  return tasks;
}

std::string Joined(const std::vector<std::string_view>& values) {
  std::string text;
  for (std::string_view v : values) {
    if (!text.empty()) text += ", ";
    text += v;
  }
  return text;
}

// Tasks the reader emits today (all the dataset's when it does not say).
std::vector<TaskKind> ReaderTasks(const DatasetInfo& info) {
  if (info.reader == nullptr || info.reader->tasks.empty()) return info.tasks;
  return info.reader->tasks;
}

// "splits: Easy, Hard; cameras: left, right; synth; docs/datasets/x.md".
std::string ReaderText(const DatasetInfo& info) {
  if (info.reader == nullptr) return "";
  const DatasetReader& reader = *info.reader;
  std::string text;
  auto add = [&text](const std::string& part) {
    if (part.empty()) return;
    if (!text.empty()) text += "; ";
    text += part;
  };
  std::string emits;
  for (TaskKind kind : ReaderTasks(info)) {
    emits += (emits.empty() ? "" : ",") + std::string(TaskKindName(kind));
  }
  add("emits " + emits);
  if (!reader.splits.empty()) add("splits: " + Joined(reader.splits));
  if (!reader.passes.empty()) add("passes: " + Joined(reader.passes));
  if (!reader.cameras.empty()) add("cameras: " + Joined(reader.cameras));
  if (reader.synth != nullptr) add("synth");
  add(std::string(reader.docs));
  return text;
}

std::string StatusText(const DatasetInfo& info) {
  return info.status == ReaderStatus::kAvailable
             ? "available"
             : "planned (" + std::string(info.planned_in) + ")";
}

}  // namespace

CLI::App* AddListCommand(CLI::App& app, int* exit_code) {
  CLI::App* cmd = app.add_subcommand(
      "list", "List every registered dataset with its tasks and reader status");
  AddExamples(cmd, "Examples:\n  panconvert list\n  panconvert list --json");
  auto json = std::make_shared<bool>(false);
  cmd->add_flag("--json", *json, "Print one JSON document");
  cmd->callback([json, exit_code] {
    if (*json) {
      nlohmann::json doc = nlohmann::json::array();
      for (const DatasetInfo& info : Datasets()) {
        nlohmann::json tasks = nlohmann::json::array();
        for (TaskKind kind : info.tasks) tasks.push_back(TaskKindName(kind));
        doc.push_back(
            {{"name", info.name},
             {"display_name", info.display_name},
             {"role",
              info.role == DatasetRole::kTraining ? "training" : "evaluation"},
             {"tasks", tasks},
             {"description", info.description},
             {"status",
              info.status == ReaderStatus::kAvailable ? "available"
                                                      : "planned"}});
        nlohmann::json& entry = doc.back();
        if (info.reader != nullptr) {
          nlohmann::json emits = nlohmann::json::array();
          for (TaskKind kind : ReaderTasks(info)) {
            emits.push_back(TaskKindName(kind));
          }
          auto strings = [](const std::vector<std::string_view>& values) {
            return nlohmann::json(
                std::vector<std::string>(values.begin(), values.end()));
          };
          entry["reader"] = {{"emits", emits},
                             {"splits", strings(info.reader->splits)},
                             {"passes", strings(info.reader->passes)},
                             {"cameras", strings(info.reader->cameras)},
                             {"synth", info.reader->synth != nullptr},
                             {"docs", info.reader->docs}};
        } else {
          entry["planned_in"] = info.planned_in;
        }
      }
      std::cout << doc.dump(2) << "\n";
    } else {
      for (DatasetRole role :
           {DatasetRole::kTraining, DatasetRole::kEvaluation}) {
        std::cout << (role == DatasetRole::kTraining
                          ? "Training datasets:\n"
                          : "\nEvaluation datasets:\n");
        for (const DatasetInfo& info : Datasets()) {
          if (info.role != role) continue;
          std::cout << "  " << std::left << std::setw(16) << info.name
                    << std::setw(20) << TaskList(info) << StatusText(info)
                    << "\n"
                    << "      " << info.description << "\n";
          if (info.reader != nullptr) {
            std::cout << "      " << ReaderText(info) << "\n";
          }
        }
      }
    }
    *exit_code = kExitOk;
  });
  return cmd;
}

}  // namespace panconvert::tools
