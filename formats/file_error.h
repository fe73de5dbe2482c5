#pragma once

// The errors every reader and writer throws at the I/O boundary: they name
// the file and say what is wrong with it (FileError) or what failed while
// reading or writing it (IoError).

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

// An I/O or environment failure (cannot create, write, fsync or rename a
// file): retrying may help. The CLI maps it to exit code 3. Unlike FileError
// it does not mean the data is bad.
class IoError : public std::runtime_error {
 public:
  IoError(const std::filesystem::path& path, const std::string& reason);
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

}  // namespace panconvert
