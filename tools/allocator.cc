#include "tools/allocator.h"

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <malloc.h>
#include <sys/mman.h>

namespace panconvert::tools {
namespace {

constexpr uintptr_t kHugePage = uintptr_t{2} << 20;
constexpr size_t kMmapThreshold = size_t{256} << 20;
constexpr size_t kTrimThreshold = size_t{512} << 20;
// The reserve must come from the heap (not a mapping of its own, which free()
// would unmap) and stay there when freed (not trimmed away).
static_assert(kHugePageReserve < kMmapThreshold &&
              kHugePageReserve < kTrimThreshold);

}  // namespace

bool SanitizerOwnsAllocator() {
#if defined(__SANITIZE_ADDRESS__)
  return true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
  return true;
#else
  return false;
#endif
#else
  return false;
#endif
}

AllocatorTuning TuneAllocator() {
  AllocatorTuning tuning;
  const char* defaults = std::getenv("PANCONVERT_MALLOC_DEFAULTS");
  if (SanitizerOwnsAllocator() ||
      (defaults != nullptr && std::strcmp(defaults, "1") == 0)) {
    return tuning;
  }
  // With glibc's defaults every buffer above a (dynamic) threshold is a
  // fresh mmap and the heap is trimmed, so a conversion spends about half
  // its CPU time in page faults (38k faults for 6 Hypersim samples against
  // 10.7k with these two settings).
  tuning.keeps_freed_memory =
      mallopt(M_MMAP_THRESHOLD, static_cast<int>(kMmapThreshold)) == 1 &&
      mallopt(M_TRIM_THRESHOLD, static_cast<int>(kTrimThreshold)) == 1;
  // Without both thresholds the reserve below would be a mapping of its own,
  // unmapped again by free(), and the advice would cover nothing.
  if (!tuning.keeps_freed_memory) return tuning;
  // Each thread's own arena would be a heap this advice does not cover.
  // Large buffers are a few per sample, and small blocks mostly come from
  // each thread's cache (tcache) without the arena's lock.
  mallopt(M_ARENA_MAX, 1);
  // The reserve is carved from the top of the main heap (below the mmap
  // threshold) and given back at once: the heap keeps it (below the trim
  // threshold) as its free top, advised, and later blocks come from there.
  // Pages fault in only when a buffer touches them.
  void* block = std::malloc(kHugePageReserve);
  if (block == nullptr) return tuning;
  const uintptr_t at = reinterpret_cast<uintptr_t>(block);
  const uintptr_t begin = (at + kHugePage - 1) & ~(kHugePage - 1);
  const uintptr_t end = (at + kHugePageReserve) & ~(kHugePage - 1);
  tuning.huge_pages_advised =
      end > begin &&
      madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE) == 0;
  std::free(block);
  return tuning;
}

}  // namespace panconvert::tools
