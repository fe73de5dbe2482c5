#include "pipeline/output_folder.h"

#include "formats/binary_io.h"
#include "formats/tar.h"
#include "pipeline/folder_test_util.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <unistd.h>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

fs::path TestDir(const std::string& name) {
  const fs::path dir =
      fs::temp_directory_path() /
      ("panconvert_output_folder_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  return dir;
}

std::string ReadText(const fs::path& path) {
  const Bytes bytes = ReadFileBytes(path);
  return std::string(bytes.begin(), bytes.end());
}

using testing::MessageOf;
using testing::WriteText;

// Open file description locks conflict within one process too, so a second
// lock object stands for a second run.
TEST(OutputFolderLock, SecondExclusiveRunIsTurnedAwayNamingTheFirst) {
  const fs::path dir = TestDir("exclusive");
  {
    const OutputFolderLock first(dir, OutputFolderLock::Mode::kExclusive);
    EXPECT_TRUE(fs::is_directory(dir));
    EXPECT_NE(
        ReadText(dir / kLockFileName).find("pid " + std::to_string(::getpid())),
        std::string::npos);
    const std::string message = MessageOf([&] {
      OutputFolderLock second(dir, OutputFolderLock::Mode::kExclusive);
    });
    EXPECT_EQ(message.rfind(dir.string() +
                                " is being written by another panconvert "
                                "(pid " +
                                std::to_string(::getpid()) + ", since ",
                            0),
              0u)
        << message;
    EXPECT_THROW(OutputFolderLock(dir, OutputFolderLock::Mode::kShared),
                 FolderLocked);
  }
  // Released with the object (and with the process, whatever ends it); the
  // lock file is left empty so it never differs between runs.
  EXPECT_EQ(ReadText(dir / kLockFileName), "");
  EXPECT_NO_THROW(OutputFolderLock(dir, OutputFolderLock::Mode::kExclusive));
  fs::remove_all(dir);
}

TEST(OutputFolderLock, WorkersShareTheFolderButNotTheirSlot) {
  const fs::path dir = TestDir("shared");
  OutputFolderLock worker0(dir, OutputFolderLock::Mode::kShared);
  OutputFolderLock worker1(dir, OutputFolderLock::Mode::kShared);
  worker0.LockWorkerSlot(0);
  worker1.LockWorkerSlot(1);
  OutputFolderLock again(dir, OutputFolderLock::Mode::kShared);
  const std::string slot = MessageOf([&] { again.LockWorkerSlot(1); });
  EXPECT_NE(slot.find("worker 1 of a split build"), std::string::npos) << slot;
  const std::string whole = MessageOf(
      [&] { OutputFolderLock run(dir, OutputFolderLock::Mode::kExclusive); });
  EXPECT_NE(whole.find("being written by another panconvert (workers of a "
                       "split build)"),
            std::string::npos)
      << whole;
  fs::remove_all(dir);
}

TEST(OutputFolderLock, StaleTextOfAKilledRunIsReplaced) {
  const fs::path dir = TestDir("stale");
  WriteText(dir / kLockFileName, "pid 1\nsince 2000-01-01T00:00:00Z\n");
  const OutputFolderLock lock(dir, OutputFolderLock::Mode::kExclusive);
  EXPECT_EQ(ReadText(dir / kLockFileName).find("pid 1\n"), std::string::npos);
  fs::remove_all(dir);
}

TEST(OutputFolder, TempFileTargetIsTheExactPattern) {
  EXPECT_EQ(TempFileTarget(".tiny-000001.tar.tmp-123"), "tiny-000001.tar");
  EXPECT_EQ(TempFileTarget(".index.json.tmp-9"), "index.json");
  EXPECT_EQ(TempFileTarget(".index.json.tmp-9x"), std::nullopt);
  EXPECT_EQ(TempFileTarget(".index.json.tmp-"), std::nullopt);
  EXPECT_EQ(TempFileTarget("index.json.tmp-9"), std::nullopt);
  EXPECT_EQ(TempFileTarget(".tmp-9"), std::nullopt);
  EXPECT_EQ(TempFileTarget("notes.txt"), std::nullopt);
}

TEST(OutputFolder, DescribeDifferenceNamesHeldAndAsked) {
  const nlohmann::json held = {{"prefix", "tartanair"}, {"format", "tar"}};
  const nlohmann::json asked = {{"prefix", "kubric"}, {"format", "tar"}};
  EXPECT_EQ(DescribeDifference(held, asked),
            "prefix tartanair (asked: kubric)");
  EXPECT_EQ(DescribeDifference(held, held), "");
  EXPECT_EQ(DescribeDifference(held, {{"prefix", "tartanair"}}),
            "format tar (asked: none)");
}

// A generator writing `files` (relative path -> content) into its folder.
std::function<void(const fs::path&)> Generator(
    std::map<std::string, std::string> files) {
  return [files](const fs::path& root) {
    for (const auto& [name, text] : files) WriteText(root / name, text);
  };
}

SynthMarker Marker(const std::string& dataset) {
  SynthMarker marker;
  marker.dataset = dataset;
  marker.options = {{"seed", 1}};
  return marker;
}

TEST(PublishSynthTree, WritesTheTreeAndRecognisesItsOwnOutput) {
  const fs::path dir = TestDir("synth_own");
  ASSERT_TRUE(PublishSynthTree(
      dir,
      Marker("alpha"),
      false,
      Generator({{"a/1.txt", "one"}, {"a/2.txt", "two"}, {"b.txt", "b"}})));
  EXPECT_EQ(ReadText(dir / "a/1.txt"), "one");
  const auto marker = ReadSynthMarker(dir);
  ASSERT_TRUE(marker);
  EXPECT_EQ(marker->dataset, "alpha");
  EXPECT_EQ(marker->files,
            (std::vector<std::string>{"a/1.txt", "a/2.txt", "b.txt"}));
  // Rerun with fewer files: the ones it no longer writes go, the rest are
  // replaced; no staging folder stays behind.
  ASSERT_TRUE(PublishSynthTree(
      dir, Marker("alpha"), false, Generator({{"a/1.txt", "uno"}})));
  EXPECT_EQ(ReadText(dir / "a/1.txt"), "uno");
  EXPECT_FALSE(fs::exists(dir / "a/2.txt"));
  EXPECT_FALSE(fs::exists(dir / "b.txt"));
  for (const auto& entry : fs::directory_iterator(dir)) {
    EXPECT_FALSE(TempFileTarget(entry.path().filename().string()))
        << entry.path();
  }
  // Another dataset: refused naming both, unless forced.
  const std::string other = MessageOf([&] {
    PublishSynthTree(dir, Marker("beta"), false, Generator({{"x", "x"}}));
  });
  EXPECT_NE(other.find("holds a synthetic alpha (asked: beta)"),
            std::string::npos)
      << other;
  EXPECT_FALSE(fs::exists(dir / "x"));
  ASSERT_TRUE(
      PublishSynthTree(dir, Marker("beta"), true, Generator({{"x", "x"}})));
  EXPECT_FALSE(fs::exists(dir / "a/1.txt"));  // alpha's, listed: replaced
  EXPECT_EQ(ReadSynthMarker(dir)->dataset, "beta");
  fs::remove_all(dir);
}

TEST(PublishSynthTree, NeverReplacesFilesItDidNotWrite) {
  const fs::path dir = TestDir("synth_foreign");
  WriteText(dir / "notes.txt", "mine");
  const std::string refused = MessageOf([&] {
    PublishSynthTree(dir, Marker("alpha"), false, Generator({{"a", "a"}}));
  });
  EXPECT_NE(refused.find("is not empty"), std::string::npos) << refused;
  EXPECT_FALSE(fs::exists(dir / "a"));
  // --force writes beside the user's files...
  ASSERT_TRUE(
      PublishSynthTree(dir, Marker("alpha"), true, Generator({{"a", "a"}})));
  EXPECT_EQ(ReadText(dir / "notes.txt"), "mine");
  EXPECT_EQ(ReadText(dir / "a"), "a");
  // ... but never over them, and then moves nothing at all.
  const std::string in_the_way = MessageOf([&] {
    PublishSynthTree(dir,
                     Marker("alpha"),
                     true,
                     Generator({{"a", "a2"}, {"notes.txt", "synthetic"}}));
  });
  EXPECT_NE(in_the_way.find((dir / "notes.txt").string() + " is in the way"),
            std::string::npos)
      << in_the_way;
  EXPECT_EQ(ReadText(dir / "notes.txt"), "mine");
  EXPECT_EQ(ReadText(dir / "a"), "a");
  // A marker panconvert did not write is foreign too.
  WriteText(dir / kSynthMarkerName, "{}");
  EXPECT_THROW(ReadSynthMarker(dir), FolderConflict);
  fs::remove_all(dir);
}

TEST(PublishSynthTree, CancelledAfterGeneratingMovesNothing) {
  const fs::path dir = TestDir("synth_cancel");
  EXPECT_FALSE(PublishSynthTree(
      dir, Marker("alpha"), false, Generator({{"a", "a"}}), [] {
        return true;
      }));
  EXPECT_FALSE(fs::exists(dir / "a"));
  EXPECT_FALSE(ReadSynthMarker(dir));
  for (const auto& entry : fs::directory_iterator(dir)) {
    EXPECT_EQ(entry.path().filename(), fs::path(kLockFileName));
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace panconvert
