#pragma once

// HDF5's error reporting, made ours: the library prints its whole error stack
// ("HDF5-DIAG: Error detected in ...", ~15 lines per failure) to stderr
// unless told not to, and in a thread-safe build (Debian's) that setting and
// the stack itself are per thread. Every function of formats/ that calls
// HDF5 calls SilenceHdf5Errors() first, in the thread that makes the calls,
// and puts Hdf5ErrorMessage() into the FileError it throws.

#include <string>

namespace panconvert {

// Turns HDF5's automatic error printing off for the calling thread (once
// per thread; the first call also turns it off for the thread that ends the
// library at exit, which prints the shutdown diagnostics).
void SilenceHdf5Errors();

// The innermost message of the calling thread's HDF5 error stack (where the
// library found the problem, e.g. "truncated file: eof = 1024, ..."), "" when
// the stack is empty. Read it right after the failing call (the next HDF5
// call clears the stack); reading it clears the stack too, so that a thread
// that ends after its error leaves none of the library's strings behind.
std::string Hdf5ErrorMessage();

// `reason` followed by " (HDF5: <innermost message>)" when there is one.
std::string WithHdf5Error(const std::string& reason);

}  // namespace panconvert
