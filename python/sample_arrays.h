#pragma once

// One sample as Python sees it, from a reader's conversion or a shard's
// members: {"img0": uint8 (H, W, 3) RGB, "img1": ..., "flow": float32
// (H, W, 2), "valid": bool (H, W), "meta": dict, "key": str}. The images are
// the stored bytes (what KEY.img0.* / KEY.img1.* hold) decoded by
// formats/image.h's DecodeImage, as `panconvert validate` decodes them.

#include "formats/file_error.h"
#include "formats/shard_sample.h"
#include "pipeline/shard_pipeline.h"

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include <filesystem>
#include <pybind11/pybind11.h>
#include <string>

namespace panconvert::python {

namespace py = pybind11;

// A sample decoded into pixels; built without the GIL.
struct DecodedSample {
  std::string key;
  cv::Mat image0;  // CV_8UC3, RGB
  cv::Mat image1;
  cv::Mat flow;   // CV_32FC2
  cv::Mat valid;  // CV_8UC1, 0/255
  nlohmann::json meta;
};

// Decodes the images of `sample` (names "KEY.img0.EXT" in errors, under
// `where`: the shard or the dataset root) and takes its flow field.
// FileError when an image does not decode.
DecodedSample DecodeSample(Sample&& sample, const std::filesystem::path& where);

// The dict above; needs the GIL. The arrays share the Mats' pixels.
py::dict SampleDict(DecodedSample&& sample);

// A JSON value as Python objects (dict, list, str, int, float, bool, None).
py::object JsonToPython(const nlohmann::json& value);

// A planned sample's reject as rejects.jsonl writes it, as a dict: key,
// dataset, task, source_paths, reason.
py::dict RejectDict(const PlannedSample& planned, const std::string& reason);

// The error a bad sample raises in Python: a FileError as it is; a
// SampleError as a FileError naming the sample's first source file (under
// `root`) or, without one, its key, as `--on-error fail` reports it.
FileError SampleFileError(const PlannedSample& planned,
                          const std::filesystem::path& root,
                          const std::string& reason);

}  // namespace panconvert::python
