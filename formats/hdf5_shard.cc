#include "formats/hdf5_shard.h"

#include "formats/file_error.h"
#include "formats/hdf5_errors.h"
#include "formats/tar.h"

#include <hdf5.h>

#include <cstring>
#include <mutex>
#include <unordered_map>

namespace panconvert {
namespace fs = std::filesystem;

namespace {

constexpr const char* kFormatName = "panconvert-hdf5-shard";
constexpr int kFormatVersion = 1;
constexpr hsize_t kListChunk = 64;  // elements per chunk of the (N,) lists

// Every HDF5 call of this file holds this lock. Debian's libhdf5 is built
// thread-safe (H5_HAVE_THREADSAFE, one global lock inside the library), so
// this only matters with other builds, where it still leaves calls from other
// files unguarded.
std::recursive_mutex& Hdf5ShardMutex() {
  static std::recursive_mutex mutex;
  return mutex;
}

// Owns one hid_t and closes it with the matching H5*close.
class Hid {
 public:
  Hid() = default;
  Hid(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  ~Hid() { Reset(); }
  Hid(Hid&& other) noexcept : id_(other.id_), close_(other.close_) {
    other.id_ = -1;
  }
  Hid& operator=(Hid&& other) noexcept {
    if (this != &other) {
      Reset();
      id_ = other.id_;
      close_ = other.close_;
      other.id_ = -1;
    }
    return *this;
  }
  Hid(const Hid&) = delete;
  Hid& operator=(const Hid&) = delete;

  hid_t get() const { return id_; }
  operator hid_t() const { return id_; }  // NOLINT(google-explicit-constructor)
  void Reset() {
    if (id_ >= 0 && close_) close_(id_);
    id_ = -1;
  }

 private:
  hid_t id_ = -1;
  herr_t (*close_)(hid_t) = nullptr;
};

// Error helpers: the writer reports IoError, the reader FileError.
[[noreturn]] void WriteFail(const fs::path& path, const std::string& what) {
  throw IoError(path, "HDF5: " + what + " failed");
}

hid_t CheckW(hid_t id, const fs::path& path, const std::string& what) {
  if (id < 0) WriteFail(path, what);
  return id;
}

void CheckW(herr_t status, const fs::path& path, const std::string& what, int) {
  if (status < 0) WriteFail(path, what);
}

hid_t CheckR(hid_t id, const fs::path& path, const std::string& what) {
  if (id < 0)
    throw FileError(
        path, WithHdf5Error("not a panconvert HDF5 shard: cannot " + what));
  return id;
}

Hid VlenStringType() {
  hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, H5T_VARIABLE);
  H5Tset_cset(type, H5T_CSET_UTF8);
  return Hid(type, H5Tclose);
}

Hid VlenBytesType() { return Hid(H5Tvlen_create(H5T_NATIVE_UINT8), H5Tclose); }

Hid NoTimesPlist(hid_t cls) {
  Hid plist(H5Pcreate(cls), H5Pclose);
  H5Pset_obj_track_times(plist, 0);
  return plist;
}

}  // namespace

struct Hdf5ShardWriter::Handles {
  Hid file;
  Hid flow_group, valid_group;
  Hid keys, img0, img1, img0_ext, img1_ext, meta;
  Hid vlen_string, vlen_bytes;
};

Hdf5ShardWriter::Hdf5ShardWriter(const fs::path& path) : path_(path) {
  std::lock_guard<std::recursive_mutex> lock(Hdf5ShardMutex());
  SilenceHdf5Errors();
  auto h = std::make_unique<Handles>();
  h->file = Hid(
      CheckW(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT),
             path,
             "create"),
      H5Fclose);
  h->vlen_string = VlenStringType();
  h->vlen_bytes = VlenBytesType();
  const Hid gcpl = NoTimesPlist(H5P_GROUP_CREATE);
  h->flow_group =
      Hid(CheckW(H5Gcreate2(h->file, "flow", H5P_DEFAULT, gcpl, H5P_DEFAULT),
                 path,
                 "create group /flow"),
          H5Gclose);
  h->valid_group =
      Hid(CheckW(H5Gcreate2(h->file, "valid", H5P_DEFAULT, gcpl, H5P_DEFAULT),
                 path,
                 "create group /valid"),
          H5Gclose);
  auto make_list = [&](const char* name, hid_t type) {
    const hsize_t dims[1] = {0};
    const hsize_t max_dims[1] = {H5S_UNLIMITED};
    const Hid space(H5Screate_simple(1, dims, max_dims), H5Sclose);
    const Hid dcpl = NoTimesPlist(H5P_DATASET_CREATE);
    H5Pset_chunk(dcpl, 1, &kListChunk);
    return Hid(
        CheckW(H5Dcreate2(
                   h->file, name, type, space, H5P_DEFAULT, dcpl, H5P_DEFAULT),
               path,
               std::string("create /") + name),
        H5Dclose);
  };
  h->keys = make_list("keys", h->vlen_string);
  h->img0 = make_list("img0", h->vlen_bytes);
  h->img1 = make_list("img1", h->vlen_bytes);
  h->img0_ext = make_list("img0_ext", h->vlen_string);
  h->img1_ext = make_list("img1_ext", h->vlen_string);
  h->meta = make_list("meta", h->vlen_string);
  handles_ = std::move(h);
}

