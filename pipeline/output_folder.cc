#include "pipeline/output_folder.h"

#include "formats/atomic_file.h"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <ctime>
#include <fcntl.h>
#include <set>
#include <system_error>
#include <unistd.h>
#include <utility>

namespace panconvert {
namespace fs = std::filesystem;

namespace {

std::string ErrnoText() { return std::strerror(errno); }

// Locks bytes [start, start + 1) of `fd` without waiting; false when another
// open file description holds a conflicting lock.
bool TryLockByte(int fd, uint64_t start, bool exclusive) {
  struct flock lock = {};
  lock.l_type = exclusive ? F_WRLCK : F_RDLCK;
  lock.l_whence = SEEK_SET;
  lock.l_start = static_cast<off_t>(start);
  lock.l_len = 1;
  if (::fcntl(fd, F_OFD_SETLK, &lock) == 0) return true;
  if (errno == EAGAIN || errno == EACCES) return false;
  throw std::system_error(errno, std::generic_category(), "fcntl");
}

std::string LockHolderText(int fd) {
  char buffer[256] = {};
  const ssize_t n = ::pread(fd, buffer, sizeof(buffer) - 1, 0);
  if (n <= 0) return {};
  // "pid N\nsince T\n" -> "pid N, since T"
  std::string text(buffer, static_cast<size_t>(n));
  const size_t pid = text.find("pid ");
  const size_t since = text.find("since ");
  if (pid != 0 || since == std::string::npos) return {};
  std::string result = text.substr(0, text.find('\n'));
  std::string when = text.substr(since);
  when = when.substr(0, when.find('\n'));
  return result + ", " + when;
}

std::string NowText() {
  const std::time_t now = std::time(nullptr);
  std::tm utc = {};
  gmtime_r(&now, &utc);
  char buffer[32];
  std::strftime(buffer, sizeof(buffer), "%Y-%m-%dT%H:%M:%SZ", &utc);
  return buffer;
}

}  // namespace

OutputFolderLock::OutputFolderLock(const fs::path& dir, Mode mode)
    : dir_(dir), mode_(mode) {
  std::error_code error;
  fs::create_directories(dir, error);
  if (error || !fs::is_directory(dir)) {
    throw IoError(dir,
                  "cannot create the output folder: " +
                      (error ? error.message() : "not a folder"));
  }
  const fs::path path = dir / kLockFileName;
  // O_NOFOLLOW: a planted link must not make the lock truncate another file.
  fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0644);
  if (fd_ < 0) throw IoError(path, "cannot open the lock file: " + ErrnoText());
  const bool exclusive = mode == Mode::kExclusive;
  bool locked = false;
  try {
    locked = TryLockByte(fd_, 0, exclusive);
  } catch (const std::system_error& e) {
    ::close(fd_);
    throw IoError(path, std::string("cannot lock: ") + e.what());
  }
  if (!locked) {
    std::string holder = LockHolderText(fd_);
    if (holder.empty()) holder = "workers of a split build";
    ::close(fd_);
    throw FolderLocked(dir.string() +
                       " is being written by another panconvert (" + holder +
                       ")");
  }
  // Whatever text the file holds is stale now (its writer is gone); the
  // exclusive holder says who it is. A failed write only loses the message.
  if (::ftruncate(fd_, 0) == 0 && exclusive) {
    const std::string text =
        "pid " + std::to_string(::getpid()) + "\nsince " + NowText() + "\n";
    [[maybe_unused]] const ssize_t n =
        ::pwrite(fd_, text.data(), text.size(), 0);
  }
}

OutputFolderLock::OutputFolderLock(OutputFolderLock&& other) noexcept
    : dir_(std::move(other.dir_)),
      fd_(std::exchange(other.fd_, -1)),
      mode_(other.mode_) {}

OutputFolderLock::~OutputFolderLock() {
  if (fd_ < 0) return;
  if (mode_ == Mode::kExclusive) {
    [[maybe_unused]] const int ignored = ::ftruncate(fd_, 0);
  }
  ::close(fd_);  // releases every lock of this open file description
}

void OutputFolderLock::LockWorkerSlot(uint64_t slot) {
  bool locked = false;
  try {
    locked = TryLockByte(fd_, 1 + slot, true);
  } catch (const std::system_error& e) {
    throw IoError(dir_ / kLockFileName,
                  std::string("cannot lock: ") + e.what());
  }
  if (!locked) {
    throw FolderLocked(dir_.string() +
                       " is being written by another panconvert (worker " +
                       std::to_string(slot) + " of a split build)");
  }
}

std::optional<std::string> TempFileTarget(std::string_view name) {
  const size_t marker = name.rfind(".tmp-");
  if (name.size() < 2 || name.front() != '.' || marker == std::string::npos ||
      marker < 2 || marker + 5 >= name.size()) {
    return std::nullopt;
  }
  for (size_t i = marker + 5; i < name.size(); ++i) {
    if (name[i] < '0' || name[i] > '9') return std::nullopt;
  }
  return std::string(name.substr(1, marker - 1));
}

void ThrowForeignFile(const fs::path& path, const std::string& why) {
  throw FolderConflict(path.string() +
                       " is in the way: panconvert did not write it (" + why +
                       "); move it elsewhere and run again");
}

