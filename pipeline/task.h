#pragma once

// The kinds of sample a dataset yields: the vocabulary that the pipeline's
// planned samples, the readers and the recipes share.

#include <set>
#include <string_view>

namespace panconvert {

enum class TaskKind {
  kFlow,    // shipped optical flow
  kStereo,  // rectified stereo (disparity, or depth + baseline)
  kPosed,   // depth + pose reprojection between views
};

// "flow", "stereo", "posed".
std::string_view TaskKindName(TaskKind kind);

// Parses "flow,stereo,posed" (any subset, comma separated); throws
// std::invalid_argument naming the unknown task.
std::set<TaskKind> ParseTaskList(std::string_view text);

}  // namespace panconvert
