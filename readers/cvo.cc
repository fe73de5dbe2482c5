#include "readers/cvo.h"

#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/pickle.h"
#include "formats/pyarrow_legacy.h"
#include "synth/cvo.h"

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <lmdb.h>
#include <memory>
#include <optional>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

// ===========================================================================
// LMDB (liblmdb), read-only.

class LmdbFile {
 public:
  explicit LmdbFile(fs::path path) : path_(std::move(path)) {
    std::error_code error;
    const bool subdir = fs::is_directory(path_, error);
    Check(mdb_env_create(&env_), "mdb_env_create");
    // No lock file is written or needed: nothing writes while we read
    // (the authors open it with lock=False too). MDB_NOTLS: read
    // transactions of the converter threads are independent.
    const unsigned flags = MDB_RDONLY | MDB_NOLOCK | MDB_NOTLS | MDB_NORDAHEAD |
                           (subdir ? 0u : MDB_NOSUBDIR);
    const int rc = mdb_env_open(env_, path_.c_str(), flags, 0444);
    if (rc != 0) {
      mdb_env_close(env_);
      env_ = nullptr;
      throw FileError(
          path_,
          std::string("cannot open as an LMDB database: ") + mdb_strerror(rc));
    }
    CheckNotTruncated(subdir ? path_ / "data.mdb" : path_);
    MDB_txn* txn = nullptr;
    int dbi_rc = mdb_txn_begin(env_, nullptr, MDB_RDONLY, &txn);
    if (dbi_rc == 0) {
      dbi_rc = mdb_dbi_open(txn, nullptr, 0, &dbi_);
      if (dbi_rc == 0) {
        dbi_rc = mdb_txn_commit(txn);
      } else {
        mdb_txn_abort(txn);
      }
    }
    if (dbi_rc != 0) {
      mdb_env_close(env_);
      env_ = nullptr;
      throw FileError(path_,
                      std::string("cannot open the main database: ") +
                          mdb_strerror(dbi_rc));
    }
  }
  ~LmdbFile() {
    if (env_ != nullptr) mdb_env_close(env_);
  }
  LmdbFile(const LmdbFile&) = delete;
  LmdbFile& operator=(const LmdbFile&) = delete;

  const fs::path& path() const { return path_; }
  MDB_env* env() const { return env_; }
  MDB_dbi dbi() const { return dbi_; }

  void Check(int rc, const char* what) const {
    if (rc != 0) {
      throw FileError(path_, std::string(what) + ": " + mdb_strerror(rc));
    }
  }

 private:
  // liblmdb maps the file and trusts its meta page: a page past the end of
  // a truncated file is read as SIGBUS, which kills the whole run. The
  // pages up to the last one the meta page names must all be there.
  void CheckNotTruncated(const fs::path& data_file) {
    MDB_envinfo info{};
    MDB_stat stat{};
    mdb_env_info(env_, &info);
    mdb_env_stat(env_, &stat);
    const uint64_t needed =
        (static_cast<uint64_t>(info.me_last_pgno) + 1) * stat.ms_psize;
    std::error_code error;
    const uint64_t size = fs::file_size(data_file, error);
    if (error || size < needed) {
      mdb_env_close(env_);
      env_ = nullptr;
      throw FileError(path_,
                      "truncated: its meta page names " +
                          std::to_string(info.me_last_pgno + 1) + " pages of " +
                          std::to_string(stat.ms_psize) + " bytes (" +
                          std::to_string(needed) + " bytes), the file has " +
                          (error ? std::string("no readable size")
                                 : std::to_string(size) + " bytes"));
    }
  }

  fs::path path_;
  MDB_env* env_ = nullptr;
  MDB_dbi dbi_ = 0;
};

// A read transaction; values are views into the memory map, valid until the
// transaction ends.
class LmdbRead {
 public:
  explicit LmdbRead(const LmdbFile& file) : file_(file) {
    file_.Check(mdb_txn_begin(file_.env(), nullptr, MDB_RDONLY, &txn_),
                "mdb_txn_begin");
  }
  ~LmdbRead() { mdb_txn_abort(txn_); }
  LmdbRead(const LmdbRead&) = delete;
  LmdbRead& operator=(const LmdbRead&) = delete;

  ByteSpan Get(const std::string& key) const {
    MDB_val k{key.size(), const_cast<char*>(key.data())};
    MDB_val v{0, nullptr};
    const int rc = mdb_get(txn_, file_.dbi(), &k, &v);
    if (rc == MDB_NOTFOUND) {
      throw FileError(file_.path(), "key '" + key + "' not found");
    }
    file_.Check(rc, ("mdb_get '" + key + "'").c_str());
    return ByteSpan(static_cast<const uint8_t*>(v.mv_data), v.mv_size);
  }

