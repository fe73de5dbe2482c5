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

}  // namespace panconvert
