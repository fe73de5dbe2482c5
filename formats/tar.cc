#include "formats/tar.h"

#include "core/sha256.h"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <optional>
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

// The fields of a (non-zero) header block at offset, its checksum and ustar
// magic checked: type, name (with the POSIX prefix), size.
struct TarHeaderFields {
  uint8_t type = 0;
  std::string name;
  uint64_t size = 0;
  std::string where;  // "tar member at offset N ('name')" for errors
};

TarHeaderFields ParseHeaderFields(const uint8_t* header,
                                  uint64_t offset,
                                  const fs::path& name) {
  TarHeaderFields fields;
  fields.name = FieldString(header, 100);
  fields.where = "tar member at offset " + std::to_string(offset) + " ('" +
                 QuotedTarName(fields.name) + "')";
  uint64_t stored_checksum = 0;
  if (!ParseOctal(header + 148, 8, &stored_checksum) ||
      stored_checksum != HeaderChecksum(header)) {
    throw FileError(name, fields.where + ": bad header checksum");
  }
  const bool posix = std::memcmp(header + 257,
                                 "ustar\0"
                                 "00",
                                 8) == 0;
  const bool gnu = std::memcmp(header + 257, "ustar  \0", 8) == 0;
  if (!posix && !gnu) {
    throw FileError(name, fields.where + ": not a ustar header");
  }
  fields.type = header[156];
  if (posix) {
    const std::string prefix = FieldString(header + 345, 155);
    if (!prefix.empty()) fields.name = prefix + "/" + fields.name;
  }
  if (!ParseOctal(header + 124, 12, &fields.size)) {
    // Also base-256 sizes (GNU, first byte 0x80 or 0xff for negative).
    throw FileError(name,
                    fields.where + ": bad size field (not octal digits: '" +
                        QuotedTarName(std::string_view(
                            reinterpret_cast<const char*>(header + 124), 12)) +
                        "')");
  }
  return fields;
}

// Throws unless `size` data bytes (padded) at data_offset fit in the file.
void CheckDataFits(const std::string& member_name,
                   uint64_t size,
                   uint64_t data_offset,
                   uint64_t file_size,
                   const fs::path& name) {
  if (size > file_size - data_offset ||
      PaddedSize(size) > file_size - data_offset) {
    throw FileError(name,
                    "tar member '" + QuotedTarName(member_name) + "': size " +
                        std::to_string(size) +
                        " runs past the end of the file (" +
                        std::to_string(file_size) + " bytes; truncated?)");
  }
}

// A shard member: regular-file type, name and size checked.
TarEntry ShardMember(const TarHeaderFields& fields,
                     uint64_t offset,
                     uint64_t file_size,
                     const fs::path& name) {
  if (fields.type != '0' && fields.type != 0) {
    // Refused, not interpreted: hard and symbolic links ('1', '2'),
    // devices and FIFOs ('3', '4', '6'), folders ('5'), and the extension
    // headers that would rename the next member ('L'/'K' GNU long names,
    // 'x'/'g' pax headers), so no name can be smuggled past the checks.
    throw FileError(
        name,
        fields.where + ": type '" +
            QuotedTarName(std::string(1, static_cast<char>(fields.type))) +
            "' is not a regular file (links, devices, folders and "
            "extension headers such as GNU long names and pax headers are "
            "refused)");
  }
  CheckMemberName(fields.name, true, name);
  const uint64_t data_offset = offset + kTarBlockSize;
  CheckDataFits(fields.name, fields.size, data_offset, file_size, name);
  return {fields.name, offset, data_offset, fields.size, false};
}

// Longest GNU long name or pax header a dataset archive may hold.
constexpr uint64_t kMaxTarExtensionBytes = uint64_t{1} << 20;

// What the extension headers before a member ('L', 'x') say about it.
struct PendingExtension {
  std::optional<std::string> name;
  std::optional<uint64_t> size;
};

// Parses pax records "LEN key=value\n" into `pending` (path and size only).
void ApplyPaxRecords(const std::string& data,
                     const std::string& where,
                     const fs::path& name,
                     PendingExtension* pending) {
  size_t start = 0;
  while (start < data.size()) {
    const size_t space = data.find(' ', start);
    uint64_t length = 0;
    for (size_t i = start; space != std::string::npos && i < space; ++i) {
      const char c = data[i];
      if (c < '0' || c > '9' || length > kMaxTarExtensionBytes) {
        length = 0;
        break;
      }
      length = length * 10 + static_cast<uint64_t>(c - '0');
    }
    if (space == std::string::npos || length <= space - start + 1 ||
        length > data.size() - start || data[start + length - 1] != '\n') {
      throw FileError(name, where + ": malformed pax extended header");
    }
    const std::string record =
        data.substr(space + 1, start + length - 1 - (space + 1));
    const size_t equals = record.find('=');
    if (equals == std::string::npos) {
      throw FileError(name, where + ": pax record without '='");
    }
    const std::string key = record.substr(0, equals);
    const std::string value = record.substr(equals + 1);
    if (key == "path") pending->name = value;
    if (key == "size") {
      uint64_t size = 0;
      if (value.empty() || value.size() > 19 ||
          value.find_first_not_of("0123456789") != std::string::npos) {
        throw FileError(name, where + ": bad pax size '" + value + "'");
      }
      for (const char c : value) size = size * 10 + (c - '0');
      pending->size = size;
    }
    start += length;
  }
}

