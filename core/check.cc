#include "core/check.h"

#include <filesystem>

namespace panconvert::internal {

void ThrowCheckFailure(const char* file, int line, const std::string& message) {
  throw std::invalid_argument("[" +
                              std::filesystem::path(file).filename().string() +
                              ":" + std::to_string(line) + "] " + message);
}

}  // namespace panconvert::internal
