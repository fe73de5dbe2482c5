#pragma once

// Test helpers of the reader tests: synthetic trees shared by the tests of
// one binary, and files read while planning that become planned rejects
// (dataset_reader.h, PlanningReject) instead of errors of open().

#include "formats/file_error.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <unistd.h>

namespace panconvert::testing {

// The synthetic tree called `name`, written by `synth(dir)` on first use and
// shared by every later test of the binary (rendering is the cost; tests
// that damage it work on a copy). The trees are removed when the binary
// ends.
inline const std::filesystem::path& CachedSynthTree(
    const std::string& name,
    const std::function<void(const std::filesystem::path& dir)>& synth) {
  struct Trees {
    std::map<std::string, std::filesystem::path> dirs;
    ~Trees() {
      for (const auto& [tree, dir] : dirs) std::filesystem::remove_all(dir);
    }
  };
  static Trees trees;
  auto it = trees.dirs.find(name);
  if (it != trees.dirs.end()) return it->second;
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() /
      ("panconvert_synth_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  synth(dir);
  return trees.dirs.emplace(name, dir).first->second;
}

// Expects `open()` to succeed and to give a planned reject whose conversion
// throws a FileError whose message holds `name` and `reason`.
inline void ExpectPlanningReject(
    const std::function<std::unique_ptr<SampleSource>()>& open,
    const std::string& name,
    const std::string& reason) {
  std::unique_ptr<SampleSource> source;
  try {
    source = open();
  } catch (const FileError& e) {
    ADD_FAILURE() << "open() threw instead of planning a reject: " << e.what();
    return;
  }
  std::string seen;
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    if (!source->Describe(i).planning_error) continue;
    try {
      source->Convert(i);
      ADD_FAILURE() << "planned reject " << i << " converted";
    } catch (const FileError& e) {
      const std::string what = e.what();
      if (what.find(name) != std::string::npos &&
          what.find(reason) != std::string::npos) {
        return;
      }
      seen += "\n  " + what;
    }
  }
  ADD_FAILURE() << "no planned reject naming '" << name << "' with '" << reason
                << "'; planned rejects:" << seen;
}

}  // namespace panconvert::testing
