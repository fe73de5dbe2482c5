#pragma once

// POSIX ustar archives as WebDataset shards use them (DESIGN.md §3), written
// and read with the standard library only, plus the file-level helpers the
// shard writers need (atomic publication, positional reads).
//
// Writer: every member is a regular file with a deterministic 512-byte
// header: name (<= 100 bytes, no prefix field), mode 0000644, uid/gid 0,
// size in octal, mtime 0, typeflag '0', magic "ustar\0", version "00",
// empty uname/gname, devmajor/devminor 0, checksum over the header with the
// checksum field taken as spaces. The data follows, zero-padded to a multiple
// of 512 bytes; the archive ends with two zero blocks. See docs/shards.md.
//
// Reader (IndexTar): strict. It refuses bad checksums, magics other than
// ustar (POSIX "ustar\0" "00" or GNU "ustar  \0"), every typeflag but regular
// files (so links, devices, GNU long names and pax headers too), empty or
// absolute names, ".." components, names ending in '/', duplicate names, sizes
// that run past the end of the file, a missing end marker and non-zero bytes
// after it. Errors are FileError naming the file and the member.

#include "formats/binary_io.h"

#include <array>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace panconvert {

inline constexpr size_t kTarBlockSize = 512;
// Longest member name the writer accepts (the ustar name field).
inline constexpr size_t kTarMaxNameLength = 100;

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

// The deterministic ustar header block of a regular-file member. Throws
// std::invalid_argument for empty names, names longer than 100 bytes, names
// with NUL, absolute names or ".." components, and sizes >= 8 GiB.
std::array<uint8_t, kTarBlockSize> MakeTarHeader(std::string_view name,
                                                 uint64_t size);

// Streams a tar archive into a sink (a file, a hasher, a buffer).
class TarWriter {
 public:
  using Sink = std::function<void(ByteSpan)>;

  explicit TarWriter(Sink sink) : sink_(std::move(sink)) {}

  // Appends one member: header, data, zero padding.
  void AddMember(std::string_view name, ByteSpan data);
  // The same for a member whose data is `pieces` one after the other.
  void AddMember(std::string_view name, std::span<const ByteSpan> pieces);
  // Appends the end marker (two zero blocks). No members may follow.
  void Finish();

  uint64_t bytes_written() const { return bytes_written_; }
  size_t num_members() const { return num_members_; }

 private:
  void Emit(ByteSpan bytes);

  Sink sink_;
  uint64_t bytes_written_ = 0;
  size_t num_members_ = 0;
  bool finished_ = false;
};

// Builds a whole archive in memory (tests, small shards).
Bytes MakeTar(const std::vector<std::pair<std::string, Bytes>>& members);

// One member found by IndexTar.
struct TarEntry {
  std::string name;
  uint64_t header_offset = 0;  // offset of the 512-byte header
  uint64_t data_offset = 0;    // offset of the first data byte
  uint64_t size = 0;           // data bytes (without padding)
};

// A read-only file read at arbitrary offsets. Throws FileError naming the
// path when it cannot be opened or a read runs past the end.
class RandomAccessFile {
 public:
  explicit RandomAccessFile(const std::filesystem::path& path);
  ~RandomAccessFile();
  RandomAccessFile(const RandomAccessFile&) = delete;
  RandomAccessFile& operator=(const RandomAccessFile&) = delete;

  uint64_t size() const { return size_; }
  const std::filesystem::path& path() const { return path_; }
  // Reads exactly `count` bytes at `offset` (thread-safe: pread).
  void ReadAt(uint64_t offset, void* out, size_t count) const;
  Bytes ReadAt(uint64_t offset, size_t count) const;

 private:
  std::filesystem::path path_;
  int fd_ = -1;
  uint64_t size_ = 0;
};

// A member name as the reader's error messages quote it: bytes outside
// printable ASCII (control characters, non-UTF-8 bytes of a hostile archive)
// and the backslash become \xNN, so messages stay one readable line and
// valid UTF-8 for JSON reports (verify --json, rejects).
std::string QuotedTarName(std::string_view name);

// Indexes every member of a tar archive by reading its headers only.
std::vector<TarEntry> IndexTar(const RandomAccessFile& file);
std::vector<TarEntry> IndexTar(const std::filesystem::path& path);
// The same checks on an archive held in memory; `name` is used in errors.
std::vector<TarEntry> IndexTar(ByteSpan bytes,
                               const std::filesystem::path& name);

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
