#pragma once

// The synthetic Kubric layout (readers/kubric.h): per video folder
// rgba_NNNNN.png, forward_flow_ / backward_flow_NNNNN.png with
// data_ranges.json, depth_NNNNN.tiff distance and metadata.json (camera,
// per-frame Blender c2w). Odd videos store normalised flow units, even ones
// pixels.

#include "synth/generator.h"

#include <filesystem>
#include <string>

namespace panconvert {

// options.tfds: the same videos in MOVi's TFDS form instead
// (out/movi_f/512x512/1.0.0/, WriteKubricTfds).
void SynthKubric(const SynthOptions& options);

// The TFDS form of the raw videos under `raw_root` as Kubric's MOVi builder
// makes it (challenges/movi/movi_f.py load_scene_directory, emulated): one
// tf.train.Example per video in <dataset>-train.tfrecord-NNNNN-of-MMMMM
// shards (two when there are several videos) beside features.json and
// dataset_info.json, written into `dir` at size x size (the raw size divided
// by an integer): frames block-averaged and rounded, flow PNG codes and depth
// nearest-subsampled (sample floor((step - 1) / 2) of each block), flow
// ranges in pixels of `size` (normalised renders x 512 / step as movi_f.py,
// pixel renders / step as movi_a..e), depth re-quantised to 16-bit PNG over
// its per-video range. Flow is stored with encoding "none" (int64 lists).
void WriteKubricTfds(const std::filesystem::path& raw_root,
                     const std::filesystem::path& dir,
                     int size,
                     const std::string& dataset = "movi_f");

}  // namespace panconvert
