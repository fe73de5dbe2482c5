#include "pipeline/task.h"

#include <stdexcept>
#include <string>

namespace panconvert {

std::string_view TaskKindName(TaskKind kind) {
  switch (kind) {
    case TaskKind::kFlow:
      return "flow";
    case TaskKind::kStereo:
      return "stereo";
    case TaskKind::kPosed:
      return "posed";
  }
  throw std::invalid_argument("unknown TaskKind " +
                              std::to_string(static_cast<int>(kind)));
}

std::set<TaskKind> ParseTaskList(std::string_view text) {
  std::set<TaskKind> tasks;
  size_t begin = 0;
  while (begin <= text.size()) {
    size_t end = text.find(',', begin);
    if (end == std::string_view::npos) end = text.size();
    const std::string_view name = text.substr(begin, end - begin);
    if (name == "flow") {
      tasks.insert(TaskKind::kFlow);
    } else if (name == "stereo") {
      tasks.insert(TaskKind::kStereo);
    } else if (name == "posed") {
      tasks.insert(TaskKind::kPosed);
    } else {
      throw std::invalid_argument("unknown task '" + std::string(name) +
                                  "' in --tasks (accepted: flow, stereo, "
                                  "posed)");
    }
    begin = end + 1;
  }
  return tasks;
}

}  // namespace panconvert
