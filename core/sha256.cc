#include "core/sha256.h"

#include <openssl/evp.h>
#include <stdexcept>
#include <string>
#include <utility>

namespace panconvert {
namespace {

// OpenSSL fails here only without memory or without a SHA-256
// implementation (a broken installation): nothing a caller can handle.
void CheckOpenSsl(int status, const char* what) {
  if (status != 1) {
    throw std::runtime_error(std::string("SHA-256: OpenSSL ") + what +
                             " failed");
  }
}

EVP_MD_CTX* NewContext() {
  EVP_MD_CTX* context = EVP_MD_CTX_new();
  if (context == nullptr) throw std::bad_alloc();
  return context;
}

}  // namespace

Sha256::Sha256() : context_(NewContext()) { Reset(); }

Sha256::~Sha256() { EVP_MD_CTX_free(context_); }

Sha256::Sha256(const Sha256& other) : context_(NewContext()) {
  CheckOpenSsl(EVP_MD_CTX_copy_ex(context_, other.context_), "copy");
}

Sha256& Sha256::operator=(const Sha256& other) {
  if (this != &other) {
    CheckOpenSsl(EVP_MD_CTX_copy_ex(context_, other.context_), "copy");
  }
  return *this;
}

Sha256::Sha256(Sha256&& other) noexcept
    : context_(std::exchange(other.context_, nullptr)) {}

Sha256& Sha256::operator=(Sha256&& other) noexcept {
  std::swap(context_, other.context_);
  return *this;
}

void Sha256::Reset() {
  CheckOpenSsl(EVP_DigestInit_ex(context_, EVP_sha256(), nullptr), "init");
}

void Sha256::Update(const void* data, size_t size) {
  if (size == 0) return;
  CheckOpenSsl(EVP_DigestUpdate(context_, data, size), "update");
}

Sha256Digest Sha256::Finish() {
  Sha256Digest digest;
  unsigned int size = 0;
  CheckOpenSsl(EVP_DigestFinal_ex(context_, digest.data(), &size), "final");
  if (size != digest.size()) {
    throw std::runtime_error("SHA-256: OpenSSL returned a digest of " +
                             std::to_string(size) + " bytes");
  }
  Reset();
  return digest;
}

std::string Sha256DigestHex(const Sha256Digest& digest) {
  static constexpr char kHex[] = "0123456789abcdef";
  std::string hex(2 * digest.size(), '0');
  for (size_t i = 0; i < digest.size(); ++i) {
    hex[2 * i] = kHex[digest[i] >> 4];
    hex[2 * i + 1] = kHex[digest[i] & 0xf];
  }
  return hex;
}

std::string Sha256Hex(std::string_view bytes) {
  Sha256 hasher;
  hasher.Update(bytes);
  return Sha256DigestHex(hasher.Finish());
}

}  // namespace panconvert
