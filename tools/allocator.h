#pragma once

#include <cstddef>

// The process's allocator settings for conversions (docs/benchmarks.md
// measures what they change). Called once, first thing in main(), before
// any thread exists.

namespace panconvert::tools {

struct AllocatorTuning {
  // Freed blocks stay in the heap instead of going back to the kernel.
  bool keeps_freed_memory = false;
  // The heap's first kHugePageReserve bytes are advised for transparent
  // huge pages (madvise(MADV_HUGEPAGE)); false when the kernel refuses or
  // under a sanitizer (its allocator is not glibc's).
  bool huge_pages_advised = false;
};

// Bytes of heap reserved (address space only; nothing is touched) and
// advised for huge pages.
inline constexpr size_t kHugePageReserve = size_t{192} << 20;

// Whether this build's malloc is a sanitizer's (AddressSanitizer replaces
// glibc's allocator, and mallopt / the heap advice mean nothing there).
bool SanitizerOwnsAllocator();

// Tunes glibc malloc for a conversion's few-megabyte buffers (source bytes,
// decoded maps, flow, shard members), allocated and freed for every sample:
//  - no mmap below 256 MiB and no heap trimming below 512 MiB free, so freed
//    buffers are reused rather than given fresh pages;
//  - one arena for every thread, and its heap's first kHugePageReserve bytes
//    on 2 MiB pages, so that buffers fault in 2 MiB at a time and the
//    kernel's copies into and out of them (read(), write()) miss the TLB far
//    less often.
// PANCONVERT_MALLOC_DEFAULTS=1 in the environment leaves glibc's defaults
// (for A/B measurements).
AllocatorTuning TuneAllocator();

}  // namespace panconvert::tools
