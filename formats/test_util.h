#pragma once

// Test-only helpers for formats/ tests: the real-sample folder, per-test
// temporary directories and a FileError expectation.

#include "formats/binary_io.h"
#include "formats/file_error.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <string>
#include <string_view>
#include <unistd.h>

namespace panconvert::testing {

// ../shared/realdata beside the source tree (PANCONVERT_SOURCE_DIR is set by
// ctest); empty when the variable is unset.
inline std::filesystem::path RealDataDir() {
  const char* source = std::getenv("PANCONVERT_SOURCE_DIR");
  if (source == nullptr) return {};
  return std::filesystem::path(source) / ".." / "shared" / "realdata";
}

// A fresh directory named after the running test (one folder: the '/' of a
// parametrised test's name becomes '_').
inline std::filesystem::path TestDir() {
  const ::testing::TestInfo* info =
      ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = std::string(info->test_suite_name()) + "_" + info->name();
  std::replace(name.begin(), name.end(), '/', '_');
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() /
      ("panconvert_formats_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

// Runs `fn`; expects a FileError whose message contains `name` and `reason`.
inline void ExpectFileError(const std::function<void()>& fn,
                            const std::string& name,
                            const std::string& reason) {
  try {
    fn();
    ADD_FAILURE() << "no FileError thrown (expected '" << reason << "')";
  } catch (const FileError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(name), std::string::npos) << what;
    EXPECT_NE(what.find(reason), std::string::npos) << what;
  }
}

// Bytes from a hex string ("80 04" written "8004"), for inputs captured from
// Python.
inline Bytes FromHex(std::string_view hex) {
  Bytes out;
  for (size_t i = 0; i + 1 < hex.size(); i += 2) {
    out.push_back(static_cast<uint8_t>(
        std::stoi(std::string(hex.substr(i, 2)), nullptr, 16)));
  }
  return out;
}

}  // namespace panconvert::testing

// Declares `var` = realdata/<rel>, or skips the test when it is absent.
#define PANCONVERT_REAL_SAMPLE(var, rel)                                   \
  const std::filesystem::path var =                                        \
      ::panconvert::testing::RealDataDir() / (rel);                        \
  if (!std::filesystem::exists(var)) {                                     \
    GTEST_SKIP() << "real sample " << (rel)                                \
                 << " not found under ../shared/realdata (folder absent)"; \
  }