std::string DescribeDifference(const nlohmann::json& held,
                               const nlohmann::json& asked) {
  std::set<std::string> keys;
  for (const auto& [key, value] : held.items()) keys.insert(key);
  for (const auto& [key, value] : asked.items()) keys.insert(key);
  const auto text = [](const nlohmann::json& object, const std::string& key) {
    if (!object.contains(key)) return std::string("none");
    const nlohmann::json& value = object.at(key);
    return value.is_string() ? value.get<std::string>() : value.dump();
  };
  std::string out;
  for (const std::string& key : keys) {
    if (held.value(key, nlohmann::json()) == asked.value(key, nlohmann::json()))
      continue;
    out += (out.empty() ? "" : ", ") + key + " " + text(held, key) +
           " (asked: " + text(asked, key) + ")";
  }
  return out;
}

// ---------------------------------------------------------------------------
// synth

namespace {

constexpr int kSynthMarkerVersion = 1;
constexpr std::string_view kStagingName = "panconvert-synth-staging";

bool IsOwnBookkeeping(const std::string& name) {
  const auto target = TempFileTarget(name);
  return name == kLockFileName || name == kSynthMarkerName ||
         (target && (*target == kStagingName || *target == kSynthMarkerName));
}

// Removes the staging folder however PublishSynthTree ends.
struct StagingFolder {
  fs::path path;
  ~StagingFolder() {
    std::error_code ignored;
    fs::remove_all(path, ignored);
  }
};

void WriteSynthMarker(const fs::path& dir, const SynthMarker& marker) {
  const nlohmann::json doc = {{"synth_marker_version", kSynthMarkerVersion},
                              {"dataset", marker.dataset},
                              {"options", marker.options},
                              {"files", marker.files}};
  WriteFileAtomically(dir / kSynthMarkerName, AsBytes(doc.dump(1) + "\n"));
}

// Every file (and symbolic link) under `root`, relative, '/' separated,
// sorted.
std::vector<std::string> ListTree(const fs::path& root) {
  std::vector<std::string> files;
  for (const auto& entry : fs::recursive_directory_iterator(root)) {
    if (entry.is_directory() && !entry.is_symlink()) continue;
    files.push_back(entry.path().lexically_relative(root).generic_string());
  }
  std::sort(files.begin(), files.end());
  return files;
}

}  // namespace

std::optional<SynthMarker> ReadSynthMarker(const fs::path& dir) {
  const fs::path path = dir / kSynthMarkerName;
  std::error_code error;
  if (!fs::exists(fs::symlink_status(path, error))) return std::nullopt;
  try {
    const Bytes bytes = ReadFileBytes(path);
    const nlohmann::json doc =
        nlohmann::json::parse(std::string(bytes.begin(), bytes.end()));
    SynthMarker marker;
    if (doc.at("synth_marker_version") != kSynthMarkerVersion) {
      throw std::invalid_argument("unknown synth_marker_version");
    }
    marker.dataset = doc.at("dataset").get<std::string>();
    marker.options = doc.at("options");
    marker.files = doc.at("files").get<std::vector<std::string>>();
    return marker;
  } catch (const std::exception& e) {
    ThrowForeignFile(path, std::string("not a synth marker: ") + e.what());
  }
}

bool PublishSynthTree(const fs::path& out,
                      const SynthMarker& marker,
                      bool force,
                      const std::function<void(const fs::path&)>& generate,
                      const std::function<bool()>& cancelled) {
  const OutputFolderLock lock(out, OutputFolderLock::Mode::kExclusive);
  const std::optional<SynthMarker> previous = ReadSynthMarker(out);
  bool empty = true;
  for (const auto& entry : fs::directory_iterator(out)) {
    const std::string name = entry.path().filename().string();
    if (TempFileTarget(name) == std::string(kStagingName)) {
      fs::remove_all(entry.path());  // a killed run's staging folder
    } else if (!IsOwnBookkeeping(name)) {
      empty = false;
    }
  }
  if (!empty && !previous && !force) {
    throw FolderConflict(
        out.string() +
        " is not empty and holds no output of panconvert synth (no " +
        std::string(kSynthMarkerName) +
        "); use an empty folder, or --force to write the synthetic files "
        "beside what it holds (none of them is replaced)");
  }
  if (previous && previous->dataset != marker.dataset && !force) {
    throw FolderConflict(out.string() + " holds a synthetic " +
                         previous->dataset + " (asked: " + marker.dataset +
                         "); use another --out, or --force to replace it");
  }
  const std::set<std::string> ours =
      previous ? std::set<std::string>(previous->files.begin(),
                                       previous->files.end())
               : std::set<std::string>();
  StagingFolder staging{out / ("." + std::string(kStagingName) + ".tmp-" +
                               std::to_string(::getpid()))};
  fs::create_directories(staging.path);
  generate(staging.path);
  if (cancelled && cancelled()) return false;

  SynthMarker written = marker;
  written.files = ListTree(staging.path);
  for (const std::string& file : written.files) {
    std::error_code error;
    const fs::path target = out / file;
    if (fs::exists(fs::symlink_status(target, error)) && !ours.count(file)) {
      ThrowForeignFile(target, "the synth marker does not list it");
    }
  }
  // The marker lists every file that may be in place before any moves, so
  // a run killed while moving leaves nothing the next run would not own.
  SynthMarker during = written;
  during.files.insert(during.files.end(), ours.begin(), ours.end());
  std::sort(during.files.begin(), during.files.end());
  during.files.erase(std::unique(during.files.begin(), during.files.end()),
                     during.files.end());
  WriteSynthMarker(out, during);
  for (const std::string& file : written.files) {
    const fs::path target = out / file;
    fs::create_directories(target.parent_path());
    fs::rename(staging.path / file, target);
  }
  const std::set<std::string> now(written.files.begin(), written.files.end());
  for (const std::string& file : ours) {
    if (!now.count(file)) RemoveFileDurably(out / file);
  }
  WriteSynthMarker(out, written);
  return true;
}

}  // namespace panconvert
