// panconvert list: the dataset registry with tasks and reader status.

#include "converters/dataset_registry.h"
#include "tools/commands.h"

#include <nlohmann/json.hpp>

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

std::string StatusText(const DatasetInfo& info) {
  return info.status == ReaderStatus::kAvailable
             ? "available"
             : "planned (" + std::string(info.planned_in) + ")";
}

}  // namespace

CLI::App* AddListCommand(CLI::App& app, int* exit_code) {
  CLI::App* cmd = app.add_subcommand(
      "list", "List every registered dataset with its tasks and reader status");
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
        }
      }
    }
    *exit_code = kExitOk;
  });
  return cmd;
}

}  // namespace panconvert::tools
