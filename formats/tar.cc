#include "formats/tar.h"

#include <algorithm>
#include <cerrno>
#include <condition_variable>
#include <cstring>
#include <fcntl.h>
#include <mutex>
#include <set>
#include <sys/stat.h>
#include <system_error>
#include <thread>
#include <unistd.h>

namespace panconvert {
namespace fs = std::filesystem;

namespace {

constexpr uint64_t kMaxOctal11 = (uint64_t{1} << 33) - 1;  // 8^11 - 1

std::string ErrnoText() { return std::strerror(errno); }

// Writes `value` as `width - 1` zero-padded octal digits and a NUL.
void PutOctal(uint8_t* field, size_t width, uint64_t value) {
  for (size_t i = width - 1; i-- > 0;) {
    field[i] = static_cast<uint8_t>('0' + (value & 7));
    value >>= 3;
  }
  field[width - 1] = 0;
}

uint32_t HeaderChecksum(const uint8_t* header) {
  uint32_t sum = 0;
  for (size_t i = 0; i < kTarBlockSize; ++i) {
    sum += (i >= 148 && i < 156) ? uint32_t{' '} : header[i];
  }
  return sum;
}

}  // namespace

std::string QuotedTarName(std::string_view name) {
  static const char kHex[] = "0123456789abcdef";
  std::string out;
  out.reserve(name.size());
  for (const char c : name) {
    const auto byte = static_cast<unsigned char>(c);
    if (byte >= 0x20 && byte < 0x7f && byte != '\\') {
      out.push_back(c);
    } else {
      out += "\\x";
      out.push_back(kHex[byte >> 4]);
      out.push_back(kHex[byte & 15]);
    }
  }
  return out;
}

namespace {

void CheckMemberName(std::string_view name,
                     bool from_archive,
                     const fs::path& archive) {
  auto fail = [&](const std::string& reason) {
    const std::string message =
        "tar member '" +
        (from_archive ? QuotedTarName(name) : std::string(name)) +
        "': " + reason;
    if (from_archive) throw FileError(archive, message);
    throw std::invalid_argument(message);
  };
  if (name.empty()) fail("empty name");
  if (name.find('\0') != std::string_view::npos) fail("NUL in name");
  if (name.front() == '/') fail("absolute path");
  size_t start = 0;
  while (start <= name.size()) {
    size_t end = name.find('/', start);
    if (end == std::string_view::npos) end = name.size();
    if (name.substr(start, end - start) == "..") fail("'..' in path");
    start = end + 1;
  }
  // A trailing '/' marks a folder in pre-POSIX archives (typeflag '0').
  if (from_archive && name.back() == '/') fail("folder (name ends in '/')");
}

// Parses an octal numeric field: optional leading spaces, octal digits, then
// NUL/space terminators only.
bool ParseOctal(const uint8_t* field, size_t width, uint64_t* value) {
  size_t i = 0;
  while (i < width && field[i] == ' ') ++i;
  uint64_t result = 0;
  size_t digits = 0;
  for (; i < width && field[i] >= '0' && field[i] <= '7'; ++i, ++digits) {
    if (result > (kMaxOctal11 << 3)) return false;
    result = (result << 3) | static_cast<uint64_t>(field[i] - '0');
  }
  for (; i < width; ++i) {
    if (field[i] != 0 && field[i] != ' ') return false;
  }
  if (digits == 0) return false;
  *value = result;
  return true;
}

std::string FieldString(const uint8_t* field, size_t width) {
  size_t length = 0;
  while (length < width && field[length] != 0) ++length;
  return std::string(reinterpret_cast<const char*>(field), length);
}

bool IsZeroBlock(const uint8_t* block) {
  return std::all_of(
      block, block + kTarBlockSize, [](uint8_t b) { return b == 0; });
}

uint64_t PaddedSize(uint64_t size) {
  return (size + kTarBlockSize - 1) / kTarBlockSize * kTarBlockSize;
}

// Checks the end of the archive at offset, where a zero block starts: a
// second zero block, then at most one record of zero padding.
template <typename ReadFn>
void CheckEndOfArchive(uint64_t offset,
                       uint64_t file_size,
                       const fs::path& name,
                       ReadFn& read) {
  uint8_t header[kTarBlockSize];
  if (offset + 2 * kTarBlockSize > file_size) {
    throw FileError(name, "truncated tar: end marker has one zero block");
  }
  read(offset + kTarBlockSize, header, kTarBlockSize);
  if (!IsZeroBlock(header)) {
    throw FileError(name,
                    "tar: a zero block at offset " + std::to_string(offset) +
                        " followed by a non-zero block");
  }
  // Trailing record padding must be zeros (at most one 10240-byte record).
  uint64_t tail = offset + 2 * kTarBlockSize;
  if (file_size - tail > 20 * kTarBlockSize) {
    throw FileError(name,
                    "tar: " + std::to_string(file_size - tail) +
                        " bytes of trailing data after the end marker");
  }
  for (; tail < file_size; tail += kTarBlockSize) {
    read(tail, header, kTarBlockSize);
    if (!IsZeroBlock(header)) {
      throw FileError(name,
                      "tar: non-zero data after the end marker at offset " +
                          std::to_string(tail));
    }
  }
}

// The member whose (non-zero) header block at offset is header: checksum,
// ustar magic, regular-file type, name, size, all checked.
TarEntry ParseMemberHeader(const uint8_t* header,
                           uint64_t offset,
                           uint64_t file_size,
                           const fs::path& name) {
  const std::string member_name_field = FieldString(header, 100);
  const std::string where = "tar member at offset " + std::to_string(offset) +
                            " ('" + QuotedTarName(member_name_field) + "')";
  uint64_t stored_checksum = 0;
  if (!ParseOctal(header + 148, 8, &stored_checksum) ||
      stored_checksum != HeaderChecksum(header)) {
    throw FileError(name, where + ": bad header checksum");
  }
  const bool posix = std::memcmp(header + 257,
                                 "ustar\0"
                                 "00",
                                 8) == 0;
  const bool gnu = std::memcmp(header + 257, "ustar  \0", 8) == 0;
  if (!posix && !gnu) throw FileError(name, where + ": not a ustar header");
  const uint8_t type = header[156];
  if (type != '0' && type != 0) {
    // Refused, not interpreted: hard and symbolic links ('1', '2'),
    // devices and FIFOs ('3', '4', '6'), folders ('5'), and the extension
    // headers that would rename the next member ('L'/'K' GNU long names,
    // 'x'/'g' pax headers), so no name can be smuggled past the checks.
    throw FileError(
        name,
        where + ": type '" +
            QuotedTarName(std::string(1, static_cast<char>(type))) +
            "' is not a regular file (links, devices, folders and "
            "extension headers such as GNU long names and pax headers are "
            "refused)");
  }
  std::string member_name = member_name_field;
  if (posix) {
    const std::string prefix = FieldString(header + 345, 155);
    if (!prefix.empty()) member_name = prefix + "/" + member_name;
  }
  CheckMemberName(member_name, true, name);
  uint64_t size = 0;
  if (!ParseOctal(header + 124, 12, &size)) {
    // Also base-256 sizes (GNU, first byte 0x80 or 0xff for negative).
    throw FileError(name,
                    where + ": bad size field (not octal digits: '" +
                        QuotedTarName(std::string_view(
                            reinterpret_cast<const char*>(header + 124), 12)) +
                        "')");
  }
  const uint64_t data_offset = offset + kTarBlockSize;
  if (size > file_size - data_offset ||
      PaddedSize(size) > file_size - data_offset) {
    throw FileError(name,
                    "tar member '" + QuotedTarName(member_name) + "': size " +
                        std::to_string(size) +
                        " runs past the end of the file (" +
                        std::to_string(file_size) + " bytes; truncated?)");
  }
  return {member_name, offset, data_offset, size};
}

// Shared strict indexer over a positional reader.
template <typename ReadFn>
std::vector<TarEntry> IndexTarImpl(uint64_t file_size,
                                   const fs::path& name,
                                   ReadFn read) {
  std::vector<TarEntry> entries;
  std::set<std::string> seen;
  uint8_t header[kTarBlockSize];
  uint64_t offset = 0;
  if (file_size % kTarBlockSize != 0) {
    throw FileError(name,
                    "tar size " + std::to_string(file_size) +
                        " is not a multiple of 512 (truncated?)");
  }
  while (true) {
    if (offset + kTarBlockSize > file_size) {
      throw FileError(
          name,
          "truncated tar: no end marker after " +
              std::to_string(entries.size()) + " members" +
              (entries.empty()
                   ? std::string()
                   : " (last '" + QuotedTarName(entries.back().name) + "')"));
    }
    read(offset, header, kTarBlockSize);
    if (IsZeroBlock(header)) {
      CheckEndOfArchive(offset, file_size, name, read);
      return entries;
    }
    TarEntry entry = ParseMemberHeader(header, offset, file_size, name);
    if (!seen.insert(entry.name).second) {
      throw FileError(
          name, "tar member '" + QuotedTarName(entry.name) + "' appears twice");
    }
    offset = entry.data_offset + PaddedSize(entry.size);
    entries.push_back(std::move(entry));
  }
}

}  // namespace

IoError::IoError(const fs::path& path, const std::string& reason)
    : std::runtime_error(path.string() + ": " + reason), path_(path) {}

std::array<uint8_t, kTarBlockSize> MakeTarHeader(std::string_view name,
                                                 uint64_t size) {
  CheckMemberName(name, false, {});
  if (name.size() > kTarMaxNameLength) {
    throw std::invalid_argument("tar member '" + std::string(name) +
                                "': name longer than 100 bytes");
  }
  if (size > kMaxOctal11) {
    throw std::invalid_argument("tar member '" + std::string(name) +
                                "': larger than 8 GiB");
  }
  std::array<uint8_t, kTarBlockSize> header{};
  std::memcpy(header.data(), name.data(), name.size());
  PutOctal(header.data() + 100, 8, 0644);  // mode
  PutOctal(header.data() + 108, 8, 0);     // uid
  PutOctal(header.data() + 116, 8, 0);     // gid
  PutOctal(header.data() + 124, 12, size);
  PutOctal(header.data() + 136, 12, 0);  // mtime
  header[156] = '0';
  std::memcpy(header.data() + 257,
              "ustar\0"
              "00",
              8);
  PutOctal(header.data() + 329, 8, 0);  // devmajor
  PutOctal(header.data() + 337, 8, 0);  // devminor
  const uint32_t checksum = HeaderChecksum(header.data());
  // Six octal digits, NUL, space (the traditional layout).
  PutOctal(header.data() + 148, 7, checksum);
  header[155] = ' ';
  return header;
}

void TarWriter::Emit(ByteSpan bytes) {
  sink_(bytes);
  bytes_written_ += bytes.size();
}

void TarWriter::AddMember(std::string_view name, ByteSpan data) {
  AddMember(name, std::span<const ByteSpan>(&data, 1));
}

void TarWriter::AddMember(std::string_view name,
                          std::span<const ByteSpan> pieces) {
  if (finished_) throw std::logic_error("TarWriter: member after Finish()");
  uint64_t size = 0;
  for (const ByteSpan& piece : pieces) size += piece.size();
  const auto header = MakeTarHeader(name, size);
  Emit(header);
  for (const ByteSpan& piece : pieces) {
    if (!piece.empty()) Emit(piece);
  }
  static const uint8_t kZeros[kTarBlockSize] = {};
  const uint64_t padding = PaddedSize(size) - size;
  if (padding) Emit(ByteSpan(kZeros, padding));
  ++num_members_;
}

void TarWriter::Finish() {
  if (finished_) return;
  static const uint8_t kZeros[2 * kTarBlockSize] = {};
  Emit(ByteSpan(kZeros, sizeof(kZeros)));
  finished_ = true;
}

Bytes MakeTar(const std::vector<std::pair<std::string, Bytes>>& members) {
  Bytes out;
  TarWriter writer([&out](ByteSpan bytes) {
    out.insert(out.end(), bytes.begin(), bytes.end());
  });
  for (const auto& [name, data] : members) writer.AddMember(name, data);
  writer.Finish();
  return out;
}

RandomAccessFile::RandomAccessFile(const fs::path& path) : path_(path) {
  CheckRegularFile(path);
  fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd_ < 0) throw FileError(path, "cannot open: " + ErrnoText());
  struct stat st {};
  if (::fstat(fd_, &st) != 0) {
    ::close(fd_);
    throw FileError(path, "cannot stat: " + ErrnoText());
  }
  size_ = static_cast<uint64_t>(st.st_size);
}

