#pragma once

// SHA-256 (FIPS 180-4), streaming, portable C++ (no external code, no
// OpenSSL). Used for shard checksums and for seeding the project's random
// generator (core/random.h).
//
//   Sha256 hasher;
//   hasher.Update(bytes, size);  // any number of times, any chunk sizes
//   Sha256Digest digest = hasher.Finish();
//
// Chunked updates give the same digest as one update of the concatenation.

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

namespace panconvert {

using Sha256Digest = std::array<uint8_t, 32>;

class Sha256 {
 public:
  Sha256();

  // Appends `size` bytes at `data` (data may be null when size is 0).
  void Update(const void* data, size_t size);
  void Update(std::string_view bytes) { Update(bytes.data(), bytes.size()); }

  // Pads the message, returns its digest (big-endian words, as FIPS 180-4
  // prints them) and resets the hasher to the empty message, so it can be
  // reused for the next one.
  Sha256Digest Finish();

  // Resets to the empty message.
  void Reset();

 private:
  void Compress(const uint8_t* blocks, size_t num_blocks);

  std::array<uint32_t, 8> state_;
  std::array<uint8_t, 64> buffer_{};
  size_t buffered_ = 0;       // bytes in buffer_, < 64
  uint64_t total_bytes_ = 0;  // message length so far
};

// Lowercase hexadecimal of a digest (64 characters).
std::string Sha256DigestHex(const Sha256Digest& digest);

// Lowercase hexadecimal SHA-256 of `bytes`.
std::string Sha256Hex(std::string_view bytes);

namespace internal {
// Tests only: use the SHA extensions (when the processor has them) or the
// portable code; returns whether the extensions are now in use.
bool UseShaExtensionsForTesting(bool use);
}  // namespace internal

}  // namespace panconvert