Hdf5ShardWriter::~Hdf5ShardWriter() {
  std::lock_guard<std::recursive_mutex> lock(Hdf5ShardMutex());
  handles_.reset();
}

namespace {

// Grows the (N,) list `dataset` by one and writes `value` as its element
// `index`; `memspace` is the one-element memory space of the write.
void AppendToList(hid_t dataset,
                  hid_t type,
                  const void* value,
                  hsize_t index,
                  hid_t memspace,
                  const fs::path& path,
                  const char* what) {
  const hsize_t new_size = index + 1;
  const hsize_t one = 1;
  CheckW(H5Dset_extent(dataset, &new_size),
         path,
         std::string("extend /") + what,
         0);
  const Hid filespace(H5Dget_space(dataset), H5Sclose);
  CheckW(H5Sselect_hyperslab(
             filespace, H5S_SELECT_SET, &index, nullptr, &one, nullptr),
         path,
         "select",
         0);
  CheckW(H5Dwrite(dataset, type, memspace, filespace, H5P_DEFAULT, value),
         path,
         std::string("write /") + what,
         0);
}

// Writes one sample's array as the dataset /what/key (in `group`), one chunk
// holding all of it.
void WriteSampleArray(hid_t group,
                      const std::string& key,
                      int rank,
                      const hsize_t* dims,
                      hid_t file_type,
                      hid_t mem_type,
                      const void* data,
                      const fs::path& path,
                      const char* what) {
  const Hid space(H5Screate_simple(rank, dims, nullptr), H5Sclose);
  const Hid dcpl = NoTimesPlist(H5P_DATASET_CREATE);
  H5Pset_chunk(dcpl, rank, dims);
  H5Pset_fill_time(dcpl, H5D_FILL_TIME_NEVER);
  const Hid dataset(CheckW(H5Dcreate2(group,
                                      key.c_str(),
                                      file_type,
                                      space,
                                      H5P_DEFAULT,
                                      dcpl,
                                      H5P_DEFAULT),
                           path,
                           std::string("create /") + what + "/" + key),
                    H5Dclose);
  CheckW(H5Dwrite(dataset, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data),
         path,
         std::string("write /") + what + "/" + key,
         0);
}

// Writes the scalar attribute `name` of `file`.
void WriteScalarAttribute(hid_t file,
                          const char* name,
                          hid_t file_type,
                          hid_t mem_type,
                          const void* value,
                          const fs::path& path) {
  const Hid scalar(H5Screate(H5S_SCALAR), H5Sclose);
  const Hid attr(
      CheckW(
          H5Acreate2(file, name, file_type, scalar, H5P_DEFAULT, H5P_DEFAULT),
          path,
          std::string("create attribute ") + name),
      H5Aclose);
  CheckW(H5Awrite(attr, mem_type, value),
         path,
         std::string("write attribute ") + name,
         0);
}

}  // namespace

