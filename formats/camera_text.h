#pragma once

// Camera and pose text files of the datasets:
//  - Middlebury 2014 / ETH3D calib.txt: "key=value" lines; cam0/cam1 as
//    "[f 0 cx; 0 f cy; 0 0 1]", doffs (cx1 - cx0), baseline (mm), width,
//    height, ndisp, and optional vmin/vmax/isint/dyavg/dymax.
//  - TartanAir pose_left.txt / pose_right.txt: one line per frame,
//    "tx ty tz qx qy qz qw" (camera-to-world, NED axes, scalar-last
//    quaternion).
//  - Virtual KITTI 2 intrinsic.txt ("frame cameraID K[0,0] K[1,1] K[0,2]
//    K[1,2]") and extrinsic.txt ("frame cameraID r1,1 r1,2 r1,3 t1 ... 0 0 0
//    1" + rows of 16 numbers, a row-major 4x4 world-to-camera matrix in
//    OpenCV camera axes per the public loaders), each with one header line.
//  - SceneFlow (FlyingThings3D, Monkaa, Driving) camera_data.txt: blocks
//    "Frame <n>" / "L" + 16 numbers / "R" + 16 numbers, separated by blank
//    lines; each 16-number list a row-major 4x4 camera-to-world matrix with
//    Blender camera axes (x right, y up, z backward); see
//    docs/datasets/flyingthings3d.md for how that was established.
//  - Spring cam_data/intrinsics.txt: one row per frame (row i = frame i+1),
//    "fx fy cx cy" in pixels of the 1920x1080 images (read with np.loadtxt by
//    cv-stuttgart/spring_utils:pointcloud.py).
//  - KITTI calibration rows "key: v1 v2 ...": KITTI 2015
//    training/calib_cam_to_cam/NNNNNN.txt (calib_time, corner_dist, S_xx,
//    K_xx, D_xx, R_xx, T_xx, S_rect_xx, R_rect_xx, P_rect_xx) and KITTI 2012
//    training/calib/NNNNNN.txt (P0..P3, 3x4 row-major). Values that are not
//    numbers (calib_time's date) are kept as text.
// Each reader has a stream overload (parsing, classic locale) and a path
// overload. Values are returned as stored; conventions are converted by the
// dataset readers with the named functions of core/pose.h. See
// docs/formats.md#camera-text-files.

#include "core/pose.h"
#include "core/types.h"

#include <filesystem>
#include <istream>
#include <map>
#include <optional>
#include <ostream>
#include <string>
#include <utility>
#include <vector>

namespace panconvert {

struct MiddleburyCalib {
  Matrix3d cam0 = Matrix3d::Identity();
  Matrix3d cam1 = Matrix3d::Identity();
  double doffs = 0.0;
  double baseline = 0.0;  // millimetres
  int width = 0;
  int height = 0;
  std::optional<int> ndisp;
  // Every key as stored (including the ones above), for provenance.
  std::map<std::string, std::string> entries;
};

MiddleburyCalib ReadMiddleburyCalib(std::istream& in,
                                    const std::filesystem::path& name);
MiddleburyCalib ReadMiddleburyCalib(const std::filesystem::path& path);
void WriteMiddleburyCalib(std::ostream& out, const MiddleburyCalib& calib);

struct TartanAirPose {
  Vector3d position = Vector3d::Zero();                     // tx ty tz
  Vector4d quaternion_xyzw = Vector4d(0.0, 0.0, 0.0, 1.0);  // as stored

  // world_from_cam in NED camera axes (the stored convention).
  Rigid3d WorldFromCamNed() const;
  // cam_from_world in OpenCV axes (core/pose.h conversion).
  Rigid3d CamFromWorld() const;
};

std::vector<TartanAirPose> ReadTartanAirPoses(
    std::istream& in, const std::filesystem::path& name);
std::vector<TartanAirPose> ReadTartanAirPoses(
    const std::filesystem::path& path);
void WriteTartanAirPoses(std::ostream& out,
                         const std::vector<TartanAirPose>& poses);

struct Vkitti2Intrinsics {
  int frame = 0;
  int camera = 0;
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0;
};

struct Vkitti2Extrinsics {
  int frame = 0;
  int camera = 0;
  Matrix4d matrix = Matrix4d::Identity();  // as stored (row-major 4x4)

