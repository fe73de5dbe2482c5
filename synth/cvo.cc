#include "synth/cvo.h"

#include "formats/binary_io.h"
#include "formats/file_error.h"
#include "formats/pickle.h"
#include "formats/pickle_writer.h"
#include "formats/pyarrow_legacy_writer.h"
#include "synth/ray_caster.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <lmdb.h>
#include <map>
#include <string>
#include <system_error>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

// CVO's flow code: (v - 2**15) / 128 (data/dataset.py of mulns/AccFlow).
constexpr int kFlowCodeZero = 32768;
constexpr double kFlowCodeScale = 128.0;

// The flows a 7-frame video ships (data/README.md of mulns/AccFlow): the
// LMDB key suffix, the (u, v) channel pair and the frames it maps.
struct FlowSlot {
  const char* key;
  int slot;
  int frame0, frame1;
};

std::vector<FlowSlot> FlowSlots() {
  std::vector<FlowSlot> slots;
  for (int i = 0; i + 1 < kCvoFrames; ++i) {
    slots.push_back({"delta_fflows", i, i, i + 1});
    slots.push_back({"delta_bflows", i, i + 1, i});
  }
  for (int k = 2; k < kCvoFrames; ++k) {
    slots.push_back({"fflows", k - 2, 0, k});
    slots.push_back({"bflows", k - 2, k, 0});
  }
  return slots;
}

// "{index:05d}_{what}", the value keys of data/dataset.py.
std::string ValueKey(int index, const char* what) {
  char text[64];
  std::snprintf(text, sizeof(text), "%05d_%s", index, what);
  return text;
}

uint16_t FlowCode(double value) {
  const double code = std::round(value * kFlowCodeScale + kFlowCodeZero);
  return static_cast<uint16_t>(std::clamp(code, 0.0, 65535.0));
}

void PutValue(MDB_txn* txn,
              MDB_dbi dbi,
              const fs::path& path,
              const std::string& key,
              const Bytes& value) {
  MDB_val k{key.size(), const_cast<char*>(key.data())};
  MDB_val v{value.size(), const_cast<uint8_t*>(value.data())};
  const int rc = mdb_put(txn, dbi, &k, &v, 0);
  if (rc != 0) {
    throw FileError(path, "mdb_put '" + key + "': " + mdb_strerror(rc));
  }
}

using LmdbValues = std::map<std::string, Bytes>;

// A uint8 / uint16 array as the value bytes of `encoding`: pa.serialize
// (AccFlow's files) or pickle.dumps (DOT's and DELTA's cvo_test.lmdb).
Bytes EncodeArray(CvoValueEncoding encoding,
                  LegacyDType dtype,
                  const std::vector<int64_t>& shape,
                  ByteSpan data) {
  if (encoding == CvoValueEncoding::kPyarrowLegacy) {
    return SerializeLegacyNdarray(dtype, shape, data);
  }
  Array array;
  array.dtype = dtype == LegacyDType::kUint8 ? DType::kUInt8 : DType::kUInt16;
  array.shape = shape;
  array.data.assign(data.begin(), data.end());
  return EncodePickle(PickleArray(std::move(array)));
}

Bytes EncodeIntList(CvoValueEncoding encoding,
                    const std::vector<int64_t>& values) {
  if (encoding == CvoValueEncoding::kPyarrowLegacy) {
    return SerializeLegacyIntList(values);
  }
  std::vector<PickleValue> items;
  for (int64_t v : values) items.push_back(PickleInt(v));
  return EncodePickle(
      PickleSequence(PickleValue::Kind::kList, std::move(items)));
}

Bytes EncodeStringList(CvoValueEncoding encoding,
                       const std::vector<std::string>& values) {
  if (encoding == CvoValueEncoding::kPyarrowLegacy) {
    return SerializeLegacyStringList(values);
  }
  std::vector<PickleValue> items;
  for (const std::string& v : values) items.push_back(PickleStr(v));
  return EncodePickle(
      PickleSequence(PickleValue::Kind::kList, std::move(items)));
}

