#pragma once

// A small n-dimensional array as stored by .npy and HDF5: shape, element type
// and raw bytes (C order, little-endian after reading). Conversion to
// float32/float64 cv::Mat is done here, element by element, in our code.

#include "formats/binary_io.h"

#include <opencv2/core.hpp>

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace panconvert {

#define PANCONVERT_DTYPES(X)     \
  X(kBool, "bool", 'b', 1)       \
  X(kUInt8, "uint8", 'u', 1)     \
  X(kInt8, "int8", 'i', 1)       \
  X(kUInt16, "uint16", 'u', 2)   \
  X(kInt16, "int16", 'i', 2)     \
  X(kUInt32, "uint32", 'u', 4)   \
  X(kInt32, "int32", 'i', 4)     \
  X(kUInt64, "uint64", 'u', 8)   \
  X(kInt64, "int64", 'i', 8)     \
  X(kFloat16, "float16", 'f', 2) \
  X(kFloat32, "float32", 'f', 4) \
  X(kFloat64, "float64", 'f', 8)

enum class DType {
#define PANCONVERT_DTYPE_ENUM(name, str, kind, size) name,
  PANCONVERT_DTYPES(PANCONVERT_DTYPE_ENUM)
#undef PANCONVERT_DTYPE_ENUM
};

std::string_view DTypeName(DType dtype);
size_t DTypeSize(DType dtype);
char DTypeKind(DType dtype);  // numpy kind: 'b', 'u', 'i', 'f'
// From numpy kind + item size ('f', 4 -> kFloat32).
std::optional<DType> DTypeFromKind(char kind, size_t size);

struct Array {
  std::vector<int64_t> shape;
  DType dtype = DType::kFloat32;
  Bytes data;  // NumElements() * DTypeSize(dtype) bytes, C order, LE

  int64_t NumElements() const;
  // Element i (C order) widened to double.
  double GetAsDouble(int64_t index) const;
  std::string ShapeString() const;  // "480x640x2"
};

// Builds an Array from a 1- to 4-channel cv::Mat (shape H x W [x C]).
Array ArrayFromMat(const cv::Mat& mat);

// Converts a 2-D (H, W) array to a 1-channel Mat or a 3-D (H, W, C) array,
// C <= 4, to a C-channel Mat of `cv_depth` (CV_32F or CV_64F). Throws
// FileError naming `name` on other shapes.
cv::Mat ArrayToMat(const Array& array,
                   const std::filesystem::path& name,
                   int cv_depth = CV_32F);

// The C-order copy of a Fortran-order buffer of `item`-byte elements
// (.npy fortran_order, pickled numpy arrays with the Fortran flag).
Bytes FortranToC(const Bytes& in,
                 const std::vector<int64_t>& shape,
                 size_t item);

}  // namespace panconvert