void Hdf5ShardWriter::Add(const Sample& sample) {
  // Same checks (and the same JSON) as the tar members.
  const std::vector<ShardMember> members =
      EncodeSampleMembers(sample, FlowCodec::kNpy);
  const std::string meta(members.back().data.begin(),
                         members.back().data.end());
  std::lock_guard<std::recursive_mutex> lock(Hdf5ShardMutex());
  if (!handles_) throw std::logic_error("Hdf5ShardWriter: Add after Close");
  Handles& h = *handles_;
  const hsize_t index = num_samples_;
  const hsize_t one = 1;
  const Hid memspace(H5Screate_simple(1, &one, nullptr), H5Sclose);
  const auto append =
      [&](hid_t dataset, hid_t type, const void* value, const char* what) {
        AppendToList(dataset, type, value, index, memspace, path_, what);
      };
  const char* key = sample.key.c_str();
  append(h.keys, h.vlen_string, &key, "keys");
  hvl_t image0{sample.image0.size(),
               const_cast<uint8_t*>(sample.image0.data())};
  hvl_t image1{sample.image1.size(),
               const_cast<uint8_t*>(sample.image1.data())};
  append(h.img0, h.vlen_bytes, &image0, "img0");
  append(h.img1, h.vlen_bytes, &image1, "img1");
  const char* ext0 = sample.image0_ext.c_str();
  const char* ext1 = sample.image1_ext.c_str();
  append(h.img0_ext, h.vlen_string, &ext0, "img0_ext");
  append(h.img1_ext, h.vlen_string, &ext1, "img1_ext");
  const char* meta_text = meta.c_str();
  append(h.meta, h.vlen_string, &meta_text, "meta");

  const cv::Mat flow = sample.flow.flow.isContinuous()
                           ? sample.flow.flow
                           : sample.flow.flow.clone();
  const cv::Mat valid = sample.flow.valid.isContinuous()
                            ? sample.flow.valid
                            : sample.flow.valid.clone();
  const hsize_t flow_dims[3] = {
      static_cast<hsize_t>(flow.rows), static_cast<hsize_t>(flow.cols), 2};
  WriteSampleArray(h.flow_group,
                   sample.key,
                   3,
                   flow_dims,
                   H5T_IEEE_F32LE,
                   H5T_NATIVE_FLOAT,
                   flow.data,
                   path_,
                   "flow");
  const hsize_t valid_dims[2] = {static_cast<hsize_t>(valid.rows),
                                 static_cast<hsize_t>(valid.cols)};
  WriteSampleArray(h.valid_group,
                   sample.key,
                   2,
                   valid_dims,
                   H5T_STD_U8LE,
                   H5T_NATIVE_UINT8,
                   valid.data,
                   path_,
                   "valid");
  ++num_samples_;
}

void Hdf5ShardWriter::Close() {
  std::lock_guard<std::recursive_mutex> lock(Hdf5ShardMutex());
  if (!handles_) return;
  Handles& h = *handles_;
  const char* format = kFormatName;
  WriteScalarAttribute(
      h.file, "format", h.vlen_string, h.vlen_string, &format, path_);
  const int32_t version = kFormatVersion;
  WriteScalarAttribute(h.file,
                       "format_version",
                       H5T_STD_I32LE,
                       H5T_NATIVE_INT32,
                       &version,
                       path_);
  const uint64_t num_samples = num_samples_;
  WriteScalarAttribute(h.file,
                       "num_samples",
                       H5T_STD_U64LE,
                       H5T_NATIVE_UINT64,
                       &num_samples,
                       path_);
  h.keys.Reset();
  h.img0.Reset();
  h.img1.Reset();
  h.img0_ext.Reset();
  h.img1_ext.Reset();
  h.meta.Reset();
  h.flow_group.Reset();
  h.valid_group.Reset();
  const hid_t file = h.file.get();
  CheckW(H5Fflush(file, H5F_SCOPE_GLOBAL), path_, "flush", 0);
  handles_.reset();
}

