#include "tools/allocator.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>

namespace panconvert::tools {
namespace {

// The kernel's transparent huge page mode: "always", "madvise", "never", or
// "" when the kernel has no such setting.
std::string TransparentHugePageMode() {
  std::ifstream in("/sys/kernel/mm/transparent_hugepage/enabled");
  std::string line;
  std::getline(in, line);
  const size_t open = line.find('[');
  const size_t close = line.find(']');
  if (open == std::string::npos || close == std::string::npos) return "";
  return line.substr(open + 1, close - open - 1);
}

// The "THPeligible" field of the mapping that holds `address`
// (/proc/self/smaps), or -1 when not found.
int ThpEligible(const void* address) {
  const auto at = reinterpret_cast<uintptr_t>(address);
  std::ifstream in("/proc/self/smaps");
  std::string line;
  bool inside = false;
  while (std::getline(in, line)) {
    uintptr_t begin = 0;
    uintptr_t end = 0;
    char dash = 0;
    std::istringstream fields(line);
    if (fields >> std::hex >> begin >> dash >> end && dash == '-') {
      inside = begin <= at && at < end;
      continue;
    }
    if (inside && line.rfind("THPeligible:", 0) == 0) {
      return std::stoi(line.substr(12));
    }
  }
  return -1;
}

TEST(Allocator, DefaultsLeaveGlibcAlone) {
  setenv("PANCONVERT_MALLOC_DEFAULTS", "1", 1);
  const AllocatorTuning tuning = TuneAllocator();
  unsetenv("PANCONVERT_MALLOC_DEFAULTS");
  EXPECT_FALSE(tuning.keeps_freed_memory);
  EXPECT_FALSE(tuning.huge_pages_advised);
}

TEST(Allocator, LaterBuffersAreOnHugePageAdvisedHeap) {
  if (SanitizerOwnsAllocator())
    GTEST_SKIP() << "the sanitizer's allocator is not glibc's";
  const std::string mode = TransparentHugePageMode();
  const AllocatorTuning tuning = TuneAllocator();
  EXPECT_TRUE(tuning.keeps_freed_memory);
  if (mode != "madvise" && mode != "always") {
    GTEST_SKIP() << "transparent huge pages are '" << mode
                 << "' on this kernel (need madvise or always)";
  }
  EXPECT_TRUE(tuning.huge_pages_advised);
  // A buffer the size of a 960x540 flow field, as a conversion allocates
  // for every sample: from the advised heap, not a fresh mapping.
  const size_t size = 960 * 540 * 2 * sizeof(float);
  void* buffer = std::malloc(size);
  ASSERT_NE(buffer, nullptr);
  EXPECT_EQ(ThpEligible(static_cast<char*>(buffer) + size / 2), 1)
      << "the buffer's mapping is not eligible for huge pages";
  std::free(buffer);
}

}  // namespace
}  // namespace panconvert::tools