RandomAccessFile::~RandomAccessFile() {
  if (fd_ >= 0) ::close(fd_);
}

void RandomAccessFile::ReadAt(uint64_t offset, void* out, size_t count) const {
  if (offset > size_ || count > size_ - offset) {
    throw FileError(path_,
                    "truncated: read of " + std::to_string(count) +
                        " bytes at offset " + std::to_string(offset) +
                        " passes the end (" + std::to_string(size_) +
                        " bytes)");
  }
  auto* dst = static_cast<uint8_t*>(out);
  size_t done = 0;
  while (done < count) {
    const ssize_t n = ::pread(
        fd_, dst + done, count - done, static_cast<off_t>(offset + done));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      throw FileError(
          path_,
          "read failed at offset " + std::to_string(offset + done) + ": " +
              (n == 0 ? std::string("unexpected end of file") : ErrnoText()));
    }
    done += static_cast<size_t>(n);
  }
}

Bytes RandomAccessFile::ReadAt(uint64_t offset, size_t count) const {
  Bytes out(count);
  ReadAt(offset, out.data(), count);
  return out;
}

std::vector<TarEntry> IndexTar(const RandomAccessFile& file) {
  return IndexTarImpl(file.size(),
                      file.path(),
                      [&file](uint64_t offset, uint8_t* out, size_t count) {
                        file.ReadAt(offset, out, count);
                      });
}

