#pragma once

// Test-only helpers for the tests of the output folder and what the pipeline
// keeps in it: writing a file as a test's fixture and the message a call
// throws.

#include <filesystem>
#include <fstream>
#include <string>

namespace panconvert::testing {

// Writes `text` to `path`, creating its folder (a plain write: the fixture
// is not what the test checks).
inline void WriteText(const std::filesystem::path& path,
                      const std::string& text) {
  std::filesystem::create_directories(path.parent_path());
  std::ofstream(path, std::ios::binary) << text;
}

// What `f` throws, or "(nothing thrown)".
template <typename F>
std::string MessageOf(F&& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "(nothing thrown)";
}

}  // namespace panconvert::testing
