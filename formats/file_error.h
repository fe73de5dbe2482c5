#pragma once

// The error every reader and writer throws at the I/O boundary: it names the
// file and says what is wrong with it.

#include <filesystem>
#include <stdexcept>
#include <string>

namespace panconvert {

class FileError : public std::runtime_error {
 public:
  FileError(const std::filesystem::path& path, const std::string& reason);

  const std::filesystem::path& path() const { return path_; }
  const std::string& reason() const { return reason_; }

 private:
  std::filesystem::path path_;
  std::string reason_;
};

}  // namespace panconvert
