#pragma once

// Output folders belong to one run at a time and hold only what their own
// records list (docs/cli.md, "Output folders"). Every command that writes a
// folder (a dataset conversion, `build`, `infer --out`, `synth`) takes its
// lock first, and removes or replaces only files its own records name, plus
// its own temporary files (".NAME.tmp-PID"); anything else in the way is an
// error naming it.
//
// The lock is an open-file-description lock (fcntl F_OFD_SETLK) on
// DIR/.panconvert.lock: it belongs to the open file, so it goes when the
// process ends however it ends (a crashed or killed run never blocks the
// next), and unlike flock() it takes byte ranges: byte 0 is the folder
// (exclusive for a run, shared by the workers of a split build) and byte
// 1 + i is worker i of a split build, so two workers with the same index
// exclude each other in the same single file. An exclusive holder writes
// "pid N\nsince T\n" into the file for the message of the run it turns away
// and empties it when it releases the lock.

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace panconvert {

inline constexpr std::string_view kLockFileName = ".panconvert.lock";

// Another process holds the folder: "DIR is being written by another
// panconvert (pid N, since T)". The CLI exits 3.
class FolderLocked : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The folder holds something this run must not replace (another
// conversion's output without --force, or a file panconvert did not write).
// A usage error: the CLI exits 1.
class FolderConflict : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

class OutputFolderLock {
 public:
  enum class Mode {
    kExclusive,  // one run writes the folder
    kShared,     // workers of a split build write it side by side
  };

  // Creates `dir` when missing and locks it without waiting. Throws
  // FolderLocked when another process holds a conflicting lock, IoError when
  // the folder or the lock file cannot be created.
  OutputFolderLock(const std::filesystem::path& dir, Mode mode);
  ~OutputFolderLock();
  OutputFolderLock(OutputFolderLock&& other) noexcept;
  OutputFolderLock& operator=(OutputFolderLock&&) = delete;
  OutputFolderLock(const OutputFolderLock&) = delete;
  OutputFolderLock& operator=(const OutputFolderLock&) = delete;

  // Also locks worker slot `slot` exclusively (a shared lock's worker index):
  // FolderLocked "DIR is being written by another panconvert (worker I of a
  // split build)" when another process holds it.
  void LockWorkerSlot(uint64_t slot);

 private:
  std::filesystem::path dir_;
  int fd_ = -1;
  Mode mode_;
};

// ".NAME.tmp-DIGITS" (AtomicFileWriter's temporary name, TempPathFor) ->
// NAME; nullopt for every other name.
std::optional<std::string> TempFileTarget(std::string_view file_name);

// Throws FolderConflict: "PATH is in the way: panconvert did not write it
// (WHY); move it elsewhere and run again".
[[noreturn]] void ThrowForeignFile(const std::filesystem::path& path,
                                   const std::string& why);

// The fields of `held` and `asked` (JSON objects) that differ, as
// "prefix tartanair (asked: flyingchairs), format tar (asked: hdf5)"; empty
// when the objects are equal.
std::string DescribeDifference(const nlohmann::json& held,
                               const nlohmann::json& asked);

// ---------------------------------------------------------------------------
// `panconvert synth --out DIR`: the marker DIR/.panconvert-synth.json records
// the dataset, the options and every file synth wrote, so that a rerun
// recognises its own output and replaces only those files.

inline constexpr std::string_view kSynthMarkerName = ".panconvert-synth.json";

struct SynthMarker {
  std::string dataset;
  nlohmann::json options = nlohmann::json::object();
  std::vector<std::string> files;  // relative to DIR, '/' separated, sorted
};

// Generates a synthetic tree into `out` with `generate(staging)`, which
// writes the tree into the (new, empty) folder it is given: a hidden staging
// folder inside `out`, so that nothing in `out` is touched until the tree is
// complete. Then every generated file is moved into `out`. Refuses (throws
// FolderConflict, before generating) a non-empty `out` that holds no synth
// marker or one of another dataset, unless `force`; never replaces a file
// the previous marker does not list (FolderConflict naming it, even with
// `force`); removes the files the previous marker lists and this run did not
// write; writes the new marker last. `cancelled` is polled after
// generating (true: the staging folder is removed and nothing moves; returns
// false). Takes the folder's lock. Returns true when the tree was published.
bool PublishSynthTree(
    const std::filesystem::path& out,
    const SynthMarker& marker,
    bool force,
    const std::function<void(const std::filesystem::path& staging)>& generate,
    const std::function<bool()>& cancelled = {});

// The marker of `dir`, nullopt when it has none; FolderConflict when the file
// exists but is not a marker panconvert wrote.
std::optional<SynthMarker> ReadSynthMarker(const std::filesystem::path& dir);

}  // namespace panconvert
