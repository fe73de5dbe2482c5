#include "core/progress.h"

#include <utility>

namespace panconvert {

ProgressCounter::ProgressCounter(ProgressCallback callback, uint64_t total)
    : callback_(std::move(callback)) {
  update_.total = total;
  const std::lock_guard<std::mutex> lock(mutex_);
  Report();
}

void ProgressCounter::Advance(uint64_t items, uint64_t rejected) {
  const std::lock_guard<std::mutex> lock(mutex_);
  update_.done += items;
  update_.rejected += rejected;
  Report();
}

void ProgressCounter::Report() {
  if (callback_ && !callback_(update_)) {
    stopped_.store(true, std::memory_order_relaxed);
  }
}

uint64_t ProgressCounter::done() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return update_.done;
}

void ProgressCounter::ThrowIfStopped() const {
  if (!Stopped()) return;
  const std::lock_guard<std::mutex> lock(mutex_);
  throw ProgressCancelled(std::to_string(update_.done) + " of " +
                          std::to_string(update_.total));
}

}  // namespace panconvert
