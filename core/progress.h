#pragma once

// Progress of a long library loop (validation, inference, verification, pair
// selection, synthetic datasets, corpus planning), reported to whoever runs
// it: the loop calls a ProgressCallback after each item; the callback shows
// it and returns false to ask the loop to stop (Ctrl-C in the command line
// tool). A loop that is asked to stop finishes or skips the items in flight,
// removes its own temporary files and throws ProgressCancelled. Library code
// never looks at signals or terminals itself.

#include <atomic>
#include <cstdint>
#include <functional>
#include <mutex>
#include <stdexcept>
#include <string>

namespace panconvert {

struct ProgressUpdate {
  uint64_t done = 0;      // items finished (kept from an earlier run included)
  uint64_t total = 0;     // items planned; done == total at the end
  uint64_t rejected = 0;  // of `done`, items that failed or were rejected
};

// Returns false to stop the loop. Called serially (never concurrently).
using ProgressCallback = std::function<bool(const ProgressUpdate& update)>;

// Thrown by a loop whose ProgressCallback returned false; what() says how far
// it got ("12 of 40").
class ProgressCancelled : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Counts the finished items of a (possibly parallel) loop and reports them to
// a callback, serially. Reports 0 of `total` on construction. Once the
// callback has returned false, Stopped() is true: the loop skips the items
// it has not started and then calls ThrowIfStopped().
class ProgressCounter {
 public:
  ProgressCounter(ProgressCallback callback, uint64_t total);

  // `items` more finished, `rejected` of them rejected.
  void Advance(uint64_t items = 1, uint64_t rejected = 0);
  bool Stopped() const { return stopped_.load(std::memory_order_relaxed); }
  // Throws ProgressCancelled("N of M") when stopped.
  void ThrowIfStopped() const;

  uint64_t done() const;

 private:
  void Report();  // mutex_ held

  ProgressCallback callback_;
  mutable std::mutex mutex_;
  ProgressUpdate update_;
  std::atomic<bool> stopped_{false};
};

}  // namespace panconvert
