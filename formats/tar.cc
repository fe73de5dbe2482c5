#include "formats/tar.h"

#include "core/sha256.h"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <set>
#include <sys/stat.h>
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

std::string FileSha256(const fs::path& path, uint64_t* size) {
  RandomAccessFile file(path);
  *size = file.size();
  Sha256 hasher;
  std::vector<uint8_t> buffer(
      std::min<uint64_t>(std::max<uint64_t>(file.size(), 1), 4u << 20));
  for (uint64_t offset = 0; offset < file.size();) {
    const size_t n = static_cast<size_t>(
        std::min<uint64_t>(buffer.size(), file.size() - offset));
    file.ReadAt(offset, buffer.data(), n);
    hasher.Update(buffer.data(), n);
    offset += n;
  }
  return Sha256DigestHex(hasher.Finish());
}

}  // namespace panconvert
