#pragma once

// Kubric's MOVi datasets in the TensorFlow Datasets form they are published
// in (google-research/kubric challenges/movi/movi_*.py; docs/datasets/
// kubric.md): a data folder <name>/<config>/<version>/ holding features.json,
// dataset_info.json and TFRecord shards <name>-<split>.tfrecord-NNNNN-of-MMMMM,
// one tf.train.Example per video. Read with formats/tfrecord.h and
// formats/tf_example.h; the encodings are taken from features.json and
// cross-checked against each record.
//
// The fields read (TFDS flattens nested features with '/'):
//   video              Video (s, h, w, 3) uint8: s encoded frames (PNG/JPEG)
//   forward_flow,      Sequence(Tensor (h, w, 2) uint16, length s): codes of
//   backward_flow      (delta_row, delta_col), encoding none (int64 list of
//                      s*h*w*2), bytes (s raw little-endian buffers) or zlib
//   depth              Sequence(Image (h, w, 1) uint16, length s): 16-bit PNGs
//   metadata/{forward_flow,backward_flow,depth}_range   float32 (min, max)
//   metadata/video_name                                 text
//   camera/{focal_length,sensor_width}                  float32
//   camera/{positions (s, 3), quaternions (s, 4)}       float32, w x y z

#include "core/types.h"
#include "formats/png16.h"
#include "formats/tf_example.h"
#include "formats/tfrecord.h"
#include "readers/kubric_camera.h"
#include "readers/reader.h"

#include <opencv2/core.hpp>

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace panconvert {

// The TFDS data folder of `root`: root itself when it holds features.json and
// *.tfrecord-NNNNN-of-MMMMM shards, else the one such folder up to three
// levels below (movi_f/512x512/1.0.0). nullopt when there is none; FileError
// when there are several (pass one of them as --root).
std::optional<std::filesystem::path> FindKubricTfdsDir(
    const std::filesystem::path& root);

// What features.json (and dataset_info.json) say about the fields read.
struct KubricTfdsSpec {
  std::filesystem::path dir;
  std::string dataset;  // dataset_info.json "name" ("" when absent)
  std::string config;   // dataset_info.json "configName"
  int frames = 0, height = 0, width = 0;
  bool forward_flow = false, backward_flow = false, depth = false;
  bool camera = false;
  std::string flow_encoding;  // "none", "bytes" or "zlib"
  // The subsampling step of the ground-truth maps from the rendered size
  // (movi_a..e render 256 x 256, movi_f 512 x 512; 0 = unknown dataset) and
  // the offset of their samples from the pixel centre (kubric
  // subsample_nearest_neighbor: source pixel floor((step - 1) / 2) of each
  // step x step block), in pixels of the record.
  int gt_step = 0;
  double gt_offset_px = 0.0;
};

// Reads features.json (either layout TFDS writes: the proto-JSON one with
// "pythonClassName" and the older "type" / "content" one) and
// dataset_info.json. FileError naming the file for anything this reader
// cannot decode.
KubricTfdsSpec ReadKubricTfdsSpec(const std::filesystem::path& dir);

// One video: its shard, split, record and name.
struct KubricTfdsRecord {
  std::filesystem::path shard;
  std::string split;
  TfRecordEntry entry;
  std::string video;  // metadata/video_name (the raw worker's folder name)
};

// A shard (record -1: its headers) or a record that cannot be indexed.
struct KubricTfdsIndexError {
  std::filesystem::path shard;
  int64_t record = -1;
  FileError error;
};

struct KubricTfdsIndex {
  std::vector<KubricTfdsRecord> records;
  std::vector<KubricTfdsIndexError> errors;
};

// Every record of every shard (sorted by name), its video name found through
// the sparse feature index (headers only; the data CRC is checked when the
// record is read). A shard whose headers are corrupt, or a record whose
// name cannot be read, is an error naming shard and record; the others are
// indexed.
KubricTfdsIndex IndexKubricTfdsRecords(const KubricTfdsSpec& spec);

// One record read whole (data CRC checked) and decoded.
class KubricTfdsVideo {
 public:
  KubricTfdsVideo(const KubricTfdsRecord& record, const KubricTfdsSpec& spec);

  // "<shard> record <i>" for error messages.
  const std::filesystem::path& name() const { return name_; }
  // The encoded frame t as shipped (a PNG or JPEG of h x w x 3).
  SampleImage Frame(int t) const;
  // The (min, max) of metadata/<field>_range.
  KubricRange Range(const std::string& field) const;
  // forward_flow / backward_flow frame t as (u, v) = (delta_col, delta_row)
  // pixels of the record: code / 65535 * (max - min) + min; all valid.
  FlowField Flow(const std::string& field, int t) const;
  // depth frame t dequantised the same way; NaN where there is no surface
  // (>= 1e9: Blender's background) or not finite.
  cv::Mat Distance(int t) const;
  // The distance quantisation step (max - min) / 65535 of this video.
  double DistanceStep() const;
  KubricCamera Camera() const;

 private:
  const TfFeature& Feature(const std::string& key) const;
  std::vector<float> Floats(const std::string& key, size_t count) const;

  KubricTfdsSpec spec_;
  std::filesystem::path name_;
  Bytes bytes_;
  TfExample example_;
};

// The video of `record`, reusing the last one this thread read (the samples
// of a video are converted one after the other).
std::shared_ptr<const KubricTfdsVideo> LoadKubricTfdsVideo(
    const KubricTfdsRecord& record, const KubricTfdsSpec& spec);

}  // namespace panconvert
