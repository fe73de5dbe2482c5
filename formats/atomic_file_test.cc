#include "formats/atomic_file.h"

#include <gtest/gtest.h>

#include <fcntl.h>
#include <filesystem>
#include <iterator>
#include <string>
#include <sys/mman.h>
#include <sys/vfs.h>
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

// Fraction of the file's pages in the page cache (mincore of a mapping), or
// -1 where that says nothing: tmpfs keeps its files in those pages.
double ResidentFraction(const fs::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return -1.0;
  struct statfs fs_info {};
  const size_t size = fs::file_size(path);
  constexpr long kTmpfsMagic = 0x01021994;
  if (::fstatfs(fd, &fs_info) != 0 || fs_info.f_type == kTmpfsMagic ||
      size == 0) {
    ::close(fd);
    return -1.0;
  }
  void* map = ::mmap(nullptr, size, PROT_READ, MAP_SHARED, fd, 0);
  ::close(fd);
  if (map == MAP_FAILED) return -1.0;
  const size_t page = static_cast<size_t>(::sysconf(_SC_PAGESIZE));
  std::vector<unsigned char> resident((size + page - 1) / page);
  const bool ok = ::mincore(map, size, resident.data()) == 0;
  ::munmap(map, size);
  if (!ok) return -1.0;
  size_t count = 0;
  for (unsigned char r : resident) count += r & 1;
  return static_cast<double>(count) / resident.size();
}

// A file of several durable steps: the helper thread syncs while it is
// written, the published bytes are exactly those written, and what is
// durable has left the page cache.
TEST(AtomicFileWriter, LargeFileIsSyncedWhileWritten) {
  const fs::path dir = TempPath("panconvert_atomic_large_test");
  fs::create_directories(dir);
  constexpr size_t kChunk = size_t{1} << 20;
  constexpr size_t kChunks = 80;  // two and a half 32 MiB steps
  Bytes expected;
  expected.reserve(kChunk * kChunks);
  {
    AtomicFileWriter writer(dir / "big.tar");
    Bytes chunk(kChunk);
    for (size_t i = 0; i < kChunks; ++i) {
      for (size_t j = 0; j < kChunk; ++j) {
        chunk[j] = static_cast<uint8_t>((i * 131 + j * 7) & 0xff);
      }
      writer.Write(chunk);
      expected.insert(expected.end(), chunk.begin(), chunk.end());
    }
    // The helper runs on its own; give it up to 20 s to reach a step.
    for (int wait = 0; wait < 2000 && writer.bytes_synced_early() == 0;
         ++wait) {
      ::usleep(10000);
    }
    EXPECT_GE(writer.bytes_synced_early(), uint64_t{32} << 20);
    EXPECT_LE(writer.bytes_synced_early(), writer.bytes_written());
    writer.Publish();
  }
  const double resident = ResidentFraction(dir / "big.tar");
  if (resident >= 0.0) {
    EXPECT_LT(resident, 0.05) << "published pages still cached";
  }
  EXPECT_EQ(ReadFileBytes(dir / "big.tar"), expected);
  {
    // Destroyed unpublished while the helper may be syncing: nothing left.
    AtomicFileWriter writer(dir / "abandoned.tar");
    const Bytes chunk(kChunk, 0x5a);
    for (size_t i = 0; i < 40; ++i) writer.Write(chunk);
  }
  EXPECT_FALSE(fs::exists(dir / "abandoned.tar"));
  EXPECT_EQ(
      std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace panconvert
