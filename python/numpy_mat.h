#pragma once

// cv::Mat <-> numpy arrays for the Python module, without copies where the
// layout allows: an array handed to Python owns a heap cv::Mat through a
// capsule (the Mat's reference count keeps the pixels alive as long as the
// array or any view of it lives); an argument array is wrapped by a cv::Mat
// header over its buffer (valid while the caller holds the array).

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <initializer_list>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <string>

namespace panconvert::python {

namespace py = pybind11;

// An array over the pixels of `mat`: shape (rows, cols) for one channel,
// (rows, cols, channels) otherwise; dtype from the depth (CV_8U uint8,
// CV_32F float32, CV_64F float64, ...). A non-continuous Mat is copied
// first (continuous ones are shared).
py::array MatToArray(cv::Mat mat);

// A bool (rows, cols) array over a CV_8UC1 0/255 mask, rewritten in place
// to 0/1 (numpy's bool bytes): `mask` must not be used afterwards.
py::array MaskToBoolArray(cv::Mat mask);

// What an argument must be.
struct ArrayRule {
  std::initializer_list<int> depths;    // accepted CV depths (CV_8U, CV_32F...)
  std::initializer_list<int> channels;  // 1 = (H, W); n > 1 = (H, W, n)
  bool allow_empty = false;
};

// A cv::Mat header over `array`'s buffer (no copy). Throws
// std::invalid_argument (Python ValueError) naming `name` unless the array is
// C-contiguous, of an accepted dtype and shape. bool arrays count as CV_8U
// with values 0/1.
cv::Mat ArrayToMat(const py::array& array,
                   const std::string& name,
                   const ArrayRule& rule);

// A 0/255 CV_8UC1 mask from an (H, W) bool or uint8 array (nonzero =
// valid), `name` in errors; a new Mat.
cv::Mat ArrayToMask(const py::array& array, const std::string& name);

// A 3x3 or 4x4 float64 matrix (copied) from an array-like; ValueError naming
// `name` when its shape differs or a value is not finite.
template <int N>
Eigen::Matrix<double, N, N> ArrayToMatrix(const py::handle& value,
                                          const std::string& name);

}  // namespace panconvert::python
