#include "formats/tar.h"

#include "formats/atomic_file.h"
#include "formats/file_error.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstring>
#include <filesystem>
#include <string>
#include <unistd.h>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

// A scratch path named after the process, so concurrent runs do not collide.
fs::path TempPath(const std::string& name) {
  return fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
}

Bytes ToBytes(const std::string& s) { return Bytes(s.begin(), s.end()); }

std::string Field(const Bytes& tar, size_t offset, size_t size) {
  return std::string(reinterpret_cast<const char*>(tar.data() + offset), size);
}

// Recomputes the checksum of the header at `offset` after an edit.
void FixChecksum(Bytes& tar, size_t offset) {
  std::memset(tar.data() + offset + 148, ' ', 8);
  uint32_t sum = 0;
  for (size_t i = 0; i < kTarBlockSize; ++i) sum += tar[offset + i];
  char text[8];
  std::snprintf(text, sizeof(text), "%06o", sum);
  std::memcpy(tar.data() + offset + 148, text, 7);
}

std::string ErrorOf(const Bytes& tar) {
  try {
    IndexTar(tar, "x.tar");
  } catch (const FileError& e) {
    return e.what();
  }
  return "";
}

TEST(TarWriter, DeterministicUstarHeader) {
  const Bytes tar = MakeTar({{"a_b.json", ToBytes("{}")}});
  ASSERT_EQ(tar.size(), 512u * 4);  // header, one data block, two zero blocks
  EXPECT_EQ(Field(tar, 0, 9), std::string("a_b.json\0", 9));
  EXPECT_EQ(Field(tar, 100, 8), std::string("0000644\0", 8));
  EXPECT_EQ(Field(tar, 108, 8), std::string("0000000\0", 8));
  EXPECT_EQ(Field(tar, 116, 8), std::string("0000000\0", 8));
  EXPECT_EQ(Field(tar, 124, 12), std::string("00000000002\0", 12));
  EXPECT_EQ(Field(tar, 136, 12), std::string("00000000000\0", 12));
  EXPECT_EQ(tar[156], '0');
  EXPECT_EQ(Field(tar, 257, 8),
            std::string("ustar\0"
                        "00",
                        8));
  EXPECT_EQ(Field(tar, 265, 32), std::string(32, '\0'));  // uname
  EXPECT_EQ(Field(tar, 297, 32), std::string(32, '\0'));  // gname
  EXPECT_EQ(Field(tar, 512, 2), "{}");
  for (size_t i = 514; i < tar.size(); ++i) ASSERT_EQ(tar[i], 0) << i;
  EXPECT_EQ(MakeTar({{"a_b.json", ToBytes("{}")}}), tar);
}

TEST(TarWriter, PiecesAreOneMember) {
  // A member given as pieces (header bytes + a shared buffer, as the shard
  // writer's .npy members) is the member of their concatenation.
  const Bytes head = ToBytes("head-");
  Bytes body(700, 0);
  for (size_t i = 0; i < body.size(); ++i) body[i] = static_cast<uint8_t>(i);
  Bytes whole = head;
  whole.insert(whole.end(), body.begin(), body.end());
  Bytes pieced;
  TarWriter writer(
      [&](ByteSpan b) { pieced.insert(pieced.end(), b.begin(), b.end()); });
  const ByteSpan pieces[] = {head, ByteSpan(), body};
  writer.AddMember("k.flow.npy", pieces);
  writer.Finish();
  EXPECT_EQ(pieced, MakeTar({{"k.flow.npy", whole}}));
  EXPECT_EQ(writer.bytes_written(), pieced.size());
}

TEST(TarWriter, RejectsBadNames) {
  EXPECT_THROW(MakeTarHeader("", 0), std::invalid_argument);
  EXPECT_THROW(MakeTarHeader("/abs", 0), std::invalid_argument);
  EXPECT_THROW(MakeTarHeader("a/../b", 0), std::invalid_argument);
  EXPECT_THROW(MakeTarHeader(std::string(101, 'a'), 0), std::invalid_argument);
  EXPECT_NO_THROW(MakeTarHeader(std::string(100, 'a'), 0));
}

TEST(IndexTar, Roundtrip) {
  const Bytes big(1000, 7);
  const Bytes tar =
      MakeTar({{"k.img0.png", big}, {"k.json", ToBytes("{}")}, {"e.txt", {}}});
  const std::vector<TarEntry> entries = IndexTar(tar, "x.tar");
  ASSERT_EQ(entries.size(), 3u);
  EXPECT_EQ(entries[0].name, "k.img0.png");
  EXPECT_EQ(entries[0].data_offset, 512u);
  EXPECT_EQ(entries[0].size, 1000u);
  EXPECT_EQ(entries[1].header_offset, 512u + 1024u);
  EXPECT_EQ(entries[1].size, 2u);
  EXPECT_EQ(entries[2].name, "e.txt");
  EXPECT_EQ(entries[2].size, 0u);
}