 private:
  const LmdbFile& file_;
  MDB_txn* txn_ = nullptr;
};

// ===========================================================================
// The reader.

constexpr std::string_view kDataset = "cvo";
constexpr std::string_view kValidRule =
    "CVO flows are dense: every pixel valid, except saturated uint16 codes "
    "(0 or 65535 in u or v: the true flow lies beyond [-256, 256) px) and "
    "|u| or |v| >= flow_bound_px";
constexpr int kFrames = 7;            // per video, fixed by the layout
constexpr int kFlowCodeZero = 32768;  // (v - 2**15) / 128, data/dataset.py
constexpr double kFlowCodeScale = 128.0;

struct FlowSlot {
  const char* key;  // LMDB key suffix
  int slot;         // which (u, v) channel pair
  int frame0, frame1;
};

// The flows a 7-frame video ships (data/README.md of mulns/AccFlow).
std::vector<FlowSlot> FlowSlots() {
  std::vector<FlowSlot> slots;
  for (int i = 0; i + 1 < kFrames; ++i) {
    slots.push_back({"delta_fflows", i, i, i + 1});
    slots.push_back({"delta_bflows", i, i + 1, i});
  }
  for (int k = 2; k < kFrames; ++k) {
    slots.push_back({"fflows", k - 2, 0, k});
    slots.push_back({"bflows", k - 2, k, 0});
  }
  return slots;
}

struct CvoEntry {
  PlannedSample planned;
  std::shared_ptr<const LmdbFile> lmdb;
  std::string split, pass;
  int index = 0;
  FlowSlot flow{};
  std::string reverse_key;
};

std::string SampleName(const std::string& split,
                       const std::string& pass,
                       int index,
                       int frame0,
                       int frame1) {
  char text[96];
  std::snprintf(text,
                sizeof(text),
                "cvo_%s_%s_%05d_%d_%d",
                split.c_str(),
                pass.c_str(),
                index,
                frame0,
                frame1);
  return MakeSampleKey(text);
}

std::string ValueKey(int index, const char* what) {
  char text[64];
  std::snprintf(text, sizeof(text), "%05d_%s", index, what);
  return text;
}

// True for a pickle (DOT's and DELTA's re-export of the test file): PROTO
// 2..5 first. A pa.serialize value starts with its int32 tensor count,
// which is 0 for every value CVO holds.
bool IsPickled(ByteSpan value) {
  return value.size() >= 2 && value[0] == 0x80 && value[1] >= 2 &&
         value[1] <= 5;
}

// The value of `key` decoded by the strict pickle reader; FileError naming
// the LMDB file and the key.
PickleValue ReadPickledValue(ByteSpan value,
                             const LmdbFile& file,
                             const std::string& key) {
  try {
    return ReadPickle(value, file.path());
  } catch (const FileError& e) {
    throw FileError(file.path(), "key '" + key + "': " + e.reason());
  }
}

std::optional<LegacyDType> LegacyDTypeOf(DType dtype) {
  switch (dtype) {
    case DType::kInt8:
      return LegacyDType::kInt8;
    case DType::kUInt8:
      return LegacyDType::kUint8;
    case DType::kInt16:
      return LegacyDType::kInt16;
    case DType::kUInt16:
      return LegacyDType::kUint16;
    case DType::kInt32:
      return LegacyDType::kInt32;
    case DType::kUInt32:
      return LegacyDType::kUint32;
    case DType::kInt64:
      return LegacyDType::kInt64;
    case DType::kUInt64:
      return LegacyDType::kUint64;
    case DType::kFloat16:
      return LegacyDType::kFloat16;
    case DType::kFloat32:
      return LegacyDType::kFloat32;
    case DType::kFloat64:
      return LegacyDType::kFloat64;
    case DType::kBool:
      return std::nullopt;
  }
  return std::nullopt;
}

// A value's numpy array: a view into the LMDB map (pa.serialize) or into
// `owned` (unpickled; moving keeps the view valid, copying is refused).
struct CvoArray {
  LegacyNdarray view;
  Bytes owned;

  CvoArray() = default;
  CvoArray(CvoArray&&) = default;
  CvoArray(const CvoArray&) = delete;
};

