// The extension module panconvert._core; the package panconvert
// (python/panconvert/__init__.py) re-exports it (docs/python.md).

#include "formats/file_error.h"

#include "python/bindings.h"
#include <exception>
#include <malloc.h>
#include <pybind11/pybind11.h>

namespace py = pybind11;

PYBIND11_MODULE(_core, m) {
  m.doc() = "panconvert's readers, shards and geometry (docs/python.md)";
  // Bad input data (panconvert's FileError, the CLI's exit 2): the message
  // names the file and what is wrong; `path` holds the file.
  static py::handle input_error = PyErr_NewExceptionWithDoc(
      "panconvert.InputError",
      "A dataset or shard file is bad: the message names the file and what "
      "is wrong; the attribute path holds the file.",
      PyExc_Exception,
      nullptr);
  m.attr("InputError") = input_error;
  py::register_exception_translator([](std::exception_ptr error) {
    try {
      if (error) std::rethrow_exception(error);
    } catch (const panconvert::FileError& e) {
      py::object instance = input_error(e.what());
      instance.attr("path") = e.path().string();
      PyErr_SetObject(input_error.ptr(), instance.ptr());
    } catch (const panconvert::IoError& e) {
      PyErr_SetString(PyExc_OSError, e.what());
    }
  });
  // The heap part of the CLI's allocator tuning (tools/allocator.h): every
  // sample allocates and frees buffers of a few megabytes, which glibc by
  // default maps fresh (and faults in page by page) each time. Opt-in: it
  // changes the whole process's malloc. Measured in docs/benchmarks.md.
  m.def(
      "tune_allocator",
      [] {
#if defined(__GLIBC__) && !defined(__SANITIZE_ADDRESS__)
        return mallopt(M_MMAP_THRESHOLD, 256 << 20) == 1 &&
               mallopt(M_TRIM_THRESHOLD, 512 << 20) == 1;
#else
        return false;
#endif
      },
      "Keeps freed buffers in the heap (glibc mallopt: no mmap below 256 "
      "MiB, no trimming below 512 MiB free), as the panconvert binary does; "
      "True when applied. Call once, first thing.");
  panconvert::python::BindReaders(m);
  panconvert::python::BindGeometry(m);
  panconvert::python::BindShards(m);
}
