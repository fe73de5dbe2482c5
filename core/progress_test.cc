#include "core/progress.h"

#include <gtest/gtest.h>
#include <tbb/parallel_for.h>

#include <vector>

namespace panconvert {
namespace {

TEST(ProgressCounter, ReportsZeroThenEveryItemSeriallyEndingAtTotal) {
  std::vector<ProgressUpdate> seen;
  int in_callback = 0;
  bool overlapped = false;
  {
    ProgressCounter counter(
        [&](const ProgressUpdate& u) {
          overlapped = overlapped || ++in_callback > 1;
          seen.push_back(u);
          --in_callback;
          return true;
        },
        100);
    tbb::parallel_for(0, 100, [&](int i) { counter.Advance(1, i % 10 == 0); });
    EXPECT_FALSE(counter.Stopped());
    EXPECT_NO_THROW(counter.ThrowIfStopped());
  }
  EXPECT_FALSE(overlapped);
  ASSERT_EQ(seen.size(), 101u);
  EXPECT_EQ(seen.front().done, 0u);
  EXPECT_EQ(seen.back().done, 100u);
  EXPECT_EQ(seen.back().total, 100u);
  EXPECT_EQ(seen.back().rejected, 10u);
  for (size_t i = 1; i < seen.size(); ++i)
    EXPECT_EQ(seen[i].done, seen[i - 1].done + 1);
}

TEST(ProgressCounter, StopsOnceTheCallbackSaysSoAndThrowsHowFar) {
  ProgressCounter counter([](const ProgressUpdate& u) { return u.done < 3; },
                          10);
  for (int i = 0; i < 10 && !counter.Stopped(); ++i) counter.Advance();
  EXPECT_TRUE(counter.Stopped());
  EXPECT_EQ(counter.done(), 3u);
  try {
    counter.ThrowIfStopped();
    FAIL() << "no ProgressCancelled";
  } catch (const ProgressCancelled& e) {
    EXPECT_STREQ(e.what(), "3 of 10");
  }
}

TEST(ProgressCounter, WithoutCallbackOnlyCounts) {
  ProgressCounter counter(ProgressCallback(), 2);
  counter.Advance(2);
  EXPECT_EQ(counter.done(), 2u);
  EXPECT_FALSE(counter.Stopped());
}

}  // namespace
}  // namespace panconvert
