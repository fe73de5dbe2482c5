#pragma once

// The registry of datasets: every dataset panconvert knows, in one visible
// list (dataset_registry.cc). `panconvert list` prints it; CLI subcommands and
// recipe entries are looked up here by name.

#include "pipeline/task.h"
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace panconvert {

struct DatasetReader;  // readers/reader.h

enum class DatasetRole {
  kTraining,    // part of the PanMatch training mixture
  kEvaluation,  // benchmark used by reference inference
};

// Whether a reader for the dataset exists in this build.
enum class ReaderStatus {
  kAvailable,
  kPlanned,  // listed so users see the full scope; the issue is named
};

struct DatasetInfo {
  std::string_view name;  // registry name: CLI subcommand and sample "dataset"
  std::string_view display_name;
  DatasetRole role = DatasetRole::kTraining;
  std::vector<TaskKind> tasks;
  std::string_view description;  // native layout in one line
  ReaderStatus status = ReaderStatus::kPlanned;
  std::string_view planned_in;  // e.g. "issue 6" while kPlanned
  // The reader and synthetic generator; set exactly when kAvailable.
  const DatasetReader* reader = nullptr;
};

// Every dataset, training sets first, in the order of the paper's table.
std::span<const DatasetInfo> Datasets();

// nullptr when `name` is not registered.
const DatasetInfo* FindDataset(std::string_view name);

// Like FindDataset but throws std::invalid_argument listing the known names.
const DatasetInfo& GetDataset(std::string_view name);

}  // namespace panconvert
