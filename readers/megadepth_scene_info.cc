#include "readers/megadepth_scene_info.h"

#include "formats/binary_io.h"
#include "formats/file_error.h"
#include "formats/npz.h"
#include "formats/pickle.h"
#include "readers/reader.h"

#include <algorithm>
#include <stdexcept>
#include <system_error>

namespace panconvert {

namespace fs = std::filesystem;

namespace {

using Kind = PickleValue::Kind;

constexpr std::string_view kSfmFolder = "Undistorted_SfM";

const PickleValue& Member(const fs::path& file,
                          const PickleValue& dict,
                          const char* key) {
  const PickleValue* value = dict.Find(key);
  if (value == nullptr) {
    throw FileError(file, std::string("scene-info index has no '") + key + "'");
  }
  return *value;
}

// Per-image arrays are object arrays (or, in a re-saved index, lists).
const std::vector<PickleValue>& Entries(const fs::path& file,
                                        const PickleValue& value,
                                        const char* key,
                                        size_t count) {
  if ((value.kind != Kind::kObjectArray && value.kind != Kind::kList) ||
      (count != 0 && value.items.size() != count)) {
    throw FileError(file,
                    std::string("'") + key +
                        "' is not an object array of one entry per image "
                        "(found " +
                        std::string(PickleKindName(value.kind)) + " of " +
                        std::to_string(value.items.size()) + ")");
  }
  return value.items;
}

Matrix3d Matrix3From(const fs::path& file, const PickleValue& v, size_t i) {
  if (v.kind != Kind::kArray || v.array.NumElements() != 9 ||
      DTypeKind(v.array.dtype) != 'f') {
    throw FileError(
        file, "intrinsics[" + std::to_string(i) + "] is not a 3x3 float array");
  }
  Matrix3d m;
  for (int k = 0; k < 9; ++k) m(k / 3, k % 3) = v.array.GetAsDouble(k);
  return m;
}

Matrix4d Matrix4From(const fs::path& file, const PickleValue& v, size_t i) {
  if (v.kind != Kind::kArray || v.array.NumElements() != 16 ||
      DTypeKind(v.array.dtype) != 'f') {
    throw FileError(
        file, "poses[" + std::to_string(i) + "] is not a 4x4 float array");
  }
  Matrix4d m;
  for (int k = 0; k < 16; ++k) m(k / 4, k % 4) = v.array.GetAsDouble(k);
  return m;
}

// 'Undistorted_SfM/<scene>/images/<name>' into scene and name; refuses
// paths that could leave the root.
void SplitImagePath(const fs::path& file,
                    size_t i,
                    MegaDepthIndexImage& image) {
  const fs::path path(image.image_path);
  std::vector<std::string> parts;
  for (const fs::path& part : path) parts.push_back(part.string());
  const fs::path depth(image.depth_path);
  bool escapes = path.is_absolute() || depth.is_absolute() ||
                 image.depth_path.empty() ||
                 std::find(parts.begin(), parts.end(), "..") != parts.end();
  for (const fs::path& part : depth) escapes = escapes || part == "..";
  if (escapes || parts.size() < 4 || parts[0] != kSfmFolder ||
      parts[2] != "images") {
    throw FileError(file,
                    "image_paths[" + std::to_string(i) + "] = '" +
                        image.image_path + "' (depth '" + image.depth_path +
                        "') is not a relative "
                        "Undistorted_SfM/<scene>/images/<name> path");
  }
  image.scene = parts[1];
  fs::path name;
  for (size_t k = 3; k < parts.size(); ++k) name /= parts[k];
  image.name = name.generic_string();
}

MegaDepthIndexImage IndexImage(const fs::path& file,
                               size_t i,
                               const PickleValue& image_path,
                               const PickleValue& depth_path,
                               const PickleValue& k,
                               const PickleValue& pose) {
  if (image_path.kind != Kind::kStr || depth_path.kind != Kind::kStr) {
    throw FileError(
        file,
        "image " + std::to_string(i) + " of a pair has no image or depth path");
  }
  MegaDepthIndexImage image;
  image.image_path = image_path.text;
  image.depth_path = depth_path.text;
  SplitImagePath(file, i, image);
  try {
    const Matrix3d K = Matrix3From(file, k, i);
    // COLMAP's pixel-centre principal point to our integer-centre one, as
    // the COLMAP path converts the cameras of the model.
    if (K(0, 1) != 0.0 || K(1, 0) != 0.0 || K(2, 0) != 0.0 || K(2, 1) != 0.0 ||
        K(2, 2) != 1.0 || !(K(0, 0) > 0.0) || !(K(1, 1) > 0.0) ||
        !K.allFinite()) {
      throw std::invalid_argument(
          "intrinsics is not [fx 0 cx; 0 fy cy; 0 0 1] with fx, fy > 0");
    }
    image.camera.fx = K(0, 0);
    image.camera.fy = K(1, 1);
    image.camera.cx = K(0, 2) - 0.5;
    image.camera.cy = K(1, 2) - 0.5;
    image.cam_from_world = Rigid3d::FromMatrix(Matrix4From(file, pose, i));
  } catch (const std::invalid_argument& e) {
    throw FileError(file, "image " + std::to_string(i) + ": " + e.what());
  }
  return image;
}

// ((i, j), score, central_matches): (i, j) an int array or tuple of two.
MegaDepthIndexPair IndexPair(const fs::path& file,
                             size_t p,
                             const PickleValue& info,
                             size_t images) {
  const auto fail = [&](const std::string& what) {
    throw FileError(file, "pair_infos[" + std::to_string(p) + "]: " + what);
  };
  if ((info.kind != Kind::kTuple && info.kind != Kind::kList) ||
      info.items.size() < 2) {
    fail("not a tuple ((i, j), overlap, ...)");
  }
  const PickleValue& ij = info.items[0];
  int64_t i = -1, j = -1;
  if (ij.kind == Kind::kArray && ij.array.NumElements() == 2 &&
      (DTypeKind(ij.array.dtype) == 'i' || DTypeKind(ij.array.dtype) == 'u')) {
    i = static_cast<int64_t>(ij.array.GetAsDouble(0));
    j = static_cast<int64_t>(ij.array.GetAsDouble(1));
  } else if ((ij.kind == Kind::kTuple || ij.kind == Kind::kList) &&
             ij.items.size() == 2 && ij.items[0].kind == Kind::kInt &&
             ij.items[1].kind == Kind::kInt) {
    i = ij.items[0].integer;
    j = ij.items[1].integer;
  } else {
    fail("(i, j) is not two integers");
  }
  if (i < 0 || j < 0 || static_cast<size_t>(i) >= images ||
      static_cast<size_t>(j) >= images || i == j) {
    fail("image indices (" + std::to_string(i) + ", " + std::to_string(j) +
         ") out of range for " + std::to_string(images) + " images");
  }
  const PickleValue& score = info.items[1];
  if (score.kind != Kind::kFloat && score.kind != Kind::kInt) {
    fail("overlap score is not a number");
  }
  MegaDepthIndexPair pair;
  pair.index0 = static_cast<size_t>(i);
  pair.index1 = static_cast<size_t>(j);
  pair.score = score.kind == Kind::kFloat ? score.number
                                          : static_cast<double>(score.integer);
  return pair;
}

// pair_infos as one tuple per pair: a list of tuples (LoFTR's pickles) or,
// in an .npz, the object array numpy makes of that list: 1-D of tuples, or
// 2-D (pairs x 3) when numpy split the tuples into columns.
std::vector<PickleValue> PairRows(const fs::path& file,
                                  const PickleValue& pair_infos) {
  const bool table = pair_infos.kind == Kind::kObjectArray &&
                     pair_infos.array.shape.size() == 2;
  if (pair_infos.kind == Kind::kList ||
      (pair_infos.kind == Kind::kObjectArray &&
       pair_infos.array.shape.size() == 1)) {
    return pair_infos.items;
  }
  if (!table || pair_infos.array.shape[1] < 2) {
    throw FileError(file,
                    "'pair_infos' is not a list of (pair, overlap, ...) or "
                    "an object array of such rows");
  }
  const auto columns = static_cast<size_t>(pair_infos.array.shape[1]);
  std::vector<PickleValue> rows;
  for (size_t k = 0; k + columns <= pair_infos.items.size(); k += columns) {
    rows.push_back(PickleSequence(
        Kind::kTuple,
        std::vector<PickleValue>(pair_infos.items.begin() + k,
                                 pair_infos.items.begin() + k + columns)));
  }
  return rows;
}

}  // namespace

MegaDepthSceneInfo ReadMegaDepthSceneInfo(const fs::path& path) {
  const Bytes bytes = ReadFileBytes(path);
  const PickleValue dict =
      LooksLikeZip(bytes) ? ReadNpz(bytes, path) : ReadPickle(bytes, path);
  if (dict.kind != Kind::kDict) {
    throw FileError(path,
                    "scene-info index is a " +
                        std::string(PickleKindName(dict.kind)) +
                        ", not a dict");
  }
  const auto& image_paths =
      Entries(path, Member(path, dict, "image_paths"), "image_paths", 0);
  const size_t count = image_paths.size();
  const auto& depth_paths =
      Entries(path, Member(path, dict, "depth_paths"), "depth_paths", count);
  const auto& intrinsics =
      Entries(path, Member(path, dict, "intrinsics"), "intrinsics", count);
  const auto& poses =
      Entries(path, Member(path, dict, "poses"), "poses", count);
  if (dict.Find("pair_infos") == nullptr &&
      dict.Find("overlap_matrix") != nullptr) {
    throw FileError(path,
                    "a D2-Net scene_info (overlap_matrix, no pair_infos) is "
                    "not read: its versions define the overlap differently; "
                    "convert the scene from its Undistorted_SfM model");
  }
  const std::vector<PickleValue> rows =
      PairRows(path, Member(path, dict, "pair_infos"));
  MegaDepthSceneInfo info;
  info.file = path;
  info.images.resize(count);
  for (size_t p = 0; p < rows.size(); ++p) {
    const MegaDepthIndexPair pair = IndexPair(path, p, rows[p], count);
    for (size_t i : {pair.index0, pair.index1}) {
      if (info.images[i]) continue;
      info.images[i] = IndexImage(
          path, i, image_paths[i], depth_paths[i], intrinsics[i], poses[i]);
    }
    info.pairs.push_back(pair);
  }
  return info;
}

std::vector<fs::path> FindMegaDepthSceneInfoFiles(const fs::path& root) {
  std::vector<fs::path> files;
  std::error_code error;
  for (const fs::path& dir : ListDirectory(root)) {
    if (!fs::is_directory(dir, error) ||
        dir.filename().string().find("scene_info") == std::string::npos) {
      continue;
    }
    for (const fs::path& file : ListDirectory(dir)) {
      if (file.extension() == ".npz" && fs::is_regular_file(file, error)) {
        files.push_back(file);
      }
    }
  }
  std::sort(files.begin(), files.end());
  return files;
}

}  // namespace panconvert
