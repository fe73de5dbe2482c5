#include "formats/tar.h"

#include "formats/file_error.h"

#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <string>
#include <unistd.h>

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

TEST(AtomicFileWriter, UnpublishedLeavesNothing) {
  const fs::path dir = TempPath("panconvert_atomic_test");
  fs::create_directories(dir);
  {
    AtomicFileWriter writer(dir / "a.tar");
    writer.Write(ToBytes("partial"));
    EXPECT_TRUE(fs::exists(writer.temp_path()));
    EXPECT_TRUE(IsTempFileName(writer.temp_path().filename().string()));
  }
  EXPECT_TRUE(fs::is_empty(dir));
  WriteFileAtomically(dir / "a.tar", ToBytes("done"));
  EXPECT_EQ(ReadFileBytes(dir / "a.tar"), ToBytes("done"));
  EXPECT_FALSE(IsTempFileName("a.tar"));
  EXPECT_THROW(AtomicFileWriter(dir / "missing" / "b.tar"), IoError);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace panconvert