std::vector<TarEntry> IndexTar(const fs::path& path) {
  RandomAccessFile file(path);
  return IndexTar(file);
}

std::vector<TarEntry> IndexTar(ByteSpan bytes, const fs::path& name) {
  return IndexTarImpl(bytes.size(),
                      name,
                      [&bytes](uint64_t offset, uint8_t* out, size_t count) {
                        std::memcpy(out, bytes.data() + offset, count);
                      });
}

fs::path TempPathFor(const fs::path& final_path) {
  // Appended piecewise: GCC 12 warns (-Wrestrict, falsely) on "." + string.
  std::string name(1, '.');
  name.append(final_path.filename().string());
  name.append(".tmp-");
  name.append(std::to_string(::getpid()));
  return final_path.parent_path() / name;
}

bool IsTempFileName(std::string_view file_name) {
  return file_name.size() > 1 && file_name.front() == '.' &&
         file_name.find(".tmp-") != std::string_view::npos;
}

// The helper thread of a large AtomicFileWriter: it fdatasyncs the file
// whenever the writer announces progress (once per kDurableStep). fdatasync on
// an fd that another thread writes is safe; it makes durable at least what was
// written before the call.
struct AtomicFileWriter::DurableSync {
  std::mutex mutex;
  std::condition_variable wake;
  uint64_t written = 0;  // guarded by mutex
  uint64_t synced = 0;   // guarded by mutex
  bool stop = false;     // guarded by mutex
  std::string error;     // the first fdatasync failure; read after join
  std::thread thread;

