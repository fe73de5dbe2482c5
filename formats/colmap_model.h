#pragma once

// COLMAP sparse models (MegaDepth / D2-Net undistorted reconstructions):
// cameras, images and points3D, in the text (cameras.txt, images.txt,
// points3D.txt) and binary (cameras.bin, images.bin, points3D.bin) layouts
// of COLMAP's reconstruction I/O.
//
//  cameras.txt   CAMERA_ID MODEL WIDTH HEIGHT PARAMS...
//  images.txt    IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME
//                then one line of (X Y POINT3D_ID) triples, -1 = none
//  points3D.txt  POINT3D_ID X Y Z R G B ERROR (IMAGE_ID POINT2D_IDX)...
//  *.bin         little-endian: uint64 count, then per record
//                cameras: uint32 id, int32 model id, uint64 width, height,
//                         float64 params[model's count]
//                images:  uint32 id, float64 qw qx qy qz tx ty tz, uint32
//                         camera id, NUL-terminated name, uint64 n, n x
//                         (float64 x, y, uint64 point3D id, 2^64-1 = none)
//                points:  uint64 id, float64 xyz, uint8 rgb, float64
//                         error, uint64 n, n x (uint32 image id, uint32 idx)
// Poses are cam_from_world with a scalar-first quaternion; pixel centres are
// at half-integers (first pixel centre (0.5, 0.5)). Counts are checked
// against the bytes left before anything is reserved. See
// docs/formats.md#colmap.

#include "core/camera.h"
#include "core/pose.h"
#include "formats/binary_io.h"

#include <array>
#include <cstdint>
#include <filesystem>
#include <istream>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

namespace panconvert {

// COLMAP camera model names with their ids and parameter counts; nullopt for
// unknown names/ids.
struct ColmapModelInfo {
  int id;
  const char* name;
  int num_params;
};
std::optional<ColmapModelInfo> ColmapModelByName(const std::string& name);
std::optional<ColmapModelInfo> ColmapModelById(int id);

struct ColmapCamera {
  uint32_t camera_id = 0;
  std::string model;
  int64_t width = 0;
  int64_t height = 0;
  std::vector<double> params;

  // PINHOLE / SIMPLE_PINHOLE in our integer-centre convention (cx - 0.5,
  // cy - 0.5); nullopt for models with distortion.
  std::optional<PinholeCamera> ToPinhole() const;
};

inline constexpr uint64_t kColmapInvalidPoint3D = ~uint64_t{0};

struct ColmapImage {
  uint32_t image_id = 0;
  Vector4d qvec_wxyz = Vector4d(1, 0, 0, 0);
  Vector3d tvec = Vector3d::Zero();
  uint32_t camera_id = 0;
  std::string name;
  std::vector<Vector2d> points2D;
  std::vector<uint64_t> point3D_ids;  // kColmapInvalidPoint3D = none

  Rigid3d CamFromWorld() const;
};

struct ColmapTrackElement {
  uint32_t image_id = 0;
  uint32_t point2D_idx = 0;
};

struct ColmapPoint3D {
  uint64_t point3D_id = 0;
  Vector3d xyz = Vector3d::Zero();
  std::array<uint8_t, 3> rgb = {0, 0, 0};
  double error = 0.0;
  std::vector<ColmapTrackElement> track;
};

std::vector<ColmapCamera> ReadColmapCamerasText(
    std::istream& in, const std::filesystem::path& name);
std::vector<ColmapImage> ReadColmapImagesText(
    std::istream& in, const std::filesystem::path& name);
std::vector<ColmapPoint3D> ReadColmapPoints3DText(
    std::istream& in, const std::filesystem::path& name);
std::vector<ColmapCamera> ReadColmapCamerasBinary(
    ByteSpan bytes, const std::filesystem::path& name);
std::vector<ColmapImage> ReadColmapImagesBinary(
    ByteSpan bytes, const std::filesystem::path& name);
std::vector<ColmapPoint3D> ReadColmapPoints3DBinary(
    ByteSpan bytes, const std::filesystem::path& name);

// Path overloads: ".bin" = binary, anything else = text.
std::vector<ColmapCamera> ReadColmapCameras(const std::filesystem::path& path);
std::vector<ColmapImage> ReadColmapImages(const std::filesystem::path& path);
std::vector<ColmapPoint3D> ReadColmapPoints3D(
    const std::filesystem::path& path);

void WriteColmapCamerasText(std::ostream& out,
                            const std::vector<ColmapCamera>& cameras);
void WriteColmapImagesText(std::ostream& out,
                           const std::vector<ColmapImage>& images);
void WriteColmapPoints3DText(std::ostream& out,
                             const std::vector<ColmapPoint3D>& points);
Bytes EncodeColmapCamerasBinary(const std::vector<ColmapCamera>& cameras);
Bytes EncodeColmapImagesBinary(const std::vector<ColmapImage>& images);
Bytes EncodeColmapPoints3DBinary(const std::vector<ColmapPoint3D>& points);

}  // namespace panconvert
