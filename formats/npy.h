#pragma once

// NumPy .npy arrays, format versions 1.0, 2.0 and 3.0 (TartanAir flow, mask
// and depth, Booster disparity; our shard member KEY.flow.npy).
//
// Layout: "\x93NUMPY", major, minor, header length (uint16 LE for 1.0,
// uint32 LE for 2.0/3.0), a Python dict literal with 'descr', 'fortran_order'
// and 'shape', then the raw data. The reader honours descr (byte order and
// kind/size: b1, u1..u8, i1..i8, f2, f4, f8) and fortran_order, and returns
// C-order little-endian data. The writer emits version 1.0 with a header
// padded by spaces and a newline to a multiple of 64 bytes, exactly as
// numpy.save does. See docs/formats.md#npy.

#include "formats/array.h"

#include <filesystem>

namespace panconvert {

struct NpyHeader {
  int major_version = 1;
  int minor_version = 0;
  std::string descr;  // as stored, e.g. "<f4"
  bool fortran_order = false;
  bool big_endian = false;
  DType dtype = DType::kFloat32;
  std::vector<int64_t> shape;
  size_t data_offset = 0;
};

// Parses the header and checks the payload size; no allocation of the data.
NpyHeader ReadNpyHeader(ByteSpan bytes, const std::filesystem::path& name);
Array ReadNpy(ByteSpan bytes, const std::filesystem::path& name);
// The magic, version and header dict only: descr is not interpreted and the
// payload not checked (dtype, big_endian are left at their defaults). An
// object array's .npy (descr '|O', what np.save writes with allow_pickle)
// holds from data_offset on a pickle of the array (formats/pickle.h).
NpyHeader ReadNpyHeaderDict(ByteSpan bytes, const std::filesystem::path& name);
Array ReadNpy(const std::filesystem::path& path);

// The .npy v1.0 header (magic, version, padded dict) of a C-order array of
// this dtype and shape; the little-endian payload follows it.
Bytes EncodeNpyHeader(DType dtype, const std::vector<int64_t>& shape);
// The header np.save writes for an object array (descr '|O'); the pickle of
// the array follows it.
Bytes EncodeNpyObjectHeader(const std::vector<int64_t>& shape);
Bytes EncodeNpy(const Array& array);
void WriteNpy(const std::filesystem::path& path, const Array& array);

}  // namespace panconvert
