#pragma once

// Files published whole or not at all: written under a temporary name in
// the same folder, then fsync + rename + folder fsync, so that a file with
// its final name is always complete (docs/shards.md, "Publication,
// interruption and resume"). Shards, records and markers are published
// through here.

#include "formats/binary_io.h"
#include "formats/file_error.h"

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <string_view>

namespace panconvert {

// Writes a file under a temporary name in the same folder and publishes it
// with fsync + rename + folder fsync. Destroying an unpublished writer
// removes the temporary file. Throws IoError naming the path.
//
// A large file is made durable while it is written: past kDurableStep bytes
// a helper thread fdatasyncs what has been written so far, again after each
// further step, so Publish's fsync waits for the last step only. The flush
// of the whole file at the end was a third of a conversion's wall time on a
// virtual disk (0.28 s for a 452 MB shard, whatever the write rate, with
// writeback started every 8 MB: it is the device's cache flush, not the data
// transfer, that the fsync waits for).
//
// What is durable is then dropped from the page cache (POSIX_FADV_DONTNEED
// after each step, and for the whole of a large file at Publish): shards are
// written once, and a page cache filling with them made every later write
// take fresh pages, whose first use is expensive on a virtual machine (the
// measurement is in docs/benchmarks.md).
class AtomicFileWriter {
 public:
  explicit AtomicFileWriter(const std::filesystem::path& final_path);
  ~AtomicFileWriter();
  AtomicFileWriter(const AtomicFileWriter&) = delete;
  AtomicFileWriter& operator=(const AtomicFileWriter&) = delete;

  void Write(ByteSpan bytes);
  // fsync, close, rename to the final name, fsync the folder.
  void Publish();

  const std::filesystem::path& temp_path() const { return temp_path_; }
  const std::filesystem::path& final_path() const { return final_path_; }
  uint64_t bytes_written() const { return bytes_written_; }
  // Bytes the helper thread has fdatasynced so far (0 for a small file).
  uint64_t bytes_synced_early() const;

 private:
  struct DurableSync;  // the helper thread and what it has synced
  // Stops the helper thread; its first fdatasync error, if any, as text.
  std::string StopDurableSync();

  std::filesystem::path final_path_;
  std::filesystem::path temp_path_;
  static constexpr uint64_t kWritebackChunk = uint64_t{8} << 20;
  static constexpr uint64_t kDurableStep = uint64_t{32} << 20;
  int fd_ = -1;
  uint64_t bytes_written_ = 0;
  uint64_t writeback_started_ = 0;        // bytes handed to sync_file_range
  uint64_t durable_announced_ = 0;        // bytes last told to the helper
  std::unique_ptr<DurableSync> durable_;  // started past the first step
  bool published_ = false;
};

// Temporary name used by AtomicFileWriter: ".<name>.tmp-<pid>" beside it.
std::filesystem::path TempPathFor(const std::filesystem::path& final_path);
// True for names AtomicFileWriter's temporary files have (stale ones may be
// left by a killed process and can be removed).
bool IsTempFileName(std::string_view file_name);

// Publishes `bytes` at `path` atomically (AtomicFileWriter).
void WriteFileAtomically(const std::filesystem::path& path, ByteSpan bytes);
// Opens a file that a library writes by name (HDF5) and fsyncs it. Throws
// IoError.
void FsyncFile(const std::filesystem::path& path);
// fsyncs a folder so that renames and removals in it are durable.
void FsyncDirectory(const std::filesystem::path& dir);
// Removes a file if present and fsyncs its folder; IoError on failure.
void RemoveFileDurably(const std::filesystem::path& path);

}  // namespace panconvert
