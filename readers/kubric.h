#pragma once

// Kubric raw worker output (google-research/kubric, MOVi-style exported
// frames; docs/datasets/kubric.md): per video folder rgba_NNNNN.png,
// forward_flow_ / backward_flow_NNNNN.png (uint16, mapped through
// data_ranges.json), depth_NNNNN.tiff (float32 Euclidean distance) and
// metadata.json (camera focal length, sensor width, per-frame c2w positions
// and (w, x, y, z) quaternions in Blender camera axes).
//
// Pairs: temporal flow t -> t+1 (forward_flow_t) and t+1 -> t (the negated
// backward_flow_(t+1), google-research/kubric#152), and posed pairs from
// distance depth + camera poses chosen by core/pair_selection.h.
//
// Flow units changed between Kubric versions (normalised image units for
// renders of 2021-09-06 .. 2022-02-16, pixels before and after); the reader
// detects the unit from data_ranges.json and refuses to guess when the range
// is ambiguous: `--pass pixels` or `--pass normalized` then says it.

#include "readers/reader.h"

namespace panconvert {

const Reader& KubricReader();

}  // namespace panconvert
