#pragma once

// POSIX ustar archives as WebDataset shards use them (DESIGN.md §3), written
// and read with the standard library only, plus positional reads of the
// shard files. Publishing files atomically is formats/atomic_file.h.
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
//
// IndexTar with TarIndexMode::kDatasetArchive reads the tars datasets ship
// (GNU tar, bsdtar, Python's tarfile): it also accepts folder members
// (typeflag '5', or a name ending in '/'), GNU long names ('L'), pax
// extended headers ('x': their "path" and "size" records; other records are
// ignored, as are global headers 'g') and names starting "./". Links,
// devices and every other type are still refused, naming the member.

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
  bool directory = false;      // a folder member (kDatasetArchive only)
};

enum class TarIndexMode {
  kShard,           // our shards: regular files only
  kDatasetArchive,  // a dataset's download: folders and long names too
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

// SHA-256 of the file's bytes (hex), read in pieces of at most 4 MiB; its
// size into `size`. FileError when it cannot be read.
std::string FileSha256(const std::filesystem::path& path, uint64_t* size);

// A member name as the reader's error messages quote it: bytes outside
// printable ASCII (control characters, non-UTF-8 bytes of a hostile archive)
// and the backslash become \xNN, so messages stay one readable line and
// valid UTF-8 for JSON reports (verify --json, rejects).
std::string QuotedTarName(std::string_view name);

// Indexes every member of a tar archive by reading its headers only.
std::vector<TarEntry> IndexTar(const RandomAccessFile& file,
                               TarIndexMode mode = TarIndexMode::kShard);
std::vector<TarEntry> IndexTar(const std::filesystem::path& path,
                               TarIndexMode mode = TarIndexMode::kShard);
// The same checks on an archive held in memory; `name` is used in errors.
std::vector<TarEntry> IndexTar(ByteSpan bytes,
                               const std::filesystem::path& name,
                               TarIndexMode mode = TarIndexMode::kShard);

}  // namespace panconvert
