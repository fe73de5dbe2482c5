#include "formats/hdf5_dataset.h"

#include "formats/hdf5_dataset_internal.h"
#include "formats/hdf5_errors.h"
#include "formats/source_tree.h"

#include <hdf5.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cstring>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <utility>

namespace panconvert {

namespace fs = std::filesystem;

namespace {

constexpr int kMaxRank = 8;
constexpr uint64_t kMaxExpansion = 1100;
constexpr uint64_t kMaxArrayBytes = uint64_t{2} << 30;
// Direct chunk reads: at most this many chunks, each at most this large (or
// the dataset's size); anything else goes through H5Dread.
constexpr uint64_t kMaxDirectChunks = uint64_t{1} << 20;
constexpr uint64_t kMaxDirectChunkBytes = uint64_t{64} << 20;

// The HDF5 library is not thread-safe in Debian's serial build; serialise.
std::mutex& Hdf5Mutex() {
  static std::mutex mutex;
  return mutex;
}

// RAII for hid_t.
class Handle {
 public:
  Handle(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  ~Handle() {
    if (id_ >= 0) close_(id_);
  }
  Handle(Handle&& other) noexcept
      : id_(std::exchange(other.id_, -1)), close_(other.close_) {}
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  hid_t get() const { return id_; }
  bool ok() const { return id_ >= 0; }

 private:
  hid_t id_;
  herr_t (*close_)(hid_t);
};

bool IsIeeeHalf(hid_t type) {
  size_t spos, epos, esize, mpos, msize;
  if (H5Tget_fields(type, &spos, &epos, &esize, &mpos, &msize) < 0)
    return false;
  return spos == 15 && epos == 10 && esize == 5 && mpos == 0 && msize == 10 &&
         H5Tget_ebias(type) == 15;
}

bool IsIeeeFloat(hid_t type, size_t size) {
  size_t spos, epos, esize, mpos, msize;
  if (H5Tget_fields(type, &spos, &epos, &esize, &mpos, &msize) < 0)
    return false;
  if (size == 4) return spos == 31 && esize == 8 && msize == 23;
  if (size == 8) return spos == 63 && esize == 11 && msize == 52;
  return false;
}

// The stored chunks of a dataset whose only filter is deflate, read under the
// library's lock, to be inflated after it (InflateChunks). Hypersim's maps
// are 64 such chunks: H5Dread inflated them with zlib while holding the lock,
// which made every thread wait for every other thread's depth maps (4.4 ms
// each, ~1.2 ms with libdeflate), and the lock is still needed because
// Debian's HDF5 is not thread-safe.
struct RawChunks {
  std::vector<hsize_t> dims;   // dataset shape
  std::vector<hsize_t> chunk;  // chunk shape
  size_t element_size = 0;
  uint64_t chunk_bytes = 0;      // an inflated chunk (edges included)
  std::vector<hsize_t> offsets;  // rank coordinates per chunk
  std::vector<Bytes> stored;     // as stored (deflated unless masked)
  std::vector<uint32_t> filter_masks;
};

std::string ChunkName(const RawChunks& raw, size_t index) {
  const size_t rank = raw.dims.size();
  std::string text = "chunk at (";
  for (size_t d = 0; d < rank; ++d) {
    if (d > 0) text += ", ";
    text += std::to_string(raw.offsets[index * rank + d]);
  }
  return text + ")";
}

// The chunk layout of a dataset that is chunked with deflate as its only
// filter, stored little-endian (the memory order: the bytes need no
// conversion), with chunks and a chunk count inside the direct-read limits:
// *raw gets dims, chunk, element_size and chunk_bytes, *n_chunks the count.
// Returns false where H5Dread must do the work.
bool DirectChunkLayout(hid_t dset,
                       hid_t type,
                       const std::vector<hsize_t>& dims,
                       uint64_t array_bytes,
                       RawChunks* raw,
                       uint64_t* n_chunks) {
  const size_t element_size = H5Tget_size(type);
  if (element_size > 1 && H5Tget_order(type) != H5T_ORDER_LE) return false;
  Handle dcpl(H5Dget_create_plist(dset), H5Pclose);
  if (!dcpl.ok() || H5Pget_layout(dcpl.get()) != H5D_CHUNKED ||
      H5Pget_nfilters(dcpl.get()) != 1) {
    return false;
  }
  unsigned flags = 0;
  size_t n_values = 0;
  unsigned filter_config = 0;
  if (H5Pget_filter2(dcpl.get(),
                     0,
                     &flags,
                     &n_values,
                     nullptr,
                     0,
                     nullptr,
                     &filter_config) != H5Z_FILTER_DEFLATE) {
    return false;
  }
  const size_t rank = dims.size();
  std::vector<hsize_t> chunk(rank);
  if (H5Pget_chunk(dcpl.get(), static_cast<int>(rank), chunk.data()) !=
      static_cast<int>(rank)) {
    return false;
  }
  uint64_t chunk_bytes = element_size;
  uint64_t count = 1;
  for (size_t d = 0; d < rank; ++d) {
    if (chunk[d] == 0 || chunk[d] > kMaxDirectChunkBytes) return false;
    chunk_bytes *= chunk[d];
    count *= (dims[d] + chunk[d] - 1) / chunk[d];
    if (chunk_bytes > kMaxDirectChunkBytes || count > kMaxDirectChunks) {
      return false;
    }
  }
  if (chunk_bytes > std::max<uint64_t>(array_bytes, uint64_t{1} << 20)) {
    return false;
  }
  raw->dims = dims;
  raw->chunk = chunk;
  raw->element_size = element_size;
  raw->chunk_bytes = chunk_bytes;
  *n_chunks = count;
  return true;
}

// Reads the n_chunks stored chunks of the layout in *raw, in C order.
// Returns false at the first unallocated chunk (fill values to supply).
bool ReadStoredChunks(hid_t dset,
                      uint64_t n_chunks,
                      uint64_t file_size,
                      const fs::path& name,
                      const std::string& dataset,
                      RawChunks* raw) {
  const size_t rank = raw->dims.size();
  raw->offsets.reserve(n_chunks * rank);
  raw->stored.reserve(n_chunks);
  raw->filter_masks.reserve(n_chunks);
  std::vector<hsize_t> offset(rank, 0);
  uint64_t stored_total = 0;
  for (uint64_t i = 0; i < n_chunks; ++i) {
    hsize_t size = 0;
    if (H5Dget_chunk_storage_size(dset, offset.data(), &size) < 0 ||
        size == 0) {
      return false;  // unallocated (fill value) or unknown: the library's job
    }
    stored_total += size;
    if (stored_total > file_size) {
      throw FileError(name,
                      "HDF5 dataset '" + dataset +
                          "': its chunks claim more bytes than the file has");
    }
    Bytes bytes(static_cast<size_t>(size));
    uint32_t mask = 0;
    if (H5Dread_chunk(dset, H5P_DEFAULT, offset.data(), &mask, bytes.data()) <
        0) {
      throw FileError(name,
                      "HDF5 dataset '" + dataset +
                          "': cannot read a stored chunk (corrupt or "
                          "truncated)");
    }
    raw->offsets.insert(raw->offsets.end(), offset.begin(), offset.end());
    raw->stored.push_back(std::move(bytes));
    raw->filter_masks.push_back(mask);
    // Next chunk in C order.
    for (size_t d = rank; d-- > 0;) {
      offset[d] += raw->chunk[d];
      if (offset[d] < raw->dims[d]) break;
      offset[d] = 0;
    }
  }
  return true;
}

// Reads the raw chunks into *raw when the dataset's layout allows it
// (DirectChunkLayout) and every chunk is allocated. Returns false, touching
// nothing, where H5Dread must do the work (always when raw is null).
bool ReadRawChunks(hid_t dset,
                   hid_t type,
                   const std::vector<hsize_t>& dims,
                   uint64_t array_bytes,
                   uint64_t file_size,
                   const fs::path& name,
                   const std::string& dataset,
                   RawChunks* raw) {
  if (raw == nullptr || dims.empty() || array_bytes == 0) {
    return false;
  }
  RawChunks r;
  uint64_t n_chunks = 0;
  if (!DirectChunkLayout(dset, type, dims, array_bytes, &r, &n_chunks) ||
      !ReadStoredChunks(dset, n_chunks, file_size, name, dataset, &r)) {
    return false;
  }
  *raw = std::move(r);
  return true;
}

// Inflates the chunks (in parallel) into array.data, C order. Throws
// FileError naming the chunk that does not inflate to its size.
void InflateChunks(const fs::path& name,
                   const std::string& dataset,
                   const RawChunks& raw,
                   Array& array) {
  const size_t rank = raw.dims.size();
  if (raw.stored.empty()) return;
  // Strides in elements: the array's and a chunk's.
  std::vector<uint64_t> array_stride(rank, 1), chunk_stride(rank, 1);
  for (size_t d = rank - 1; d-- > 0;) {
    array_stride[d] = array_stride[d + 1] * raw.dims[d + 1];
    chunk_stride[d] = chunk_stride[d + 1] * raw.chunk[d + 1];
  }
  tbb::parallel_for(
      tbb::blocked_range<size_t>(0, raw.stored.size()),
      [&](const tbb::blocked_range<size_t>& range) {
        Bytes inflated(static_cast<size_t>(raw.chunk_bytes));
        std::vector<hsize_t> extent(rank), index(rank);
        for (size_t c = range.begin(); c != range.end(); ++c) {
          const Bytes& stored = raw.stored[c];
          const uint8_t* source = inflated.data();
          if (raw.filter_masks[c] & 1u) {
            // The deflate filter was skipped for this chunk: stored as is.
            if (stored.size() != raw.chunk_bytes) {
              throw FileError(name,
                              "HDF5 dataset '" + dataset +
                                  "': " + ChunkName(raw, c) +
                                  " is stored unfiltered "
                                  "with the wrong size");
            }
            source = stored.data();
          } else {
            if (!InflateZlibExact(stored, inflated.data(), inflated.size())) {
              throw FileError(name,
                              "HDF5 dataset '" + dataset + "': " +
                                  ChunkName(raw, c) + " does not inflate to " +
                                  std::to_string(inflated.size()) +
                                  " bytes (corrupt deflate stream)");
            }
          }
          // Copy the chunk's part inside the dataset, one innermost run at
          // a time (edge chunks are stored whole and clipped here).
          const hsize_t* offset = raw.offsets.data() + c * rank;
          for (size_t d = 0; d < rank; ++d) {
            extent[d] = std::min(raw.chunk[d], raw.dims[d] - offset[d]);
            index[d] = 0;
          }
          const size_t run =
              static_cast<size_t>(extent[rank - 1]) * raw.element_size;
          while (true) {
            uint64_t from = 0, to = 0;
            for (size_t d = 0; d < rank; ++d) {
              from += index[d] * chunk_stride[d];
              to += (offset[d] + index[d]) * array_stride[d];
            }
            std::memcpy(array.data.data() + to * raw.element_size,
                        source + from * raw.element_size,
                        run);
            size_t d = rank - 1;
            while (d-- > 0) {
              if (++index[d] < extent[d]) break;
              index[d] = 0;
            }
            if (d == static_cast<size_t>(-1)) break;
          }
        }
      });
}

// The array element type of a dataset's stored type: integers of 1 to 8
// bytes and IEEE binary16 / 32 / 64.
DType ElementDType(hid_t type,
                   const fs::path& name,
                   const std::string& dataset) {
  const H5T_class_t type_class = H5Tget_class(type);
  const size_t size = H5Tget_size(type);
  std::optional<DType> dtype;
  if (type_class == H5T_INTEGER) {
    const bool is_signed = H5Tget_sign(type) == H5T_SGN_2;
    dtype = DTypeFromKind(is_signed ? 'i' : 'u', size);
  } else if (type_class == H5T_FLOAT) {
    if ((size == 2 && IsIeeeHalf(type)) ||
        ((size == 4 || size == 8) && IsIeeeFloat(type, size))) {
      dtype = DTypeFromKind('f', size);
    }
  }
  if (!dtype) {
    throw FileError(name,
                    "HDF5 dataset '" + dataset +
                        "' has an unsupported element type (class " +
                        std::to_string(static_cast<int>(type_class)) + ", " +
                        std::to_string(size) + " bytes)");
  }
  return *dtype;
}

H5D_layout_t StorageLayout(hid_t dset) {
  Handle dcpl(H5Dget_create_plist(dset), H5Pclose);
  return dcpl.ok() ? H5Pget_layout(dcpl.get()) : H5D_LAYOUT_ERROR;
}

// The dataset's shape (at most kMaxRank dimensions) into *dims and
// array->shape; returns the array's size in bytes, checked against the
// limit and against what the stored bytes can expand to.
uint64_t CheckedShape(hid_t dset,
                      hid_t space,
                      size_t element_size,
                      uint64_t file_size,
                      const fs::path& name,
                      const std::string& dataset,
                      std::vector<hsize_t>* dims,
                      Array* array) {
  const int rank = H5Sget_simple_extent_ndims(space);
  if (rank < 0 || rank > kMaxRank) {
    throw FileError(name,
                    "HDF5 dataset '" + dataset + "' has rank " +
                        std::to_string(rank) + ", at most 8 supported");
  }
  dims->resize(static_cast<size_t>(rank));
  if (rank > 0 && H5Sget_simple_extent_dims(space, dims->data(), nullptr) < 0) {
    throw FileError(name, "HDF5 dataset '" + dataset + "': unreadable shape");
  }
  uint64_t bytes = element_size;
  for (hsize_t d : *dims) {
    if (d != 0 && bytes > kMaxArrayBytes / d) {
      bytes = kMaxArrayBytes + 1;
      break;
    }
    bytes *= d;
    array->shape.push_back(static_cast<int64_t>(d));
  }
  const uint64_t stored = H5Dget_storage_size(dset);
  const uint64_t justified = std::min(stored, file_size) * kMaxExpansion + 4096;
  // Compact data lives in the object header and libhdf5 1.10 copies the
  // declared size out of it unchecked, so it must hold every byte.
  if (bytes > kMaxArrayBytes || bytes > justified ||
      (StorageLayout(dset) == H5D_COMPACT && stored < bytes)) {
    std::string shape;
    for (size_t i = 0; i < dims->size(); ++i) {
      if (i > 0) shape += "x";
      shape += std::to_string((*dims)[i]);
    }
    throw FileError(name,
                    "HDF5 dataset '" + dataset + "' declares shape " + shape +
                        " (" + std::to_string(bytes) +
                        " bytes), more than its " + std::to_string(stored) +
                        " stored bytes can hold");
  }
  return bytes;
}

// The dataset's array; chunks read directly are left in *raw for the caller
// to inflate after the lock (with raw null, H5Dread reads everything).
Array ReadFromFile(hid_t file,
                   const fs::path& name,
                   const std::string& dataset,
                   uint64_t file_size,
                   RawChunks* raw) {
  if (H5Lexists(file, dataset.c_str(), H5P_DEFAULT) <= 0) {
    throw FileError(name, "HDF5 file has no dataset '" + dataset + "'");
  }
  Handle dset(H5Dopen2(file, dataset.c_str(), H5P_DEFAULT), H5Dclose);
  if (!dset.ok()) {
    throw FileError(
        name, WithHdf5Error("cannot open HDF5 dataset '" + dataset + "'"));
  }
  Handle type(H5Dget_type(dset.get()), H5Tclose);
  Handle space(H5Dget_space(dset.get()), H5Sclose);
  if (!type.ok() || !space.ok()) {
    throw FileError(name,
                    "HDF5 dataset '" + dataset + "': unreadable type or shape");
  }
  Array array;
  array.dtype = ElementDType(type.get(), name, dataset);
  std::vector<hsize_t> dims;
  const uint64_t bytes = CheckedShape(dset.get(),
                                      space.get(),
                                      H5Tget_size(type.get()),
                                      file_size,
                                      name,
                                      dataset,
                                      &dims,
                                      &array);
  // Memory type = the stored type in little-endian order: no value conversion.
  Handle mem_type(H5Tcopy(type.get()), H5Tclose);
  if (!mem_type.ok() || H5Tset_order(mem_type.get(), H5T_ORDER_LE) < 0) {
    throw FileError(name,
                    "HDF5 dataset '" + dataset + "': cannot set memory type");
  }
  array.data.resize(static_cast<size_t>(bytes));
  if (ReadRawChunks(
          dset.get(), type.get(), dims, bytes, file_size, name, dataset, raw)) {
    return array;  // the caller inflates, after the lock
  }
  if (bytes > 0 && H5Dread(dset.get(),
                           mem_type.get(),
                           H5S_ALL,
                           H5S_ALL,
                           H5P_DEFAULT,
                           array.data.data()) < 0) {
    throw FileError(name,
                    WithHdf5Error("HDF5 dataset '" + dataset +
                                  "': read failed (corrupt or truncated "
                                  "data, or a missing filter)"));
  }
  return array;
}

cv::Mat ToMatChecked(const Array& array,
                     const fs::path& name,
                     const std::string& dataset,
                     size_t rank,
                     int64_t channels,
                     bool require_float16) {
  if (array.shape.size() != rank || (rank == 3 && array.shape[2] != channels)) {
    throw FileError(name,
                    "dataset '" + dataset + "' has shape " +
                        array.ShapeString() + ", expected " +
                        (rank == 2 ? std::string("HxW")
                                   : "HxWx" + std::to_string(channels)));
  }
  if (require_float16 && array.dtype != DType::kFloat16) {
    throw FileError(name,
                    "dataset '" + dataset + "' is " +
                        std::string(DTypeName(array.dtype)) +
                        ", expected float16");
  }
  if (DTypeKind(array.dtype) != 'f') {
    throw FileError(name,
                    "dataset '" + dataset + "' is " +
                        std::string(DTypeName(array.dtype)) +
                        ", expected a floating-point type");
  }
  return ArrayToMat(array, name, CV_32F);
}

herr_t CollectDataset(hid_t,
                      const char* obj_name,
                      const H5O_info_t* info,
                      void* out) {
  if (info->type == H5O_TYPE_DATASET && std::string(obj_name) != ".") {
    static_cast<std::vector<std::string>*>(out)->push_back(obj_name);
  }
  return 0;
}

// Opens `path` read-only; the caller holds Hdf5Mutex().
Handle OpenHdf5File(const fs::path& path) {
  SilenceHdf5Errors();
  if (H5Fis_hdf5(path.c_str()) <= 0) {
    throw FileError(path, "bad magic: not an HDF5 file");
  }
  Handle file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (!file.ok()) {
    throw FileError(path,
                    WithHdf5Error("cannot open HDF5 file (corrupt or "
                                  "truncated)"));
  }
  return file;
}

}  // namespace

bool HasHdf5Signature(ByteSpan bytes) {
  static constexpr uint8_t kSig[8] = {
      0x89, 'H', 'D', 'F', '\r', '\n', 0x1a, '\n'};
  return bytes.size() >= 8 && std::equal(kSig, kSig + 8, bytes.begin());
}

Array ReadHdf5Dataset(const fs::path& path, const std::string& dataset) {
  // An archive member (formats/source_tree.h) is read as an in-memory image.
  if (ResolveArchiveMember(path)) {
    return ReadHdf5Dataset(ReadFileBytes(path), path, dataset);
  }
  return internal::ReadHdf5Dataset(
      path, dataset, internal::Hdf5Reads::kDirectChunks);
}

namespace internal {

Array ReadHdf5Dataset(const fs::path& path,
                      const std::string& dataset,
                      Hdf5Reads reads) {
  CheckRegularFile(path);
  std::error_code ec;
  const uint64_t file_size = fs::file_size(path, ec);
  RawChunks raw;
  Array array;
  {
    std::lock_guard<std::mutex> lock(Hdf5Mutex());
    const Handle file = OpenHdf5File(path);
    array = ReadFromFile(file.get(),
                         path,
                         dataset,
                         file_size,
                         reads == Hdf5Reads::kDirectChunks ? &raw : nullptr);
  }
  InflateChunks(path, dataset, raw, array);
  return array;
}

}  // namespace internal

Array ReadHdf5Dataset(ByteSpan bytes,
                      const fs::path& name,
                      const std::string& dataset) {
  if (bytes.empty()) throw FileError(name, "empty file, expected HDF5");
  if (!HasHdf5Signature(bytes))
    throw FileError(name, "bad magic: not an HDF5 file");
  RawChunks raw;
  Array array;
  {
    std::lock_guard<std::mutex> lock(Hdf5Mutex());
    SilenceHdf5Errors();
    Handle fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
    if (!fapl.ok() || H5Pset_fapl_core(fapl.get(), 1 << 16, false) < 0 ||
        H5Pset_file_image(
            fapl.get(), const_cast<uint8_t*>(bytes.data()), bytes.size()) < 0) {
      throw FileError(name, "cannot set up an in-memory HDF5 file");
    }
    Handle file(H5Fopen("panconvert-memory-image", H5F_ACC_RDONLY, fapl.get()),
                H5Fclose);
    if (!file.ok()) {
      throw FileError(name,
                      WithHdf5Error("cannot open HDF5 file (corrupt or "
                                    "truncated)"));
    }
    array = ReadFromFile(file.get(), name, dataset, bytes.size(), &raw);
  }
  InflateChunks(name, dataset, raw, array);
  return array;
}

std::vector<std::string> ListHdf5Datasets(const fs::path& path) {
  CheckRegularFile(path);
  std::lock_guard<std::mutex> lock(Hdf5Mutex());
  const Handle file = OpenHdf5File(path);
  std::vector<std::string> names;
  if (H5Ovisit(file.get(), H5_INDEX_NAME, H5_ITER_INC, CollectDataset, &names) <
      0) {
    throw FileError(path, "cannot list HDF5 objects (corrupt file)");
  }
  std::sort(names.begin(), names.end());
  return names;
}

namespace {

// The little-endian file type an array's element type is written as
// (float16 starts from float32 and gets binary16's fields).
hid_t FileBaseType(DType dtype) {
  hid_t base = H5T_STD_U8LE;
  switch (dtype) {
    case DType::kBool:
    case DType::kUInt8:
      base = H5T_STD_U8LE;
      break;
    case DType::kInt8:
      base = H5T_STD_I8LE;
      break;
    case DType::kUInt16:
      base = H5T_STD_U16LE;
      break;
    case DType::kInt16:
      base = H5T_STD_I16LE;
      break;
    case DType::kUInt32:
      base = H5T_STD_U32LE;
      break;
    case DType::kInt32:
      base = H5T_STD_I32LE;
      break;
    case DType::kUInt64:
      base = H5T_STD_U64LE;
      break;
    case DType::kInt64:
      base = H5T_STD_I64LE;
      break;
    case DType::kFloat16:
    case DType::kFloat32:
      base = H5T_IEEE_F32LE;
      break;
    case DType::kFloat64:
      base = H5T_IEEE_F64LE;
      break;
  }
  return base;
}

}  // namespace

void WriteHdf5Dataset(const fs::path& path,
                      const std::string& dataset,
                      const Array& array,
                      int gzip_level) {
  if (array.data.size() !=
      static_cast<size_t>(array.NumElements()) * DTypeSize(array.dtype)) {
    throw std::invalid_argument(
        "WriteHdf5Dataset: data size does not match shape");
  }
  std::lock_guard<std::mutex> lock(Hdf5Mutex());
  SilenceHdf5Errors();
  Handle file(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT),
              H5Fclose);
  if (!file.ok()) throw FileError(path, "cannot create HDF5 file");
  const hid_t base = FileBaseType(array.dtype);
  Handle type(H5Tcopy(base), H5Tclose);
  if (array.dtype == DType::kFloat16) {
    // IEEE binary16: sign 15, exponent 10..14 (bias 15), mantissa 0..9.
    H5Tset_fields(type.get(), 15, 10, 5, 0, 10);
    H5Tset_size(type.get(), 2);
    H5Tset_ebias(type.get(), 15);
  }
  std::vector<hsize_t> dims(array.shape.begin(), array.shape.end());
  Handle space(
      H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr),
      H5Sclose);
  Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  if (gzip_level > 0 && !dims.empty()) {
    std::vector<hsize_t> chunk = dims;
    for (hsize_t& c : chunk)
      c = std::max<hsize_t>(1, std::min<hsize_t>(c, 256));
    H5Pset_chunk(dcpl.get(), static_cast<int>(chunk.size()), chunk.data());
    H5Pset_deflate(dcpl.get(), static_cast<unsigned>(gzip_level));
  }
  Handle dset(H5Dcreate2(file.get(),
                         dataset.c_str(),
                         type.get(),
                         space.get(),
                         H5P_DEFAULT,
                         dcpl.get(),
                         H5P_DEFAULT),
              H5Dclose);
  if (!dset.ok() || H5Dwrite(dset.get(),
                             type.get(),
                             H5S_ALL,
                             H5S_ALL,
                             H5P_DEFAULT,
                             array.data.data()) < 0) {
    throw FileError(path, "cannot write HDF5 dataset '" + dataset + "'");
  }
}

cv::Mat ReadHypersimDepth(const fs::path& path) {
  return ToMatChecked(ReadHdf5Dataset(path, "dataset"),
                      path,
                      "dataset",
                      2,
                      1,
                      /*require_float16=*/true);
}

cv::Mat ReadMegaDepthDepth(const fs::path& path) {
  return ToMatChecked(
      ReadHdf5Dataset(path, "depth"), path, "depth", 2, 1, false);
}

cv::Mat ReadSpringFlow(const fs::path& path) {
  return ToMatChecked(ReadHdf5Dataset(path, "flow"), path, "flow", 3, 2, false);
}

cv::Mat ReadSpringDisparity(const fs::path& path) {
  return ToMatChecked(
      ReadHdf5Dataset(path, "disparity"), path, "disparity", 2, 1, false);
}

}  // namespace panconvert
