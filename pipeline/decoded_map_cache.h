#pragma once

// A small, bounded cache of decoded ground-truth maps, keyed by file path.
//
// Posed datasets decode the same depth file for several samples in a row:
// both directions of a pair (a -> b, then b -> a) and neighbouring pairs of a
// trajectory share frames, and the shard plan keeps them adjacent. Workers
// convert neighbouring samples, so a cache of a few entries decodes most files
// once. The capacity bounds memory (a 1024x768 float32 depth map is 3 MB),
// whatever the dataset's size.

#include <opencv2/core.hpp>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <future>
#include <list>
#include <map>
#include <mutex>
#include <string>

namespace panconvert {

class DecodedMapCache {
 public:
  using Decoder = std::function<cv::Mat(const std::filesystem::path&)>;

  // Keeps at most `capacity` (>= 1) decoded maps; `decode` reads one file and
  // throws (FileError) when it cannot.
  DecodedMapCache(size_t capacity, Decoder decode);

  // The decoded map of `path`: from the cache, or decoded now (once, also when
  // several workers ask at the same time). A decoding error is rethrown to
  // every caller waiting for it and is not cached. The returned matrix shares
  // the cached data: read it, do not write to it.
  cv::Mat Get(const std::filesystem::path& path);

  size_t hits() const;
  size_t misses() const;

 private:
  struct Entry {
    std::shared_future<cv::Mat> value;
    std::list<std::string>::iterator age;  // position in lru_
    uint64_t id = 0;                       // which decode filled it
  };

  const size_t capacity_;
  const Decoder decode_;
  mutable std::mutex mutex_;
  std::map<std::string, Entry> entries_;
  std::list<std::string> lru_;  // most recently used first
  size_t hits_ = 0;
  size_t misses_ = 0;
  uint64_t next_id_ = 0;
};

}  // namespace panconvert