TEST(IndexTar, FileAndMemoryAgree) {
  const fs::path dir = TempPath("panconvert_tar_test");
  fs::create_directories(dir);
  const Bytes tar = MakeTar({{"k.json", ToBytes("{\"a\":1}")}});
  WriteFileAtomically(dir / "x.tar", tar);
  const auto entries = IndexTar(dir / "x.tar");
  ASSERT_EQ(entries.size(), 1u);
  RandomAccessFile file(dir / "x.tar");
  EXPECT_EQ(file.ReadAt(entries[0].data_offset, 7), ToBytes("{\"a\":1}"));
  fs::remove_all(dir);
}

TEST(IndexTar, RejectsTruncation) {
  const Bytes tar =
      MakeTar({{"k.img0.png", Bytes(1000, 1)}, {"k.json", ToBytes("{}")}});
  Bytes cut(tar.begin(), tar.begin() + 1024);  // inside the first member's data
  const std::string error = ErrorOf(cut);
  EXPECT_NE(error.find("x.tar"), std::string::npos) << error;
  EXPECT_NE(error.find("k.img0.png"), std::string::npos) << error;
  // Cut after the last member: the end marker is missing.
  Bytes no_end(tar.begin(), tar.end() - 1024);
  EXPECT_NE(ErrorOf(no_end).find("end marker"), std::string::npos)
      << ErrorOf(no_end);
  // Not a multiple of 512.
  Bytes odd(tar.begin(), tar.end() - 3);
  EXPECT_NE(ErrorOf(odd).find("truncated"), std::string::npos);
}

TEST(IndexTar, RejectsBadChecksum) {
  Bytes tar = MakeTar({{"k.json", ToBytes("{}")}});
  tar[5] ^= 1;
  EXPECT_NE(ErrorOf(tar).find("checksum"), std::string::npos) << ErrorOf(tar);
}

TEST(IndexTar, RejectsLinksDevicesAndFolders) {
  for (char type : {'1', '2', '3', '4', '5', '6', 'x', 'g', 'L'}) {
    Bytes tar = MakeTar({{"k.json", ToBytes("{}")}});
    tar[156] = static_cast<uint8_t>(type);
    FixChecksum(tar, 0);
    EXPECT_NE(ErrorOf(tar).find("not a regular file"), std::string::npos)
        << type;
    EXPECT_NE(ErrorOf(tar).find("x.tar"), std::string::npos) << type;
  }
}

TEST(IndexTar, RejectsUnsafeNames) {
  for (const std::string name : {"/etc/passwd", "../up", "a/../../b"}) {
    Bytes tar = MakeTar({{"placeholder", ToBytes("{}")}});
    std::memset(tar.data(), 0, 100);
    std::memcpy(tar.data(), name.data(), name.size());
    FixChecksum(tar, 0);
    const std::string error = ErrorOf(tar);
    EXPECT_NE(error.find(name), std::string::npos) << error;
  }
}

TEST(IndexTar, RejectsOversizedMember) {
  Bytes tar = MakeTar({{"k.json", ToBytes("{}")}});
  std::memcpy(tar.data() + 124, "00000100000\0", 12);
  FixChecksum(tar, 0);
  EXPECT_NE(ErrorOf(tar).find("runs past the end"), std::string::npos)
      << ErrorOf(tar);
}

TEST(IndexTar, RejectsDuplicatesAndTrailingGarbage) {
  EXPECT_NE(ErrorOf(MakeTar({{"a", {}}, {"a", {}}})).find("twice"),
            std::string::npos);
  Bytes tar = MakeTar({{"a", {}}});
  tar.resize(tar.size() + 512, 0);
  tar.back() = 1;
  EXPECT_NE(ErrorOf(tar).find("after the end marker"), std::string::npos)
      << ErrorOf(tar);
}

// Hostile archives: each refusal is a FileError naming the archive
// and saying why.

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

TEST(IndexTar, RefusesLinksAndDevicesWithAnyTarget) {
  // A symlink / hard link to a system file, a character device, a FIFO.
  for (const char type : {'1', '2', '3', '4', '6'}) {
    Bytes tar = MakeTar({{"k.json", {}}});
    const std::string target = "/etc/shadow";
    std::memcpy(tar.data() + 157, target.data(), target.size());  // linkname
    tar[156] = static_cast<uint8_t>(type);
    FixChecksum(tar, 0);
    const std::string error = ErrorOf(tar);
    EXPECT_TRUE(Contains(error, "x.tar")) << error;
    EXPECT_TRUE(Contains(error, "k.json")) << error;
    EXPECT_TRUE(Contains(error, std::string("type '") + type + "'")) << error;
    EXPECT_TRUE(Contains(error, "not a regular file")) << error;
  }
}