CvoArray ReadArray(const LmdbRead& read,
                   const LmdbFile& file,
                   const std::string& key) {
  const ByteSpan value = read.Get(key);
  CvoArray out;
  if (IsPickled(value)) {
    PickleValue array = ReadPickledValue(value, file, key);
    const std::optional<LegacyDType> dtype =
        array.kind == PickleValue::Kind::kArray
            ? LegacyDTypeOf(array.array.dtype)
            : std::nullopt;
    if (!dtype) {
      throw FileError(file.path(),
                      "key '" + key + "': a pickled " +
                          std::string(PickleKindName(array.kind)) +
                          ", not a numeric numpy array");
    }
    out.owned = std::move(array.array.data);
    out.view = {*dtype, array.array.shape, ByteSpan(out.owned)};
    return out;
  }
  try {
    out.view = ParseLegacyNdarray(value);
  } catch (const LegacyFormatError& error) {
    throw FileError(
        file.path(),
        "key '" + key + "': not a pa.serialize numpy array: " + error.what());
  }
  return out;
}

// __samples__ unpickled: a list (or tuple) of ints, or a 1-D integer array;
// its length is what the loaders use.
size_t PickledSampleCount(ByteSpan value, const LmdbFile& file) {
  const PickleValue samples = ReadPickledValue(value, file, "__samples__");
  using Kind = PickleValue::Kind;
  if ((samples.kind == Kind::kList || samples.kind == Kind::kTuple) &&
      std::all_of(
          samples.items.begin(),
          samples.items.end(),
          [](const PickleValue& item) { return item.kind == Kind::kInt; })) {
    return samples.items.size();
  }
  if (samples.kind == Kind::kArray && samples.array.shape.size() == 1 &&
      (DTypeKind(samples.array.dtype) == 'i' ||
       DTypeKind(samples.array.dtype) == 'u')) {
    return static_cast<size_t>(samples.array.shape[0]);
  }
  throw FileError(file.path(),
                  "key '__samples__': a pickled " +
                      std::string(PickleKindName(samples.kind)) +
                      ", not a list of ints");
}

// The frames value: uint8 H x W x 21 (7 RGB frames), FileError otherwise.
void CheckFrames(const LegacyNdarray& images,
                 const LmdbFile& file,
                 const std::string& key) {
  if (images.dtype != LegacyDType::kUint8 || images.shape.size() != 3 ||
      images.shape[2] != 3 * kFrames || images.shape[0] < 1 ||
      images.shape[1] < 1 || images.shape[0] > kMaxImageSide ||
      images.shape[1] > kMaxImageSide) {
    throw FileError(file.path(),
                    "key '" + key + "' is " + LegacyDTypeName(images.dtype) +
                        " of rank " + std::to_string(images.shape.size()) +
                        "; CVO frames are uint8 H x W x 21 (7 RGB frames)");
  }
}

// Frame t of the frames value (RGB interleaved per pixel, frame t at
// channels 3t..3t+2), encoded once to PNG.
SampleImage FramePng(const LegacyNdarray& images, int t) {
  const int height = static_cast<int>(images.shape[0]);
  const int width = static_cast<int>(images.shape[1]);
  cv::Mat bgr(height, width, CV_8UC3);
  const uint8_t* src = images.data.data();
  for (int y = 0; y < height; ++y) {
    auto* row = bgr.ptr<cv::Vec3b>(y);
    for (int x = 0; x < width; ++x) {
      const uint8_t* p =
          src + (static_cast<size_t>(y) * width + x) * 3 * kFrames + 3 * t;
      row[x] = cv::Vec3b(p[2], p[1], p[0]);
    }
  }
  SampleImage image;
  image.bytes = EncodePng(bgr);
  image.ext = "png";
  image.size = bgr.size();
  image.reencoded = true;
  return image;
}

// The (u, v) pair `channel0`, `channel0` + 1 of a uint16 flow-code value:
// saturated codes (0, 65535) invalid.
FlowField DecodeFlowCodes(const LegacyNdarray& flows,
                          int flow_channels,
                          size_t channel0,
                          const LmdbFile& file,
                          const std::string& key) {
  if (flows.dtype != LegacyDType::kUint16) {
    throw FileError(file.path(),
                    "key '" + key + "' holds " + LegacyDTypeName(flows.dtype) +
                        " flows; CVO stores uint16 codes");
  }
  const int height = static_cast<int>(flows.shape[0]);
  const int width = static_cast<int>(flows.shape[1]);
  FlowField field;
  field.flow.create(height, width, CV_32FC2);
  field.valid.create(height, width, CV_8UC1);
  for (int y = 0; y < height; ++y) {
    auto* flow_row = field.flow.ptr<cv::Vec2f>(y);
    auto* valid_row = field.valid.ptr<uint8_t>(y);
    for (int x = 0; x < width; ++x) {
      const size_t at =
          (static_cast<size_t>(y) * width + x) * flow_channels + channel0;
      uint16_t code[2];
      std::memcpy(code, flows.data.data() + 2 * at, 4);
      const bool valid =
          code[0] != 0 && code[0] != 65535 && code[1] != 0 && code[1] != 65535;
      const double u = (code[0] - kFlowCodeZero) / kFlowCodeScale;
      const double v = (code[1] - kFlowCodeZero) / kFlowCodeScale;
      flow_row[x] = cv::Vec2f(static_cast<float>(u), static_cast<float>(v));
      valid_row[x] = valid ? kValid : kInvalid;
    }
  }
  return field;
}

