#include "formats/hdf5_errors.h"

#include <hdf5.h>

#include <mutex>

namespace panconvert {
namespace {

herr_t KeepInnermost(unsigned n, const H5E_error2_t* error, void* out) {
  // Walked upward: n == 0 is the innermost entry.
  if (n == 0 && error->desc != nullptr) {
    *static_cast<std::string*>(out) = error->desc;
  }
  return 0;
}

}  // namespace

void SilenceHdf5Errors() {
  thread_local bool silenced = false;
  if (silenced) return;
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  silenced = true;
  // The library ends in an atexit handler of the thread that calls exit()
  // (the main thread), which prints its own stack when it finds objects
  // still open; the main thread may never have called HDF5 itself.
  static std::once_flag once;
  std::call_once(once, [] {
    std::atexit([] { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); });
  });
}

std::string Hdf5ErrorMessage() {
  std::string message;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, KeepInnermost, &message);
  // The entries' strings are the library's copies: cleared here, they cannot
  // outlive a thread that ends after its error (the library frees a thread's
  // stack, not the strings it holds).
  H5Eclear2(H5E_DEFAULT);
  return message;
}

std::string WithHdf5Error(const std::string& reason) {
  const std::string message = Hdf5ErrorMessage();
  return message.empty() ? reason : reason + " (HDF5: " + message + ")";
}

}  // namespace panconvert
