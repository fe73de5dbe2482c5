#pragma once

// Throwing checks in the manner of COLMAP's THROW_CHECK: a failed check throws
// std::invalid_argument whose message starts with "[file:line]" and says what
// was expected. core/ uses them for bad arguments (zero sizes, singular K,
// ...); formats/ throws FileError (path + reason) at the I/O boundary instead.

#include <sstream>
#include <stdexcept>
#include <string>

namespace panconvert::internal {

[[noreturn]] void ThrowCheckFailure(const char* file,
                                    int line,
                                    const std::string& message);

}  // namespace panconvert::internal

#define PANCONVERT_CHECK_MSG(condition, message)                   \
  do {                                                             \
    if (!(condition)) {                                            \
      std::ostringstream panconvert_check_stream_;                 \
      panconvert_check_stream_ << "check failed: " #condition ": " \
                               << message; /* NOLINT */            \
      ::panconvert::internal::ThrowCheckFailure(                   \
          __FILE__, __LINE__, panconvert_check_stream_.str());     \
    }                                                              \
  } while (false)

#define PANCONVERT_CHECK(condition) PANCONVERT_CHECK_MSG(condition, "")
