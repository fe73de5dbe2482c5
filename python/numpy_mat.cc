#include "python/numpy_mat.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

namespace panconvert::python {

namespace {

py::dtype DtypeOfDepth(int depth) {
  switch (depth) {
    case CV_8U:
      return py::dtype::of<uint8_t>();
    case CV_8S:
      return py::dtype::of<int8_t>();
    case CV_16U:
      return py::dtype::of<uint16_t>();
    case CV_16S:
      return py::dtype::of<int16_t>();
    case CV_32S:
      return py::dtype::of<int32_t>();
    case CV_32F:
      return py::dtype::of<float>();
    case CV_64F:
      return py::dtype::of<double>();
    default:
      throw std::logic_error("no numpy dtype for OpenCV depth " +
                             std::to_string(depth));
  }
}

// The CV depth of a numpy dtype, -1 when there is none.
int DepthOfDtype(const py::dtype& dtype) {
  const char kind = dtype.kind();
  const size_t size = static_cast<size_t>(dtype.itemsize());
  if (kind == 'b' && size == 1) return CV_8U;
  if (kind == 'u' && size == 1) return CV_8U;
  if (kind == 'u' && size == 2) return CV_16U;
  if (kind == 'i' && size == 1) return CV_8S;
  if (kind == 'i' && size == 2) return CV_16S;
  if (kind == 'i' && size == 4) return CV_32S;
  if (kind == 'f' && size == 2) return CV_16F;
  if (kind == 'f' && size == 4) return CV_32F;
  if (kind == 'f' && size == 8) return CV_64F;
  return -1;
}

std::string DepthName(int depth) {
  switch (depth) {
    case CV_8U:
      return "uint8";
    case CV_16U:
      return "uint16";
    case CV_16F:
      return "float16";
    case CV_32F:
      return "float32";
    case CV_64F:
      return "float64";
    default:
      return "depth " + std::to_string(depth);
  }
}

std::string ShapeText(const py::array& array) {
  std::string text = "(";
  for (py::ssize_t i = 0; i < array.ndim(); ++i) {
    if (i > 0) text += ", ";
    text += std::to_string(array.shape(i));
  }
  return text + (array.ndim() == 1 ? ",)" : ")");
}

std::string ExpectedShapes(const ArrayRule& rule) {
  std::string text;
  for (const int channels : rule.channels) {
    if (!text.empty()) text += " or ";
    text +=
        channels == 1 ? "(H, W)" : "(H, W, " + std::to_string(channels) + ")";
  }
  return text;
}

std::string ExpectedDtypes(const ArrayRule& rule) {
  std::string text;
  for (const int depth : rule.depths) {
    if (!text.empty()) text += " or ";
    text += DepthName(depth);
  }
  return text;
}

}  // namespace

py::array MatToArray(cv::Mat mat) {
  if (!mat.isContinuous()) mat = mat.clone();
  auto* owner = new cv::Mat(std::move(mat));
  py::capsule keep(owner, [](void* p) { delete static_cast<cv::Mat*>(p); });
  const size_t elem = owner->elemSize1();
  std::vector<py::ssize_t> shape = {owner->rows, owner->cols};
  std::vector<py::ssize_t> strides = {
      static_cast<py::ssize_t>(owner->step[0]),
      static_cast<py::ssize_t>(owner->elemSize())};
  if (owner->channels() > 1) {
    shape.push_back(owner->channels());
    strides.push_back(static_cast<py::ssize_t>(elem));
  }
  return py::array(
      DtypeOfDepth(owner->depth()), shape, strides, owner->data, keep);
}

py::array MaskToBoolArray(cv::Mat mask) {
  if (mask.type() != CV_8UC1) {
    throw std::logic_error("MaskToBoolArray: not a CV_8UC1 mask");
  }
  if (!mask.isContinuous()) mask = mask.clone();
  // 255 -> 1, 0 -> 0: numpy's bool is one byte holding 0 or 1.
  for (int y = 0; y < mask.rows; ++y) {
    uint8_t* row = mask.ptr<uint8_t>(y);
    for (int x = 0; x < mask.cols; ++x) row[x] = row[x] != 0 ? 1 : 0;
  }
  py::array array = MatToArray(std::move(mask));
  return array.attr("view")(py::dtype::of<bool>());
}

cv::Mat ArrayToMat(const py::array& array,
                   const std::string& name,
                   const ArrayRule& rule) {
  const int depth = DepthOfDtype(array.dtype());
  if (std::find(rule.depths.begin(), rule.depths.end(), depth) ==
      rule.depths.end()) {
    throw std::invalid_argument(name + ": dtype " +
                                py::str(array.dtype()).cast<std::string>() +
                                ", expected " + ExpectedDtypes(rule));
  }
  const int channels =
      array.ndim() == 2
          ? 1
          : (array.ndim() == 3 ? static_cast<int>(array.shape(2)) : 0);
  const bool shape_ok =
      channels > 0 &&
      std::find(rule.channels.begin(), rule.channels.end(), channels) !=
          rule.channels.end() &&
      !(array.ndim() == 3 && channels == 1);
  if (!shape_ok) {
    throw std::invalid_argument(name + ": shape " + ShapeText(array) +
                                ", expected " + ExpectedShapes(rule));
  }
  if ((array.flags() & py::array::c_style) == 0) {
    throw std::invalid_argument(
        name + ": not C-contiguous (pass numpy.ascontiguousarray(" + name +
        "))");
  }
  if (array.size() == 0 && !rule.allow_empty) {
    throw std::invalid_argument(name + ": empty array " + ShapeText(array));
  }
  const int rows = static_cast<int>(array.shape(0));
  const int cols = static_cast<int>(array.shape(1));
  // The Mat is read-only for the core functions (const cv::Mat&).
  return cv::Mat(rows,
                 cols,
                 CV_MAKETYPE(depth, channels),
                 const_cast<void*>(array.data()));
}

cv::Mat ArrayToMask(const py::array& array, const std::string& name) {
  const cv::Mat values = ArrayToMat(array, name, {{CV_8U}, {1}});
  cv::Mat mask;
  cv::compare(values, 0, mask, cv::CMP_NE);  // 255 where nonzero
  return mask;
}

template <int N>
Eigen::Matrix<double, N, N> ArrayToMatrix(const py::handle& value,
                                          const std::string& name) {
  py::array_t<double, py::array::c_style | py::array::forcecast> array;
  try {
    array =
        py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(
            value);
  } catch (const py::error_already_set&) {
    array = {};
  }
  if (!array || array.ndim() != 2 || array.shape(0) != N ||
      array.shape(1) != N) {
    throw std::invalid_argument(name + ": expected a " + std::to_string(N) +
                                "x" + std::to_string(N) + " matrix");
  }
  Eigen::Matrix<double, N, N> matrix;
  for (int r = 0; r < N; ++r) {
    for (int c = 0; c < N; ++c) {
      matrix(r, c) = array.at(r, c);
      if (!std::isfinite(matrix(r, c))) {
        throw std::invalid_argument(name + ": value (" + std::to_string(r) +
                                    ", " + std::to_string(c) +
                                    ") is not finite");
      }
    }
  }
  return matrix;
}

template Eigen::Matrix<double, 3, 3> ArrayToMatrix<3>(const py::handle&,
                                                      const std::string&);
template Eigen::Matrix<double, 4, 4> ArrayToMatrix<4>(const py::handle&,
                                                      const std::string&);

}  // namespace panconvert::python