  explicit DurableSync(int fd) {
    thread = std::thread([this, fd] {
      std::unique_lock<std::mutex> lock(mutex);
      while (true) {
        wake.wait(lock, [&] { return stop || written != synced; });
        if (stop) return;
        const uint64_t target = written;
        lock.unlock();
        // An error is kept for Publish: since Linux 4.13 a writeback error
        // is reported once per file description, so the final fsync on the
        // same fd would not see it again.
        const bool ok = ::fdatasync(fd) == 0;
        const std::string reason = ok ? std::string() : ErrnoText();
        if (ok) {
          // Clean now: let the writer's next pages be these (advisory).
          ::posix_fadvise(
              fd, 0, static_cast<off_t>(target), POSIX_FADV_DONTNEED);
        }
        lock.lock();
        if (!ok && error.empty()) error = reason;
        synced = target;
      }
    });
  }
};

uint64_t AtomicFileWriter::bytes_synced_early() const {
  if (!durable_) return 0;
  std::lock_guard<std::mutex> lock(durable_->mutex);
  return durable_->synced;
}

std::string AtomicFileWriter::StopDurableSync() {
  if (!durable_) return {};
  {
    std::lock_guard<std::mutex> lock(durable_->mutex);
    durable_->stop = true;
  }
  durable_->wake.notify_one();
  durable_->thread.join();
  std::string error = std::move(durable_->error);
  durable_.reset();
  return error;
}

AtomicFileWriter::AtomicFileWriter(const fs::path& final_path)
    : final_path_(final_path), temp_path_(TempPathFor(final_path)) {
  fd_ = ::open(
      temp_path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) throw IoError(temp_path_, "cannot create: " + ErrnoText());
}

