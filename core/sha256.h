#pragma once

// SHA-256 (FIPS 180-4), streaming, computed by OpenSSL's EVP interface
// (which picks the processor's SHA extensions where it has them). Used for
// shard checksums and for seeding the project's random generator
// (core/random.h).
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

// OpenSSL's EVP_MD_CTX, declared here so that users need no OpenSSL header.
struct evp_md_ctx_st;

namespace panconvert {

using Sha256Digest = std::array<uint8_t, 32>;

class Sha256 {
 public:
  Sha256();
  ~Sha256();
  // A copy continues from the same message so far.
  Sha256(const Sha256& other);
  Sha256& operator=(const Sha256& other);
  // A moved-from hasher may only be assigned to or destroyed.
  Sha256(Sha256&& other) noexcept;
  Sha256& operator=(Sha256&& other) noexcept;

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
  evp_md_ctx_st* context_;  // OpenSSL's EVP_MD_CTX, owned
};

// Lowercase hexadecimal of a digest (64 characters).
std::string Sha256DigestHex(const Sha256Digest& digest);

// Lowercase hexadecimal SHA-256 of `bytes`.
std::string Sha256Hex(std::string_view bytes);

}  // namespace panconvert