namespace {

class Hdf5ShardReader : public ShardReader {
 public:
  explicit Hdf5ShardReader(const fs::path& path) : path_(path) {
    CheckRegularFile(path);
    std::lock_guard<std::recursive_mutex> lock(Hdf5ShardMutex());
    SilenceHdf5Errors();
    if (H5Fis_hdf5(path.c_str()) <= 0)
      throw FileError(path, "not an HDF5 file");
    file_ = Hid(
        CheckR(
            H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), path, "open"),
        H5Fclose);
    keys_ = ReadStrings("keys");
    for (size_t i = 0; i < keys_.size(); ++i) {
      if (!IsValidSampleKey(keys_[i]) || !index_.emplace(keys_[i], i).second) {
        throw FileError(path,
                        "/keys[" + std::to_string(i) + "] = '" + keys_[i] +
                            "' is not a valid, unique key");
      }
    }
  }

  ~Hdf5ShardReader() override {
    std::lock_guard<std::recursive_mutex> lock(Hdf5ShardMutex());
    file_.Reset();
  }

  const fs::path& path() const override { return path_; }
  const std::vector<std::string>& keys() const override { return keys_; }

  Sample GetSample(std::string_view key_view) const override {
    const std::string key(key_view);
    const auto it = index_.find(key);
    if (it == index_.end()) throw FileError(path_, "no sample '" + key + "'");
    std::lock_guard<std::recursive_mutex> lock(Hdf5ShardMutex());
    const hsize_t i = it->second;
    Sample sample;
    sample.key = key;
    sample.image0 = ReadBytesAt("img0", i);
    sample.image1 = ReadBytesAt("img1", i);
    sample.image0_ext = ReadStringAt("img0_ext", i);
    sample.image1_ext = ReadStringAt("img1_ext", i);
    const std::string meta = ReadStringAt("meta", i);
    try {
      sample.meta = nlohmann::json::parse(meta);
    } catch (const nlohmann::json::exception& e) {
      throw FileError(path_,
                      "/meta of '" + key + "' does not parse: " + e.what());
    }
    std::vector<hsize_t> dims;
    sample.flow.flow =
        ReadArray("flow/" + key, 3, H5T_NATIVE_FLOAT, CV_32FC2, &dims);
    sample.flow.valid =
        ReadArray("valid/" + key, 2, H5T_NATIVE_UINT8, CV_8UC1, &dims);
    if (sample.flow.valid.size() != sample.flow.flow.size()) {
      throw FileError(path_,
                      "/valid/" + key + " does not match the flow's size");
    }
    return sample;
  }

 private:
  Hid OpenList(const std::string& name, hsize_t* size) const {
    Hid dataset(
        CheckR(
            H5Dopen2(file_, name.c_str(), H5P_DEFAULT), path_, "open /" + name),
        H5Dclose);
    const Hid space(H5Dget_space(dataset), H5Sclose);
    if (H5Sget_simple_extent_ndims(space) != 1)
      throw FileError(path_, "/" + name + " is not 1-D");
    H5Sget_simple_extent_dims(space, size, nullptr);
    return dataset;
  }

  std::vector<std::string> ReadStrings(const std::string& name) const {
    hsize_t n = 0;
    const Hid dataset = OpenList(name, &n);
    const Hid type = VlenStringType();
    std::vector<char*> raw(n, nullptr);
    if (n &&
        H5Dread(dataset, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, raw.data()) < 0) {
      throw FileError(path_, "cannot read /" + name);
    }
    std::vector<std::string> out;
    for (char* s : raw) out.emplace_back(s ? s : "");
    if (n) {
      const Hid space(H5Dget_space(dataset), H5Sclose);
      H5Dvlen_reclaim(type, space, H5P_DEFAULT, raw.data());
    }
    return out;
  }

