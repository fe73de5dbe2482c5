#pragma once

// NumPy .npz archives (np.savez: a zip of stored .npy members;
// np.savez_compressed: deflated members), read from memory by a small zip
// walker of our own: the central directory (zip64 records and extra fields
// honoured, as numpy's zipfile writes them), each member's local header,
// stored or deflate data, CRC-32 checked. Members whose .npy holds an object
// array (descr '|O') are pickles of the array and are decoded by the strict
// pickle reader (formats/pickle.h). See docs/formats.md#npz.

#include "formats/pickle.h"

#include <filesystem>

namespace panconvert {

// True when `bytes` start with a zip local file header ("PK\3\4").
bool LooksLikeZip(ByteSpan bytes);

// The archive as a dict: member name without ".npy" -> the array (kArray)
// or object array (kObjectArray). Throws FileError naming `name` and the
// member for a bad archive (truncated, CRC mismatch, duplicate or non-.npy
// member, encryption, other compression methods, sizes that lie).
PickleValue ReadNpz(ByteSpan bytes, const std::filesystem::path& name);

// Writes `members` (name without ".npy" -> numeric or object array) as
// np.savez does: stored members "<name>.npy", object arrays pickled.
Bytes EncodeNpz(
    const std::vector<std::pair<std::string, PickleValue>>& members);

}  // namespace panconvert
