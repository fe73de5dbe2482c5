#pragma once

// Numeric HDF5 datasets read in their stored type (Hypersim *.hdf5 with
// dataset "dataset", float16 + gzip; MegaDepth depth .h5 with "depth";
// Spring .flo5 "flow" and .dsp5 "disparity"). The stored element type is kept
// (float16 is read as its 16-bit pattern, never through H5Tconvert to float)
// and converted by our own code (Array -> cv::Mat). Declared sizes are checked
// before any allocation: rank <= 8, and the logical size must be justified by
// the bytes actually stored (at most 1100x for compressed chunks).
// Chunks whose only filter is deflate (Hypersim's, h5py's gzip) are read raw
// under the library's lock and inflated after it, in parallel, with
// libdeflate; other layouts and filters go through H5Dread.
// See docs/formats.md#hdf5.

#include "core/types.h"
#include "formats/array.h"

#include <filesystem>
#include <string>
#include <vector>

namespace panconvert {

// Reads dataset `dataset` (a path inside the file, e.g. "dataset" or
// "depth"). Throws FileError naming the file: not HDF5, missing dataset,
// unsupported type, absurd shape.
Array ReadHdf5Dataset(const std::filesystem::path& path,
                      const std::string& dataset);
// Same, from an in-memory file image (what the fuzzers and tests call).
Array ReadHdf5Dataset(ByteSpan bytes,
                      const std::filesystem::path& name,
                      const std::string& dataset);

// Names (paths) of every dataset in the file, sorted.
std::vector<std::string> ListHdf5Datasets(const std::filesystem::path& path);

// Creates (truncates) `path` holding one dataset. gzip_level 0 = contiguous,
// 1..9 = chunked + deflate. float16 is written as IEEE binary16.
void WriteHdf5Dataset(const std::filesystem::path& path,
                      const std::string& dataset,
                      const Array& array,
                      int gzip_level = 0);

// True when the bytes start with the HDF5 signature at offset 0.
bool HasHdf5Signature(ByteSpan bytes);

// Typed helpers. Each checks the dataset's rank and element kind and returns
// float32 data converted in our code.
// Hypersim depth_meters: (H, W) float16 distance in metres, NaN = no geometry.
cv::Mat ReadHypersimDepth(const std::filesystem::path& path);
// MegaDepth depth: (H, W) float, 0 = no depth.
cv::Mat ReadMegaDepthDepth(const std::filesystem::path& path);
// Spring .flo5: (H, W, 2) flow; .dsp5: (H, W) disparity (GT at 2x resolution).
cv::Mat ReadSpringFlow(const std::filesystem::path& path);
cv::Mat ReadSpringDisparity(const std::filesystem::path& path);

}  // namespace panconvert