// "imgs" and "imgs_blur" of one video: its 7 frames as uint8 H x W x 21 RGB.
void AddFrames(const Scene& scene,
               const std::vector<RayCastCamera>& cameras,
               CvoValueEncoding encoding,
               int index,
               LmdbValues& values) {
  const int size = kCvoSynthSize;
  Bytes imgs(static_cast<size_t>(size) * size * 3 * kCvoFrames);
  Bytes blur(imgs.size());
  for (int t = 0; t < kCvoFrames; ++t) {
    const cv::Mat image = Render(scene, cameras[t]).image;
    // "imgs_blur": the frame with a random-length horizontal motion blur.
    cv::Mat blurred;
    cv::blur(image, blurred, cv::Size(3 + 2 * ((index + t) % 3), 1));
    for (int y = 0; y < size; ++y) {
      for (int x = 0; x < size; ++x) {
        const size_t at =
            (static_cast<size_t>(y) * size + x) * 3 * kCvoFrames + 3 * t;
        const cv::Vec3b c = image.at<cv::Vec3b>(y, x);
        const cv::Vec3b b = blurred.at<cv::Vec3b>(y, x);
        for (int ch = 0; ch < 3; ++ch) {  // BGR -> RGB
          imgs[at + ch] = c[2 - ch];
          blur[at + ch] = b[2 - ch];
        }
      }
    }
  }
  const std::vector<int64_t> image_shape = {size, size, 3 * kCvoFrames};
  values[ValueKey(index, "imgs")] =
      EncodeArray(encoding, LegacyDType::kUint8, image_shape, imgs);
  values[ValueKey(index, "imgs_blur")] =
      EncodeArray(encoding, LegacyDType::kUint8, image_shape, blur);
}

// The four flow values of one video: dense geometric flow wherever the point
// is in front of the second camera (CVO's rendered flow is dense), uint16
// codes.
void AddFlows(const Scene& scene,
              const std::vector<RayCastCamera>& cameras,
              CvoValueEncoding encoding,
              int index,
              LmdbValues& values) {
  const int size = kCvoSynthSize;
  std::map<std::string, std::vector<uint16_t>> flows;
  for (const FlowSlot& slot : FlowSlots()) {
    const int count = slot.key[0] == 'd' ? kCvoFrames - 1 : kCvoFrames - 2;
    std::vector<uint16_t>& codes = flows[slot.key];
    codes.resize(static_cast<size_t>(size) * size * 2 * count, kFlowCodeZero);
    const CorrespondenceResult match =
        Correspondence(scene, cameras[slot.frame0], cameras[slot.frame1]);
    for (int y = 0; y < size; ++y) {
      for (int x = 0; x < size; ++x) {
        const cv::Vec2d f = match.flow.at<cv::Vec2d>(y, x);
        const size_t at =
            (static_cast<size_t>(y) * size + x) * 2 * count + 2 * slot.slot;
        codes[at] = FlowCode(f[0]);
        codes[at + 1] = FlowCode(f[1]);
      }
    }
  }
  for (const auto& [name, codes] : flows) {
    const int count = static_cast<int>(codes.size() / (size * size * 2));
    values[ValueKey(index, name.c_str())] =
        EncodeArray(encoding,
                    LegacyDType::kUint16,
                    {size, size, 2 * count},
                    ByteSpan(reinterpret_cast<const uint8_t*>(codes.data()),
                             codes.size() * 2));
  }
}