TEST(IndexTar, RefusesGnuLongNamesAndPaxHeadersInsteadOfApplyingThem) {
  // GNU: a "././@LongLink" member of type 'L' whose data is the next
  // member's real name; pax: 'x' (next member) / 'g' (global) records
  // "path=...". A reader that applied them would rename the harmless second
  // member to an escaping path, so the extension header itself is refused.
  struct Case {
    char type;
    std::string magic;
    std::string payload;
  };
  const std::vector<Case> cases = {
      {'L', std::string("ustar  \0", 8), "../../etc/cron.d/x"},
      {'K', std::string("ustar  \0", 8), "/etc/passwd"},
      {'x',
       std::string("ustar\0"
                   "00",
                   8),
       "30 path=../../etc/cron.d/x\n"},
      {'g',
       std::string("ustar\0"
                   "00",
                   8),
       "25 path=/etc/cron.d/x\n"},
  };
  for (const Case& c : cases) {
    Bytes tar = MakeTar(
        {{"placeholder", ToBytes(c.payload)}, {"k.json", ToBytes("{}")}});
    std::memset(tar.data(), 0, 100);
    const std::string name = c.type == 'L' || c.type == 'K'
                                 ? "././@LongLink"
                                 : "PaxHeaders.0/k.json";
    std::memcpy(tar.data(), name.data(), name.size());
    tar[156] = static_cast<uint8_t>(c.type);
    std::memcpy(tar.data() + 257, c.magic.data(), 8);
    FixChecksum(tar, 0);
    const std::string error = ErrorOf(tar);
    EXPECT_TRUE(Contains(error, "x.tar")) << c.type << ": " << error;
    EXPECT_TRUE(Contains(error, "offset 0")) << c.type << ": " << error;
    EXPECT_TRUE(Contains(error, std::string("type '") + c.type + "'"))
        << c.type << ": " << error;
    EXPECT_TRUE(Contains(error, "GNU long names and pax headers"))
        << c.type << ": " << error;
  }
}

TEST(IndexTar, RefusesEscapingNamesBuiltFromThePrefixField) {
  // POSIX ustar joins prefix (bytes 345..499) + '/' + name: the escape can
  // hide in the prefix while the name field looks harmless.
  for (const std::string prefix : {"/etc", "..", "a/../.."}) {
    Bytes tar = MakeTar({{"k.json", ToBytes("{}")}});
    std::memcpy(tar.data() + 345, prefix.data(), prefix.size());
    FixChecksum(tar, 0);
    const std::string error = ErrorOf(tar);
    EXPECT_TRUE(Contains(error, "x.tar")) << error;
    EXPECT_TRUE(Contains(error, prefix + "/k.json")) << error;
    EXPECT_TRUE(Contains(error, prefix == "/etc" ? "absolute path" : "'..'"))
        << error;
  }
}

TEST(IndexTar, RefusesFolderNamesAndQuotesUnprintableBytes) {
  Bytes tar = MakeTar({{"placeholder", {}}});
  std::memset(tar.data(), 0, 100);
  std::memcpy(tar.data(), "dir/", 4);
  FixChecksum(tar, 0);
  EXPECT_TRUE(Contains(ErrorOf(tar), "'dir/': folder")) << ErrorOf(tar);

  // A duplicate made of non-UTF-8 and control bytes: the message quotes them
  // as \xNN, so it is one line and serialises as JSON (verify --json).
  const std::string hostile = "k\xff\x1b[2J.json";
  Bytes dup = MakeTar({{"a", {}}, {"b", {}}});
  for (const size_t offset : {size_t{0}, size_t{512}}) {
    std::memset(dup.data() + offset, 0, 100);
    std::memcpy(dup.data() + offset, hostile.data(), hostile.size());
    FixChecksum(dup, offset);
  }
  const std::string error = ErrorOf(dup);
  EXPECT_TRUE(Contains(error, "'k\\xff\\x1b[2J.json' appears twice")) << error;
  EXPECT_FALSE(Contains(error, "\x1b")) << error;
  EXPECT_NO_THROW((void)nlohmann::json(error).dump());
  EXPECT_EQ(QuotedTarName("a\\b\n"), "a\\x5cb\\x0a");
}

TEST(IndexTar, RefusesNegativeBase256AndOverflowingSizes) {
  struct Case {
    std::string field;  // the 12 bytes of the size field
    std::string reason;
  };
  const std::vector<Case> cases = {
      {std::string("-0000000001\0", 12), "bad size field"},
      {std::string("0000000001 8", 12), "bad size field"},
      {std::string(12, '\0'), "bad size field"},
      // GNU base-256: 0x80 then a big-endian magnitude; 0xff.. is negative.
      {std::string("\x80\0\0\0\0\0\0\0\0\0\0\x02", 12), "bad size field"},
      {std::string(12, '\xff'), "bad size field"},
      // The largest octal values: 8 GiB - 1 and 64 GiB - 1 (no terminator).
      {std::string("77777777777\0", 12), "size 8589934591 runs past the end"},
      {std::string("777777777777", 12), "size 68719476735 runs past the end"},
  };
  for (const Case& c : cases) {
    Bytes tar = MakeTar({{"k.json", ToBytes("{}")}});
    std::memcpy(tar.data() + 124, c.field.data(), 12);
    FixChecksum(tar, 0);
    const std::string error = ErrorOf(tar);
    EXPECT_TRUE(Contains(error, "x.tar")) << error;
    EXPECT_TRUE(Contains(error, "k.json")) << error;
    EXPECT_TRUE(Contains(error, c.reason)) << error;
  }
}

}  // namespace
}  // namespace panconvert
