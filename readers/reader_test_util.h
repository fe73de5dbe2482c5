#pragma once

// Test helper of the reader tests: files read while planning become planned
// rejects (dataset_reader.h, PlanningReject) instead of errors of open().

#include "formats/file_error.h"

#include <gtest/gtest.h>

#include "pipeline/shard_pipeline.h"
#include <functional>
#include <memory>
#include <string>

namespace panconvert::testing {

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