  // The stored matrix read as world-to-camera in OpenCV axes. Throws
  // std::invalid_argument when it is not a rigid transform (1e-6).
  Rigid3d CamFromWorld() const;
};

std::vector<Vkitti2Intrinsics> ReadVkitti2Intrinsics(
    std::istream& in, const std::filesystem::path& name);
std::vector<Vkitti2Intrinsics> ReadVkitti2Intrinsics(
    const std::filesystem::path& path);
void WriteVkitti2Intrinsics(std::ostream& out,
                            const std::vector<Vkitti2Intrinsics>& rows);

std::vector<Vkitti2Extrinsics> ReadVkitti2Extrinsics(
    std::istream& in, const std::filesystem::path& name);
std::vector<Vkitti2Extrinsics> ReadVkitti2Extrinsics(
    const std::filesystem::path& path);
// Writes the header line of the shipped files ("frame cameraID r1,1 r1,2
// r1,3 t1 r2,1 ... t3 0 0 0 1") and one row per entry.
void WriteVkitti2Extrinsics(std::ostream& out,
                            const std::vector<Vkitti2Extrinsics>& rows);

// One "Frame" block of camera_data.txt.
struct SceneFlowCameraFrame {
  int frame = 0;
  // As stored: camera-to-world, Blender camera axes, row-major.
  Matrix4d left = Matrix4d::Identity();
  Matrix4d right = Matrix4d::Identity();

  // cam_from_world in OpenCV axes (core/pose.h conversion of a c2w pose with
  // kOpenGL axes). The stored rotation, printed from float32, is
  // orthonormal only to ~1e-6; it is projected onto the nearest rotation.
  Rigid3d LeftCamFromWorld() const;
  Rigid3d RightCamFromWorld() const;
};

// Frames in file order. Throws FileError (name, line) on a malformed block,
// a non-finite value, a last row other than (0, 0, 0, 1), a rotation block
// that is not a rotation to 1e-3, a repeated frame number, a file that ends
// inside a block, or a file without frames.
std::vector<SceneFlowCameraFrame> ReadSceneFlowCameraData(
    std::istream& in, const std::filesystem::path& name);
std::vector<SceneFlowCameraFrame> ReadSceneFlowCameraData(
    const std::filesystem::path& path);
void WriteSceneFlowCameraData(std::ostream& out,
                              const std::vector<SceneFlowCameraFrame>& frames);

// One row of Spring's intrinsics.txt.
struct SpringIntrinsics {
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0;
};

// Rows in file order (row i = frame i + 1). Throws FileError (name, line) on
// a row without exactly 4 numbers, a non-finite value, fx or fy <= 0, or a
// file without rows.
std::vector<SpringIntrinsics> ReadSpringIntrinsics(
    std::istream& in, const std::filesystem::path& name);
std::vector<SpringIntrinsics> ReadSpringIntrinsics(
    const std::filesystem::path& path);
void WriteSpringIntrinsics(std::ostream& out,
                           const std::vector<SpringIntrinsics>& rows);

// A KITTI calibration file: its "key: value" rows as stored.
struct KittiCalib {
  std::filesystem::path name;
  std::vector<std::pair<std::string, std::string>> rows;  // file order
  std::map<std::string, size_t> line_of;                  // key -> line

  bool Has(const std::string& key) const { return line_of.count(key) > 0; }
  // Row `key` as a 3x4 row-major matrix (12 finite numbers). Throws
  // FileError naming the file (and line) when the row is missing or is not
  // 12 finite numbers.
  Matrix3x4d Matrix3x4(const std::string& key) const;
};

// Throws FileError (name, line) on a non-empty row without "key:" or a
// repeated key, and on a file without rows.
KittiCalib ReadKittiCalib(std::istream& in, const std::filesystem::path& name);
KittiCalib ReadKittiCalib(const std::filesystem::path& path);
// "key: v1 v2 ..." with %e-style values as KITTI writes them (6 decimals).
void WriteKittiCalibRow(std::ostream& out,
                        const std::string& key,
                        const std::vector<double>& values);

// A rectified KITTI camera from its projection matrix P_rect = K [I | t]
// (the rectified frame of camera 0, where P_rect_00 has t = 0).
struct KittiRectifiedCamera {
  Matrix3d K = Matrix3d::Identity();
  // t = K^-1 P[:, 3]: a point X in rectified camera-0 coordinates is X + t in
  // this camera's coordinates (the rotation is the identity after
  // rectification).
  Vector3d t = Vector3d::Zero();
};
// Throws FileError (file, line) unless P's left 3x3 block is [fx 0 cx; 0 fy
// cy; 0 0 1] with fx, fy > 0.
KittiRectifiedCamera KittiCameraFromProjection(const KittiCalib& calib,
                                               const std::string& key);

}  // namespace panconvert
