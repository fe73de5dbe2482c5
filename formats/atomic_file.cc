#include "formats/atomic_file.h"

#include <cerrno>
#include <condition_variable>
#include <cstring>
#include <fcntl.h>
#include <mutex>
#include <stdexcept>
#include <string>
#include <system_error>
#include <thread>
#include <unistd.h>

namespace panconvert {
namespace fs = std::filesystem;

namespace {

std::string ErrnoText() { return std::strerror(errno); }

}  // namespace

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