// A dataset archive's member name: leading "./" removed; whether it names a
// folder (trailing '/') into `directory`, the '/' removed.
std::string NormalizeDatasetMemberName(std::string member, bool* directory) {
  while (member.rfind("./", 0) == 0) member.erase(0, 2);
  if (member == ".") member.clear();
  while (!member.empty() && member.back() == '/') {
    *directory = true;
    member.pop_back();
  }
  return member;
}

// What a header block of a dataset archive was.
enum class DatasetHeader {
  kMember,     // a file or folder: `entry` filled in
  kExtension,  // 'L', 'x' or 'g': applies to the next member (`pending`)
  kTopFolder,  // "./" itself: nothing to record
};

// Reads the header block `header` at `offset` of a dataset archive and
// advances `offset` past its data.
template <typename ReadFn>
DatasetHeader ReadDatasetHeader(const uint8_t* header,
                                uint64_t* offset,
                                uint64_t file_size,
                                const fs::path& name,
                                ReadFn& read,
                                PendingExtension* pending,
                                TarEntry* entry) {
  const TarHeaderFields fields = ParseHeaderFields(header, *offset, name);
  const uint64_t data_offset = *offset + kTarBlockSize;
  CheckDataFits(fields.name, fields.size, data_offset, file_size, name);
  *offset = data_offset + PaddedSize(fields.size);
  const uint8_t type = fields.type;
  if (type == 'L' || type == 'x' || type == 'g') {
    if (fields.size > kMaxTarExtensionBytes) {
      throw FileError(name, fields.where + ": extension header too large");
    }
    std::string data(fields.size, '\0');
    read(data_offset, reinterpret_cast<uint8_t*>(data.data()), data.size());
    if (type == 'L') {
      pending->name = data.substr(0, data.find('\0'));
    } else if (type == 'x') {
      ApplyPaxRecords(data, fields.where, name, pending);
    }
    return DatasetHeader::kExtension;
  }
  const std::string member = pending->name.value_or(fields.name);
  if (type == '1' || type == '2') {
    throw FileError(name,
                    "tar member '" + QuotedTarName(member) +
                        "': " + (type == '1' ? "hard" : "symbolic") +
                        " link (links are refused: a dataset archive holds "
                        "files and folders only)");
  }
  if (type != '0' && type != 0 && type != '5' && type != '7') {
    throw FileError(
        name,
        "tar member '" + QuotedTarName(member) + "': type '" +
            QuotedTarName(std::string(1, static_cast<char>(type))) +
            "' is neither a file nor a folder (devices and FIFOs are "
            "refused)");
  }
  bool directory = type == '5';
  const std::string normalized = NormalizeDatasetMemberName(member, &directory);
  const uint64_t size = pending->size.value_or(fields.size);
  *pending = {};
  if (normalized.empty() && directory) return DatasetHeader::kTopFolder;
  CheckMemberName(normalized, true, name);
  if (size != fields.size) {
    CheckDataFits(normalized, size, data_offset, file_size, name);
    *offset = data_offset + PaddedSize(size);
  }
  *entry = {
      normalized, data_offset - kTarBlockSize, data_offset, size, directory};
  return DatasetHeader::kMember;
}

// Shared strict indexer over a positional reader.
template <typename ReadFn>
std::vector<TarEntry> IndexTarImpl(uint64_t file_size,
                                   const fs::path& name,
                                   TarIndexMode mode,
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
  PendingExtension pending;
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
      if (pending.name || pending.size) {
        throw FileError(name, "tar: extension header before the end marker");
      }
      CheckEndOfArchive(offset, file_size, name, read);
      return entries;
    }
    TarEntry entry;
    if (mode == TarIndexMode::kShard) {
      entry = ShardMember(
          ParseHeaderFields(header, offset, name), offset, file_size, name);
      offset = entry.data_offset + PaddedSize(entry.size);
    } else if (ReadDatasetHeader(
                   header, &offset, file_size, name, read, &pending, &entry) !=
               DatasetHeader::kMember) {
      continue;
    }
    if (!seen.insert(entry.name).second) {
      // A folder listed twice (GNU tar's incremental form) is harmless.
      if (entry.directory) continue;
      throw FileError(
          name, "tar member '" + QuotedTarName(entry.name) + "' appears twice");
    }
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

std::vector<TarEntry> IndexTar(const RandomAccessFile& file,
                               TarIndexMode mode) {
  return IndexTarImpl(file.size(),
                      file.path(),
                      mode,
                      [&file](uint64_t offset, uint8_t* out, size_t count) {
                        file.ReadAt(offset, out, count);
                      });
}

std::vector<TarEntry> IndexTar(const fs::path& path, TarIndexMode mode) {
  RandomAccessFile file(path);
  return IndexTar(file, mode);
}

std::vector<TarEntry> IndexTar(ByteSpan bytes,
                               const fs::path& name,
                               TarIndexMode mode) {
  return IndexTarImpl(bytes.size(),
                      name,
                      mode,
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
