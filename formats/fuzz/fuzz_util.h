#pragma once

// Shared pieces of the libFuzzer harnesses: every parser must either return
// or throw FileError. Any other exception escapes and libFuzzer reports it as
// a crash (uncaught exception -> abort), as do ASan/UBSan findings.

#include "formats/binary_io.h"
#include "formats/file_error.h"

#include <cstddef>
#include <cstdint>
#include <string>

namespace panconvert::fuzz {

inline ByteSpan AsSpan(const uint8_t* data, size_t size) {
  return {data, size};
}

inline std::string AsString(const uint8_t* data, size_t size) {
  return std::string(reinterpret_cast<const char*>(data), size);
}

}  // namespace panconvert::fuzz

#define PANCONVERT_FUZZ_TRY(statement)       \
  try {                                      \
    statement;                               \
  } catch (const ::panconvert::FileError&) { \
  }