  // Reads element i of a (N,) list with memory type `type` into `value`.
  void ReadElement(const std::string& name,
                   hsize_t i,
                   hid_t type,
                   void* value) const {
    hsize_t n = 0;
    const Hid dataset = OpenList(name, &n);
    if (i >= n)
      throw FileError(path_,
                      "/" + name + " has " + std::to_string(n) + " entries");
    const hsize_t one = 1;
    const Hid filespace(H5Dget_space(dataset), H5Sclose);
    H5Sselect_hyperslab(filespace, H5S_SELECT_SET, &i, nullptr, &one, nullptr);
    const Hid memspace(H5Screate_simple(1, &one, nullptr), H5Sclose);
    if (H5Dread(dataset, type, memspace, filespace, H5P_DEFAULT, value) < 0) {
      throw FileError(path_,
                      "cannot read /" + name + "[" + std::to_string(i) + "]");
    }
  }

  std::string ReadStringAt(const std::string& name, hsize_t i) const {
    const Hid type = VlenStringType();
    char* raw = nullptr;
    ReadElement(name, i, type, &raw);
    std::string out = raw ? raw : "";
    const hsize_t one = 1;
    const Hid space(H5Screate_simple(1, &one, nullptr), H5Sclose);
    H5Dvlen_reclaim(type, space, H5P_DEFAULT, &raw);
    return out;
  }

  Bytes ReadBytesAt(const std::string& name, hsize_t i) const {
    const Hid type = VlenBytesType();
    hvl_t raw{0, nullptr};
    ReadElement(name, i, type, &raw);
    const auto* p = static_cast<const uint8_t*>(raw.p);
    Bytes out(p, p + raw.len);
    const hsize_t one = 1;
    const Hid space(H5Screate_simple(1, &one, nullptr), H5Sclose);
    H5Dvlen_reclaim(type, space, H5P_DEFAULT, &raw);
    return out;
  }

  cv::Mat ReadArray(const std::string& name,
                    int rank,
                    hid_t mem_type,
                    int cv_type,
                    std::vector<hsize_t>* dims) const {
    const Hid dataset(
        CheckR(
            H5Dopen2(file_, name.c_str(), H5P_DEFAULT), path_, "open /" + name),
        H5Dclose);
    const Hid space(H5Dget_space(dataset), H5Sclose);
    if (H5Sget_simple_extent_ndims(space) != rank) {
      throw FileError(path_,
                      "/" + name + " has rank " +
                          std::to_string(H5Sget_simple_extent_ndims(space)) +
                          ", expected " + std::to_string(rank));
    }
    dims->assign(rank, 0);
    H5Sget_simple_extent_dims(space, dims->data(), nullptr);
    CheckImageSize(path_,
                   static_cast<int64_t>((*dims)[1]),
                   static_cast<int64_t>((*dims)[0]),
                   "/" + name);
    if (rank == 3 && (*dims)[2] != static_cast<hsize_t>(CV_MAT_CN(cv_type))) {
      throw FileError(path_,
                      "/" + name + " has " + std::to_string((*dims)[2]) +
                          " channels, expected " +
                          std::to_string(CV_MAT_CN(cv_type)));
    }
    cv::Mat out(
        static_cast<int>((*dims)[0]), static_cast<int>((*dims)[1]), cv_type);
    if (H5Dread(dataset, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data) <
        0) {
      throw FileError(path_, "cannot read /" + name);
    }
    return out;
  }

  fs::path path_;
  Hid file_;
  std::vector<std::string> keys_;
  std::unordered_map<std::string, size_t> index_;
};

}  // namespace

std::unique_ptr<ShardReader> OpenHdf5Shard(const fs::path& path) {
  return std::make_unique<Hdf5ShardReader>(path);
}

std::string Hdf5LibraryVersion() {
  unsigned major = 0, minor = 0, release = 0;
  H5get_libversion(&major, &minor, &release);
  return std::to_string(major) + "." + std::to_string(minor) + "." +
         std::to_string(release);
}

}  // namespace panconvert
