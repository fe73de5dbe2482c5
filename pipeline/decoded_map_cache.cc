#include "pipeline/decoded_map_cache.h"

#include <exception>
#include <optional>
#include <stdexcept>
#include <utility>

namespace panconvert {

DecodedMapCache::DecodedMapCache(size_t capacity, Decoder decode)
    : capacity_(capacity), decode_(std::move(decode)) {
  if (capacity_ == 0) {
    throw std::invalid_argument("DecodedMapCache: capacity must be >= 1");
  }
  if (!decode_) throw std::invalid_argument("DecodedMapCache: no decoder");
}

cv::Mat DecodedMapCache::Get(const std::filesystem::path& path) {
  const std::string key = path.string();
  std::optional<std::promise<cv::Mat>> decode_here;
  std::shared_future<cv::Mat> value;
  uint64_t id = 0;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    const auto it = entries_.find(key);
    if (it != entries_.end()) {
      ++hits_;
      lru_.splice(lru_.begin(), lru_, it->second.age);
      value = it->second.value;
    } else {
      ++misses_;
      decode_here.emplace();
      value = decode_here->get_future().share();
      id = ++next_id_;
      lru_.push_front(key);
      entries_[key] = Entry{value, lru_.begin(), id};
      while (entries_.size() > capacity_) {
        // An evicted entry still being decoded stays valid for its waiters:
        // they hold the future.
        entries_.erase(lru_.back());
        lru_.pop_back();
      }
    }
  }
  // Another caller decodes it: wait (rethrows its error).
  if (!decode_here) return value.get();
  try {
    cv::Mat decoded = decode_(path);
    decode_here->set_value(decoded);
    return decoded;
  } catch (...) {
    decode_here->set_exception(std::current_exception());
    // Errors are not cached: the next caller tries again (and fails again,
    // naming the file, for its own sample).
    std::lock_guard<std::mutex> lock(mutex_);
    const auto it = entries_.find(key);
    if (it != entries_.end() && it->second.id == id) {
      lru_.erase(it->second.age);
      entries_.erase(it);
    }
    throw;
  }
}

size_t DecodedMapCache::hits() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return hits_;
}

size_t DecodedMapCache::misses() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return misses_;
}

}  // namespace panconvert