AtomicFileWriter::~AtomicFileWriter() {
  StopDurableSync();  // before the fd it syncs is closed
  if (fd_ >= 0) ::close(fd_);
  if (!published_) {
    std::error_code ignored;
    fs::remove(temp_path_, ignored);
  }
}

void AtomicFileWriter::Write(ByteSpan bytes) {
  if (fd_ < 0)
    throw std::logic_error("AtomicFileWriter: write after Publish()");
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd_, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      // ENOSPC / EFBIG / EIO: say which file this was for and that nothing
      // was published (the destructor removes the temporary file).
      const std::string reason =
          n == 0 ? std::string("no progress") : ErrnoText();
      throw IoError(temp_path_,
                    "write failed after " +
                        std::to_string(bytes_written_ + done) +
                        " bytes: " + reason + " (temporary file of " +
                        final_path_.filename().string() +
                        "; nothing was published under that name)");
    }
    done += static_cast<size_t>(n);
  }
  bytes_written_ += bytes.size();
  // Start the disk writing every few MB instead of leaving it all to
  // Publish's fsync: the device then works while the next samples convert,
  // and dirty pages do not pile up. Advisory: errors surface at fsync.
  if (bytes_written_ - writeback_started_ >= kWritebackChunk) {
    ::sync_file_range(fd_,
                      static_cast<off_t>(writeback_started_),
                      static_cast<off_t>(bytes_written_ - writeback_started_),
                      SYNC_FILE_RANGE_WRITE);
    writeback_started_ = bytes_written_;
  }
  // The helper hears of progress once per step, not on every write (a
  // shard is thousands of writes; each would wake it to find nothing to do).
  if (bytes_written_ - durable_announced_ >= kDurableStep) {
    if (!durable_) {
      durable_ = std::make_unique<DurableSync>(fd_);
    }
    {
      std::lock_guard<std::mutex> lock(durable_->mutex);
      durable_->written = bytes_written_;
    }
    durable_->wake.notify_one();
    durable_announced_ = bytes_written_;
  }
}

void AtomicFileWriter::Publish() {
  if (fd_ < 0) throw std::logic_error("AtomicFileWriter: Publish() twice");
  const bool large = durable_ != nullptr;
  if (const std::string error = StopDurableSync(); !error.empty()) {
    throw IoError(temp_path_, "fdatasync failed: " + error);
  }
  if (::fsync(fd_) != 0)
    throw IoError(temp_path_, "fsync failed: " + ErrnoText());
  if (large) ::posix_fadvise(fd_, 0, 0, POSIX_FADV_DONTNEED);
  const int fd = fd_;
  fd_ = -1;
  if (::close(fd) != 0)
    throw IoError(temp_path_, "close failed: " + ErrnoText());
  if (::rename(temp_path_.c_str(), final_path_.c_str()) != 0) {
    throw IoError(final_path_,
                  "rename from " + temp_path_.filename().string() +
                      " failed: " + ErrnoText());
  }
  published_ = true;
  FsyncDirectory(final_path_.parent_path());
}

void WriteFileAtomically(const fs::path& path, ByteSpan bytes) {
  AtomicFileWriter writer(path);
  writer.Write(bytes);
  writer.Publish();
}

void FsyncFile(const fs::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw IoError(path, "cannot open for fsync: " + ErrnoText());
  const bool ok = ::fsync(fd) == 0;
  const std::string error = ok ? std::string() : ErrnoText();
  ::close(fd);
  if (!ok) throw IoError(path, "fsync failed: " + error);
}

void FsyncDirectory(const fs::path& dir) {
  const fs::path target = dir.empty() ? fs::path(".") : dir;
  const int fd = ::open(target.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0)
    throw IoError(target, "cannot open folder for fsync: " + ErrnoText());
  const bool ok = ::fsync(fd) == 0;
  const std::string error = ok ? std::string() : ErrnoText();
  ::close(fd);
  if (!ok) throw IoError(target, "folder fsync failed: " + error);
}

void RemoveFileDurably(const fs::path& path) {
  std::error_code error;
  const bool removed = fs::remove(path, error);
  if (error) throw IoError(path, "cannot remove: " + error.message());
  if (removed) FsyncDirectory(path.parent_path());
}

}  // namespace panconvert