constexpr std::string_view kSplits[] = {"train", "test"};

// The sample count of a CVO database (its "__samples__" key): FileError
// naming the file when the database or the key cannot be read.
std::vector<int64_t> ReadSampleList(const LmdbFile& lmdb_file,
                                    const fs::path& path) {
  std::vector<int64_t> samples;
  {
    const LmdbRead read(lmdb_file);
    const ByteSpan value = read.Get("__samples__");
    if (IsPickled(value)) {
      return std::vector<int64_t>(PickledSampleCount(value, lmdb_file));
    }
    try {
      samples = ParseLegacyIntList(value);
    } catch (const LegacyFormatError& e) {
      // The README shows a list of ints; a 1-D integer numpy array would
      // serve data/dataset.py's len() the same way.
      try {
        const LegacyNdarray array = ParseLegacyNdarray(value);
        if (array.shape.size() != 1 || array.dtype == LegacyDType::kFloat16 ||
            array.dtype == LegacyDType::kFloat32 ||
            array.dtype == LegacyDType::kFloat64) {
          throw LegacyFormatError("not a 1-D integer array");
        }
        samples.resize(static_cast<size_t>(array.shape[0]));
      } catch (const LegacyFormatError&) {
        throw FileError(path,
                        std::string("key '__samples__' is not a "
                                    "pa.serialize list of ints: ") +
                            e.what());
      }
    }
  }
  return samples;
}

// One planned reject standing for every sample of the split whose database
// (or its sample list) cannot be read.
PlannedSample UnreadableSplitReject(const fs::path& root,
                                    const std::string& split,
                                    const fs::path& path,
                                    const FileError& error) {
  PlannedSample planned;
  planned.key =
      MakeSampleKey(std::string(kDataset) + "_" + split + "_flow_unreadable");
  planned.task = TaskKind::kFlow;
  planned.group = split;
  planned.source_paths = {SourcePathForReject(root, path)};
  return PlanningReject(std::move(planned),
                        error,
                        "every sample of " + path.filename().string() +
                            " is dropped: they cannot be known without it, "
                            "so this one reject stands for them");
}

// The entries of one split's database: every flow slot of every video.
void AppendSplitEntries(const std::shared_ptr<const LmdbFile>& lmdb,
                        const std::string& split,
                        const std::string& pass,
                        size_t videos,
                        std::vector<CvoEntry>& entries) {
  const std::string file = lmdb->path().filename().string();
  // data/dataset.py reads key "{index:05d}_..." for index in
  // range(len(__samples__)).
  for (size_t index = 0; index < videos; ++index) {
    for (const FlowSlot& slot : FlowSlots()) {
      CvoEntry entry;
      entry.lmdb = lmdb;
      entry.split = split;
      entry.pass = pass;
      entry.index = static_cast<int>(index);
      entry.flow = slot;
      entry.planned.key =
          SampleName(split, pass, entry.index, slot.frame0, slot.frame1);
      entry.reverse_key =
          SampleName(split, pass, entry.index, slot.frame1, slot.frame0);
      entry.planned.task = TaskKind::kFlow;
      entry.planned.source_paths = {
          file + ":" +
              ValueKey(entry.index, pass == "final" ? "imgs_blur" : "imgs"),
          file + ":" + ValueKey(entry.index, slot.key)};
      entry.planned.group = split;
      // Two 512x512 PNGs (~0.4 MB each) + float32 flow + mask.
      entry.planned.estimated_bytes = 2 * 400000 + 512u * 512u * 9u;
      entries.push_back(std::move(entry));
    }
  }
}

