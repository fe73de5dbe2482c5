#pragma once

// The parts of the extension module panconvert._core, one function each
// (module.cc calls them in order). docs/python.md describes the API.

#include <pybind11/pybind11.h>

namespace panconvert::python {

namespace py = pybind11;

// datasets(), the Reader class behind panconvert.open().
void BindReaders(py::module_& m);
// disparity_to_flow, depth_pose_to_flow, warp, ... (core/).
void BindGeometry(py::module_& m);
// The Shard class and the shard target helpers behind ShardDataset.
void BindShards(py::module_& m);

}  // namespace panconvert::python
