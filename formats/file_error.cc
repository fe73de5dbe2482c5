#include "formats/file_error.h"

namespace panconvert {

FileError::FileError(const std::filesystem::path& path,
                     const std::string& reason)
    : std::runtime_error(path.string() + ": " + reason),
      path_(path),
      reason_(reason) {}

IoError::IoError(const std::filesystem::path& path, const std::string& reason)
    : std::runtime_error(path.string() + ": " + reason), path_(path) {}

}  // namespace panconvert