class Cvo final : public EntryReader<CvoEntry> {
 public:
  Cvo()
      : EntryReader(ReaderSpec{
            .name = kDataset,
            .display_name = "CVO",
            .role = DatasetRole::kTraining,
            .tasks = {TaskKind::kFlow},
            .layout = "LMDB cvo_train/cvo_test.lmdb, pyarrow-legacy or "
                      "pickled arrays read natively; adjacent + from-frame-0 "
                      "flows, both "
                      "directions; clean/final",
            .docs = "docs/datasets/cvo.md",
            .splits = {"train", "test"},
            .passes = {"clean", "final"},
            .synth = &SynthCvo,
        }) {}

 protected:
  std::vector<CvoEntry> Enumerate(const ReaderOptions& options) const override;
  SampleParts Convert(const CvoEntry& entry) const override;
};

std::vector<CvoEntry> Cvo::Enumerate(const ReaderOptions& options) const {
  const std::string pass = options.pass.empty() ? "clean" : options.pass;
  std::vector<CvoEntry> entries;
  bool found = false;
  for (std::string_view split_name : kSplits) {
    const std::string split(split_name);
    if (!options.split.empty() && options.split != split) continue;
    const fs::path path = options.root / ("cvo_" + split + ".lmdb");
    std::error_code error;
    if (!fs::exists(path, error)) continue;
    found = true;
    std::shared_ptr<const LmdbFile> lmdb;
    std::vector<int64_t> samples;
    try {
      lmdb = std::make_shared<const LmdbFile>(path);
      samples = ReadSampleList(*lmdb, path);
    } catch (const FileError& e) {
      // Without the list no sample of the split can be known.
      AppendPlanningRejects(
          entries, {UnreadableSplitReject(options.root, split, path, e)});
      continue;
    }
    AppendSplitEntries(lmdb, split, pass, samples.size(), entries);
  }
  if (!found) {
    throw FileError(options.root,
                    options.split.empty()
                        ? "holds neither cvo_train.lmdb nor cvo_test.lmdb (CVO "
                          "layout)"
                        : "holds no cvo_" + options.split + ".lmdb");
  }
  return entries;
}

SampleParts Cvo::Convert(const CvoEntry& entry) const {
  const LmdbFile& file = *entry.lmdb;
  const LmdbRead read(file);
  const std::string image_key =
      ValueKey(entry.index, entry.pass == "final" ? "imgs_blur" : "imgs");
  const std::string flow_key = ValueKey(entry.index, entry.flow.key);
  const CvoArray image_value = ReadArray(read, file, image_key);
  const CvoArray flow_value = ReadArray(read, file, flow_key);
  const LegacyNdarray& images = image_value.view;
  const LegacyNdarray& flows = flow_value.view;
  CheckFrames(images, file, image_key);
  const int flow_channels =
      2 * (entry.flow.key[0] == 'd' ? kFrames - 1 : kFrames - 2);
  if (flows.shape.size() != 3 || flows.shape[2] != flow_channels) {
    throw FileError(file.path(),
                    "key '" + flow_key + "' does not hold " +
                        std::to_string(flow_channels) +
                        " channels (H x W x 2 per flow)");
  }
  CheckSameSize(cv::Size(static_cast<int>(images.shape[1]),
                         static_cast<int>(images.shape[0])),
                cv::Size(static_cast<int>(flows.shape[1]),
                         static_cast<int>(flows.shape[0])),
                entry.planned.key + " " + flow_key);
  const size_t channel0 = 2 * static_cast<size_t>(entry.flow.slot);
  SampleParts parts;
  parts.flow = DecodeFlowCodes(flows, flow_channels, channel0, file, flow_key);
  parts.image0 = FramePng(images, entry.flow.frame0);
  parts.image1 = FramePng(images, entry.flow.frame1);
  parts.split = entry.split;
  parts.reverse_key = entry.reverse_key;
  parts.valid_rule = kValidRule;
  nlohmann::json& meta = parts.meta;
  meta["pass"] = entry.pass;
  meta["direction"] =
      entry.flow.frame1 > entry.flow.frame0 ? "forward" : "backward";
  meta["frame0"] = entry.flow.frame0;
  meta["frame1"] = entry.flow.frame1;
  meta["lmdb_index"] = entry.index;
  meta["flow_value"] = flow_key;
  meta["flow_channels"] = {channel0, channel0 + 1};
  // The frames are raw uint8 RGB arrays in the LMDB: encoded once to PNG.
  meta["image_source_format"] = "lmdb_uint8_rgb";
  meta["images_reencoded"] = true;
  return parts;
}

}  // namespace

const Reader& CvoReader() {
  static const Cvo reader;
  return reader;
}

}  // namespace panconvert
