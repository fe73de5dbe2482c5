#include "formats/array.h"

#include "formats/half.h"

#include <cstring>
#include <stdexcept>
#include <type_traits>
#include <vector>

namespace panconvert {

std::string_view DTypeName(DType dtype) {
  switch (dtype) {
#define PANCONVERT_DTYPE_NAME(name, str, kind, size) \
  case DType::name:                                  \
    return str;
    PANCONVERT_DTYPES(PANCONVERT_DTYPE_NAME)
#undef PANCONVERT_DTYPE_NAME
  }
  return "?";
}

size_t DTypeSize(DType dtype) {
  switch (dtype) {
#define PANCONVERT_DTYPE_SIZE(name, str, kind, size) \
  case DType::name:                                  \
    return size;
    PANCONVERT_DTYPES(PANCONVERT_DTYPE_SIZE)
#undef PANCONVERT_DTYPE_SIZE
  }
  return 0;
}

char DTypeKind(DType dtype) {
  switch (dtype) {
#define PANCONVERT_DTYPE_KIND(name, str, kind, size) \
  case DType::name:                                  \
    return kind;
    PANCONVERT_DTYPES(PANCONVERT_DTYPE_KIND)
#undef PANCONVERT_DTYPE_KIND
  }
  return '?';
}

std::optional<DType> DTypeFromKind(char kind, size_t size) {
#define PANCONVERT_DTYPE_FROM(name, str, k, s) \
  if (kind == k && size == s) return DType::name;
  PANCONVERT_DTYPES(PANCONVERT_DTYPE_FROM)
#undef PANCONVERT_DTYPE_FROM
  return std::nullopt;
}

int64_t Array::NumElements() const {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  return n;
}

std::string Array::ShapeString() const {
  if (shape.empty()) return "scalar";
  std::string s;
  for (size_t i = 0; i < shape.size(); ++i) {
    if (i) s += "x";
    s += std::to_string(shape[i]);
  }
  return s;
}

namespace {

template <typename T>
T Load(const uint8_t* p) {
  T value;
  std::memcpy(&value, p, sizeof(T));
  return value;
}

}  // namespace

double Array::GetAsDouble(int64_t index) const {
  const uint8_t* p = data.data() + index * DTypeSize(dtype);
  switch (dtype) {
    case DType::kBool:
      return p[0] != 0 ? 1.0 : 0.0;
    case DType::kUInt8:
      return p[0];
    case DType::kInt8:
      return static_cast<int8_t>(p[0]);
    case DType::kUInt16:
      return Load<uint16_t>(p);
    case DType::kInt16:
      return Load<int16_t>(p);
    case DType::kUInt32:
      return Load<uint32_t>(p);
    case DType::kInt32:
      return Load<int32_t>(p);
    case DType::kUInt64:
      return static_cast<double>(Load<uint64_t>(p));
    case DType::kInt64:
      return static_cast<double>(Load<int64_t>(p));
    case DType::kFloat16:
      return HalfToFloat(Load<uint16_t>(p));
    case DType::kFloat32:
      return Load<float>(p);
    case DType::kFloat64:
      return Load<double>(p);
  }
  return 0.0;
}

Array ArrayFromMat(const cv::Mat& mat) {
  if (mat.empty() || mat.dims != 2) {
    throw std::invalid_argument("ArrayFromMat needs a non-empty 2-D Mat");
  }
  Array a;
  switch (mat.depth()) {
    case CV_8U:
      a.dtype = DType::kUInt8;
      break;
    case CV_8S:
      a.dtype = DType::kInt8;
      break;
    case CV_16U:
      a.dtype = DType::kUInt16;
      break;
    case CV_16S:
      a.dtype = DType::kInt16;
      break;
    case CV_32S:
      a.dtype = DType::kInt32;
      break;
    case CV_32F:
      a.dtype = DType::kFloat32;
      break;
    case CV_64F:
      a.dtype = DType::kFloat64;
      break;
    case CV_16F:
      a.dtype = DType::kFloat16;
      break;
    default:
      throw std::invalid_argument("ArrayFromMat: unsupported depth");
  }
  a.shape = {mat.rows, mat.cols};
  if (mat.channels() > 1) a.shape.push_back(mat.channels());
  const size_t row_bytes = mat.cols * mat.elemSize();
  a.data.resize(row_bytes * mat.rows);
  for (int y = 0; y < mat.rows; ++y) {
    std::memcpy(a.data.data() + y * row_bytes, mat.ptr(y), row_bytes);
  }
  return a;
}

namespace {

// ArrayToMat's input checks (rank, size, channels, byte count) and its
// output Mat, not yet filled.
cv::Mat CheckedMatForArray(const Array& array,
                           const std::filesystem::path& name,
                           int cv_depth) {
  if (cv_depth != CV_32F && cv_depth != CV_64F) {
    throw std::invalid_argument(
        "ArrayToMat: cv_depth must be CV_32F or CV_64F");
  }
  const size_t rank = array.shape.size();
  if (rank != 2 && rank != 3) {
    throw FileError(name,
                    "array has shape " + array.ShapeString() +
                        ", expected (H, W) or (H, W, C)");
  }
  const int64_t h = array.shape[0];
  const int64_t w = array.shape[1];
  const int64_t c = rank == 3 ? array.shape[2] : 1;
  CheckImageSize(name, w, h, "array");
  if (c < 1 || c > 4) {
    throw FileError(name,
                    "array has shape " + array.ShapeString() +
                        ", expected 1 to 4 channels");
  }
  cv::Mat out(static_cast<int>(h),
              static_cast<int>(w),
              CV_MAKETYPE(cv_depth, static_cast<int>(c)));
  if (array.data.size() !=
      static_cast<size_t>(array.NumElements()) * DTypeSize(array.dtype)) {
    throw FileError(name,
                    "array " + array.ShapeString() + " of " +
                        std::string(DTypeName(array.dtype)) + " holds " +
                        std::to_string(array.data.size()) + " bytes");
  }
  return out;
}

// A typed loop the compiler vectorises: every value is the same as
// GetAsDouble's narrowed to the output type, since each of these source
// types widens to double exactly. n = values per row.
template <typename T>
void ConvertTypedRows(const Array& array, size_t n, cv::Mat& out) {
  for (int y = 0; y < out.rows; ++y) {
    const uint8_t* src = array.data.data() + y * n * sizeof(T);
    const auto convert = [&](auto* dst) {
      using Out = std::remove_pointer_t<decltype(dst)>;
      for (size_t i = 0; i < n; ++i) {
        T v;
        std::memcpy(&v, src + i * sizeof(T), sizeof(T));
        dst[i] = static_cast<Out>(v);
      }
    };
    if (out.depth() == CV_32F) {
      convert(out.ptr<float>(y));
    } else {
      convert(out.ptr<double>(y));
    }
  }
}

// The typed loops; false for the
// element types left to the element-by-element path.
bool ConvertFast(const Array& array, size_t n, cv::Mat& out) {
  switch (array.dtype) {
    case DType::kFloat16:
      if (out.depth() == CV_32F) {
        std::vector<uint16_t> bits(n);
        for (int y = 0; y < out.rows; ++y) {
          std::memcpy(bits.data(), array.data.data() + y * n * 2, n * 2);
          HalfToFloat(bits.data(), out.ptr<float>(y), n);
        }
        return true;
      }
      return false;
    case DType::kFloat32:
      ConvertTypedRows<float>(array, n, out);
      return true;
    case DType::kFloat64:
      ConvertTypedRows<double>(array, n, out);
      return true;
    case DType::kUInt8:
      ConvertTypedRows<uint8_t>(array, n, out);
      return true;
    case DType::kUInt16:
      ConvertTypedRows<uint16_t>(array, n, out);
      return true;
    case DType::kInt16:
      ConvertTypedRows<int16_t>(array, n, out);
      return true;
    case DType::kInt32:
      ConvertTypedRows<int32_t>(array, n, out);
      return true;
    default:  // bool, int8, uint32, 64-bit integers: element by element
      return false;
  }
}

}  // namespace

cv::Mat ArrayToMat(const Array& array,
                   const std::filesystem::path& name,
                   int cv_depth) {
  cv::Mat out = CheckedMatForArray(array, name, cv_depth);
  const int64_t w = out.cols;
  const int64_t c = out.channels();
  const size_t n = static_cast<size_t>(w * c);
  if (ConvertFast(array, n, out)) return out;
  int64_t index = 0;
  for (int y = 0; y < out.rows; ++y) {
    if (cv_depth == CV_32F) {
      float* row = out.ptr<float>(y);
      for (int64_t i = 0; i < w * c; ++i) {
        row[i] = static_cast<float>(array.GetAsDouble(index++));
      }
    } else {
      double* row = out.ptr<double>(y);
      for (int64_t i = 0; i < w * c; ++i) row[i] = array.GetAsDouble(index++);
    }
  }
  return out;
}

Bytes FortranToC(const Bytes& in,
                 const std::vector<int64_t>& shape,
                 size_t item) {
  Bytes out(in.size());
  const size_t rank = shape.size();
  const int64_t n = static_cast<int64_t>(in.size() / item);
  std::vector<int64_t> index(rank, 0);
  // Iterate in Fortran order (first index fastest) over source elements.
  for (int64_t f = 0; f < n; ++f) {
    int64_t c = 0;
    for (size_t d = 0; d < rank; ++d) c = c * shape[d] + index[d];
    std::memcpy(out.data() + c * item, in.data() + f * item, item);
    for (size_t d = 0; d < rank; ++d) {
      if (++index[d] < shape[d]) break;
      index[d] = 0;
    }
  }
  return out;
}

}  // namespace panconvert
