#pragma once

// HDF5 shards (`--format hdf5`): one file per shard of the same plan as the
// tar shards, readable with plain h5py (no filter plugins). Layout, for N
// samples in shard order:
//
//   /keys        (N,) variable-length UTF-8 strings, the sample keys
//   /img0        (N,) variable-length uint8: img0's encoded bytes (as in tar)
//   /img1        (N,) variable-length uint8
//   /img0_ext    (N,) variable-length strings, "png", "jpg" or "ppm"
//   /img1_ext    (N,) variable-length strings
//   /meta        (N,) variable-length strings: KEY.json, compact, sorted keys
//   /flow/KEY    (H, W, 2) float32, one chunk of the whole sample, no filter
//   /valid/KEY   (H, W) uint8, 255 valid / 0 invalid, one chunk
//   attributes of /: format = "panconvert-hdf5-shard", format_version = 1,
//                    num_samples
//
// Samples may differ in size, hence one flow dataset per sample (keyed like
// the tar members) rather than one (N, H, W, 2) array. Object timestamps are
// disabled so identical input gives identical bytes. See docs/shards.md.

#include "formats/shard_reader.h"
#include "formats/shard_sample.h"

#include <filesystem>
#include <memory>
#include <string>

namespace panconvert {

// Writes one HDF5 shard file; one writer must not be used from two threads
// at once. Throws IoError for library failures, SampleError for samples
// that cannot be stored.
class Hdf5ShardWriter {
 public:
  // Creates (truncates) `path`.
  explicit Hdf5ShardWriter(const std::filesystem::path& path);
  ~Hdf5ShardWriter();
  Hdf5ShardWriter(const Hdf5ShardWriter&) = delete;
  Hdf5ShardWriter& operator=(const Hdf5ShardWriter&) = delete;

  // Appends one sample (checked as EncodeSampleMembers checks it).
  void Add(const Sample& sample);
  // Writes the attributes and closes the file.
  void Close();

  size_t num_samples() const { return num_samples_; }

 private:
  struct Handles;
  std::filesystem::path path_;
  std::unique_ptr<Handles> handles_;
  size_t num_samples_ = 0;
};

// Opens an HDF5 shard for random access by key. FileError naming the file
// when it is not an HDF5 shard of this layout.
std::unique_ptr<ShardReader> OpenHdf5Shard(const std::filesystem::path& path);

// "1.10.8" (the library actually linked).
std::string Hdf5LibraryVersion();

}  // namespace panconvert
