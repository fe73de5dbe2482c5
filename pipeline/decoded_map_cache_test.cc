#include "pipeline/decoded_map_cache.h"

#include "formats/file_error.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <map>
#include <string>
#include <thread>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

// A decoder that counts its calls per path and fills the map with a value
// derived from the path, so that a wrong entry would be visible.
struct CountingDecoder {
  std::map<std::string, int> calls;
  cv::Mat operator()(const fs::path& path) {
    ++calls[path.string()];
    return cv::Mat(2, 3, CV_32FC1, cv::Scalar(path.string().size()));
  }
};

TEST(DecodedMapCache, DecodesEachPathOnceWhileItIsCached) {
  CountingDecoder counter;
  DecodedMapCache cache(2, [&](const fs::path& p) { return counter(p); });
  const cv::Mat first = cache.Get("a/depth.h5");
  const cv::Mat again = cache.Get("a/depth.h5");
  EXPECT_EQ(counter.calls["a/depth.h5"], 1);
  EXPECT_EQ(first.data, again.data);  // the same decoded buffer
  EXPECT_EQ(again.at<float>(1, 2), 10.0f);
  EXPECT_EQ(cache.hits(), 1u);
  EXPECT_EQ(cache.misses(), 1u);
}

TEST(DecodedMapCache, EvictsTheLeastRecentlyUsed) {
  CountingDecoder counter;
  DecodedMapCache cache(2, [&](const fs::path& p) { return counter(p); });
  cache.Get("a");
  cache.Get("b");
  cache.Get("a");  // a is now the most recent
  cache.Get("c");  // evicts b
  cache.Get("a");
  EXPECT_EQ(counter.calls["a"], 1);
  cache.Get("b");
  EXPECT_EQ(counter.calls["b"], 2);
  EXPECT_EQ(counter.calls["c"], 1);
}

TEST(DecodedMapCache, ErrorsReachTheCallerAndAreNotCached) {
  int calls = 0;
  DecodedMapCache cache(4, [&](const fs::path& p) -> cv::Mat {
    ++calls;
    throw FileError(p, "truncated HDF5");
  });
  for (int i = 0; i < 2; ++i) {
    try {
      cache.Get("bad.hdf5");
      FAIL() << "no error";
    } catch (const FileError& e) {
      EXPECT_EQ(e.path(), fs::path("bad.hdf5"));
    }
  }
  EXPECT_EQ(calls, 2);
}

TEST(DecodedMapCache, ConcurrentCallersShareOneDecode) {
  std::atomic<int> calls{0};
  DecodedMapCache cache(1, [&](const fs::path&) {
    ++calls;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    return cv::Mat(4, 4, CV_32FC1, cv::Scalar(7.0f));
  });
  std::vector<std::thread> threads;
  std::vector<float> seen(8, 0.0f);
  for (size_t i = 0; i < seen.size(); ++i) {
    threads.emplace_back(
        [&, i] { seen[i] = cache.Get("shared.hdf5").at<float>(3, 3); });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(calls.load(), 1);
  for (float v : seen) EXPECT_EQ(v, 7.0f);
}

TEST(DecodedMapCache, RejectsZeroCapacityAndNoDecoder) {
  EXPECT_THROW(DecodedMapCache(0, [](const fs::path&) { return cv::Mat(); }),
               std::invalid_argument);
  EXPECT_THROW(DecodedMapCache(1, nullptr), std::invalid_argument);
}

}  // namespace
}  // namespace panconvert