// Writes `values` as the LMDB file `path` (no sub-folder).
void WriteLmdb(const fs::path& path, const LmdbValues& values) {
  size_t total = 0;
  for (const auto& [key, value] : values) total += value.size() + 8192;
  MDB_env* env = nullptr;
  if (mdb_env_create(&env) != 0) throw FileError(path, "mdb_env_create");
  auto close = [&] { mdb_env_close(env); };
  int rc = mdb_env_set_mapsize(env, 2 * total + (size_t{1} << 22));
  if (rc == 0) rc = mdb_env_open(env, path.c_str(), MDB_NOSUBDIR, 0644);
  if (rc != 0) {
    close();
    throw FileError(path,
                    std::string("cannot create LMDB: ") + mdb_strerror(rc));
  }
  MDB_txn* txn = nullptr;
  MDB_dbi dbi = 0;
  rc = mdb_txn_begin(env, nullptr, 0, &txn);
  if (rc == 0) rc = mdb_dbi_open(txn, nullptr, 0, &dbi);
  if (rc != 0) {
    close();
    throw FileError(path, std::string("LMDB write: ") + mdb_strerror(rc));
  }
  try {
    for (const auto& [key, value] : values)
      PutValue(txn, dbi, path, key, value);
  } catch (...) {
    mdb_txn_abort(txn);
    close();
    throw;
  }
  rc = mdb_txn_commit(txn);
  close();
  if (rc != 0) {
    throw FileError(path, std::string("LMDB commit: ") + mdb_strerror(rc));
  }
}

}  // namespace

void WriteCvoLmdb(const fs::path& path,
                  const std::string& split,
                  int videos,
                  uint64_t seed,
                  CvoValueEncoding encoding) {
  const Scene scene = MakeSynthScene(seed);
  const PinholeCamera pinhole = CvoSynthCamera();
  LmdbValues values;
  std::vector<int64_t> samples;
  for (int index = 0; index < videos; ++index) {
    samples.push_back(index);
    const std::vector<Rigid3d> poses = SynthTrajectory(
        seed, CvoSynthSequence(split, index), kCvoFrames, CvoSynthMotion());
    std::vector<RayCastCamera> cameras;
    for (int t = 0; t < kCvoFrames; ++t)
      cameras.emplace_back(pinhole, poses[t]);
    AddFrames(scene, cameras, encoding, index, values);
    AddFlows(scene, cameras, encoding, index, values);
  }
  std::vector<std::string> keys;
  for (const auto& [key, value] : values) keys.push_back(key);
  values["__samples__"] = EncodeIntList(encoding, samples);
  values["__valid_keys__"] = EncodeStringList(encoding,
                                              {"imgs",
                                               "imgs_blur",
                                               "fflows",
                                               "bflows",
                                               "delta_fflows",
                                               "delta_bflows"});
  values["__keys__"] = EncodeStringList(encoding, keys);
  WriteLmdb(path, values);
}

void SynthCvo(const SynthOptions& options) {
  std::error_code error;
  fs::create_directories(options.out, error);
  if (error) {
    throw FileError(options.out, "cannot create folder: " + error.message());
  }
  // Videos always have CVO's 7 frames (the layout fixes them); --frames does
  // not apply. Train: `sequences` videos; test: one.
  // Progress by database (a video is written in one go).
  SynthFrames frames_written(options, 2);
  WriteCvoLmdb(options.out / "cvo_train.lmdb",
               "train",
               options.sequences,
               options.seed,
               CvoValueEncoding::kPyarrowLegacy);
  frames_written.Written();
  WriteCvoLmdb(options.out / "cvo_test.lmdb",
               "test",
               1,
               options.seed,
               CvoValueEncoding::kPyarrowLegacy);
  frames_written.Written();
}

PinholeCamera CvoSynthCamera() {
  const double centre = (kCvoSynthSize - 1) / 2.0;
  return PinholeCamera::SquarePixels(
      kCvoSynthSize, kCvoSynthSize, 140.0, centre, centre);
}

SynthTrajectoryOptions CvoSynthMotion() {
  return {.step = 0.06, .turn_degrees = 1.0};
}

int CvoSynthSequence(const std::string& split, int index) {
  return (split == "test" ? 1000 : 0) + index;
}

}  // namespace panconvert
