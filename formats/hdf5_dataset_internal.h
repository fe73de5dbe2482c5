#pragma once

// ReadHdf5Dataset (formats/hdf5_dataset.h) with the read path as a
// parameter, for the tests that compare the direct chunk reads with the
// library's H5Dread. ReadHdf5Dataset itself uses kDirectChunks; nothing else
// chooses a read path.

#include "formats/array.h"

#include <filesystem>
#include <string>

namespace panconvert {
namespace internal {

// Both give the same array.
enum class Hdf5Reads {
  kDirectChunks,  // deflate-only chunks read raw and inflated with libdeflate
                  // where the layout allows; H5Dread elsewhere
  kLibraryOnly,   // everything through H5Dread
};

Array ReadHdf5Dataset(const std::filesystem::path& path,
                      const std::string& dataset,
                      Hdf5Reads reads);

}  // namespace internal
}  // namespace panconvert
