#include "synth/hypersim.h"

#include "core/camera.h"
#include "core/pose.h"
#include "formats/binary_io.h"
#include "formats/file_error.h"
#include "formats/half.h"
#include "formats/hdf5_dataset.h"
#include "formats/image.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

// The layout's names, stated here independently of the reader (the generator
// is its oracle).
constexpr std::string_view kCameraParametersName =
    "metadata_camera_parameters.csv";
constexpr std::string_view kSplitFileName =
    "metadata_images_split_scene_v1.csv";
constexpr std::string_view kDepthSuffix = ".depth_meters.hdf5";
constexpr std::string_view kSplits[] = {"train", "val", "test"};
constexpr const char* kCamera = "cam_00";

// meters_per_asset_unit of the synthetic scenes (inches, as ai_001_001).
constexpr double kSynthMetersPerAssetUnit = 0.0254;

std::string FrameName(int frame) {
  char text[16];
  std::snprintf(text, sizeof(text), "%04d", frame);
  return text;
}

// The ray caster's demo scene seen by Hypersim's 60-degree camera
// (M_cam_from_uv = diag(tan 30, 0.75 tan 30, -1)); scene 0 (and every even
// scene) is tilt-shifted like ai_037_002: a lens shift in the first two rows
// and a tilt in the third (not (0, 0, -1)).
Matrix3d SynthCamFromUv(int scene_index) {
  const double t = std::tan(M_PI / 6.0);
  Matrix3d m = Vector3d(t, 0.75 * t, -1.0).asDiagonal();
  if (scene_index % 2 == 0) {
    m(0, 2) = -0.06;
    m(1, 2) = 0.09;
    m(2, 1) = 0.004;
    m(2, 2) = -1.004;
  }
  return m;
}

// An OpenGL-style M_proj consistent with M_cam_from_uv: clip (x, y, w) =
// M_cam_from_uv^-1 X (so u = x / w, v = y / w), z from near 0.1, far 1000.
Matrix4d SynthProj(const Matrix3d& cam_from_uv) {
  const Matrix3d inverse = cam_from_uv.inverse();
  const double near = 0.1, far = 1000.0;
  Matrix4d proj = Matrix4d::Zero();
  proj.block<1, 3>(0, 0) = inverse.row(0);
  proj.block<1, 3>(1, 0) = inverse.row(1);
  proj.block<1, 3>(3, 0) = inverse.row(2);
  proj(2, 2) = -(far + near) / (far - near);
  proj(2, 3) = -2.0 * far * near / (far - near);
  return proj;
}

SynthTrajectoryOptions SynthMotion() {
  return {.step = 0.25, .turn_degrees = 2.5};
}

std::string Exact(double value) {
  char text[40];
  std::snprintf(text, sizeof(text), "%.17g", value);
  return text;
}

Array DoubleArray(std::vector<int64_t> shape, const std::vector<double>& v) {
  Array array;
  array.shape = std::move(shape);
  array.dtype = DType::kFloat64;
  array.data.resize(v.size() * sizeof(double));
  std::memcpy(array.data.data(), v.data(), array.data.size());
  return array;
}

// Hypersim's depth_meters: float16 distance, NaN where the ray escapes.
Array HalfDistance(const cv::Mat& distance64) {
  Array array;
  array.shape = {distance64.rows, distance64.cols};
  array.dtype = DType::kFloat16;
  array.data.resize(distance64.total() * 2);
  size_t k = 0;
  for (int y = 0; y < distance64.rows; ++y) {
    for (int x = 0; x < distance64.cols; ++x, ++k) {
      const double d = distance64.at<double>(y, x);
      const uint16_t bits = FloatToHalf(
          std::isfinite(d) ? static_cast<float>(d)
                           : std::numeric_limits<float>::quiet_NaN());
      array.data[2 * k] = static_cast<uint8_t>(bits & 0xff);
      array.data[2 * k + 1] = static_cast<uint8_t>(bits >> 8);
    }
  }
  return array;
}

void CreateFolder(const fs::path& dir) {
  std::error_code error;
  fs::create_directories(dir, error);
  if (error) throw FileError(dir, "cannot create folder: " + error.message());
}

// The header of metadata_camera_parameters.csv (the columns the reader reads).
std::string CameraCsvHeader() {
  std::string csv =
      "scene_name,settings_output_img_height,settings_output_img_width,"
      "settings_units_info_meters_scale";
  for (int i = 0; i < 9; ++i)
    csv += ",M_cam_from_uv_" + std::to_string(i / 3) + std::to_string(i % 3);
  for (int i = 0; i < 16; ++i)
    csv += ",M_proj_" + std::to_string(i / 4) + std::to_string(i % 4);
  return csv + "\n";
}

// The camera table's row of scene `name`.
std::string CameraCsvRow(const std::string& name, const Matrix3d& cam_from_uv) {
  const Matrix4d proj = SynthProj(cam_from_uv);
  std::string row = name + ",768.0,1024.0," + Exact(kSynthMetersPerAssetUnit);
  // (Appended piecewise: GCC 12 warns falsely on "," + std::string.)
  for (int i = 0; i < 9; ++i) {
    row.append(",").append(Exact(cam_from_uv(i / 3, i % 3)));
  }
  for (int i = 0; i < 16; ++i) {
    row.append(",").append(Exact(proj(i / 4, i % 4)));
  }
  return row + "\n";
}

// The keyframe pose files of `poses` (cam_from_world, OpenCV axes, metres):
// R_world_from_cam in OpenGL camera axes and camera centres in asset units.
void WriteKeyframePoses(const fs::path& camera_dir,
                        const std::vector<Rigid3d>& poses) {
  const Matrix3d opengl_to_opencv = OpenCVFromCameraAxes(CameraAxes::kOpenGL);
  std::vector<double> orientations, positions;
  for (const Rigid3d& cam_from_world : poses) {
    // X_world = R_wc_cv X_cv = R_wc_cv S X_gl: Hypersim's R_world_from_cam.
    const Matrix3d world_from_cam =
        cam_from_world.rotation.transpose() * opengl_to_opencv;
    const Vector3d centre =
        -(cam_from_world.rotation.transpose() * cam_from_world.translation);
    for (int k = 0; k < 9; ++k)
      orientations.push_back(world_from_cam(k / 3, k % 3));
    for (int k = 0; k < 3; ++k)
      positions.push_back(centre(k) / kSynthMetersPerAssetUnit);
  }
  const int64_t n = static_cast<int64_t>(poses.size());
  WriteHdf5Dataset(camera_dir / "camera_keyframe_orientations.hdf5",
                   "dataset",
                   DoubleArray({n, 3, 3}, orientations));
  WriteHdf5Dataset(camera_dir / "camera_keyframe_positions.hdf5",
                   "dataset",
                   DoubleArray({n, 3}, positions));
}

// Scene `s` (folder `name`): its metadata, trajectory and rendered frames;
// appends its rows to the split file's text.
void WriteSynthScene(const SynthOptions& options,
                     const Scene& scene,
                     int s,
                     const std::string& name,
                     std::string& split_csv,
                     SynthFrames& frames_written) {
  const fs::path scene_dir = options.out / name;
  const fs::path detail = scene_dir / "_detail";
  const std::string camera = kCamera;
  CreateFolder(detail / camera);
  const fs::path depth_dir =
      scene_dir / "images" / ("scene_" + camera + "_geometry_hdf5");
  const fs::path image_dir =
      scene_dir / "images" / ("scene_" + camera + "_final_preview");
  CreateFolder(depth_dir);
  CreateFolder(image_dir);
  WriteFileBytes(detail / "metadata_scene.csv",
                 AsBytes("parameter_name,parameter_value\n"
                         "meters_per_asset_unit," +
                         Exact(kSynthMetersPerAssetUnit) + "\n"));
  WriteFileBytes(detail / "metadata_cameras.csv",
                 AsBytes("camera_name\n" + camera + "\n"));

  const HypersimCamera model{1024, 768, SynthCamFromUv(s)};
  const std::vector<Rigid3d> poses =
      SynthTrajectory(options.seed, s, options.frames, SynthMotion());
  for (int f = 0; f < options.frames; ++f) {
    const RenderResult render =
        Render(scene, RayCastCamera(model, poses[static_cast<size_t>(f)]));
    const std::string frame = "frame." + FrameName(f);
    WriteHdf5Dataset(depth_dir / (frame + std::string(kDepthSuffix)),
                     "dataset",
                     HalfDistance(render.distance64),
                     4);
    WriteFileBytes(image_dir / (frame + ".tonemap.jpg"),
                   EncodeJpeg(render.image));
    split_csv += name + "," + camera + "," + std::to_string(f) + ",True,," +
                 std::string(kSplits[s % 3]) + "\n";
    frames_written.Written();
  }
  WriteKeyframePoses(detail / camera, poses);
}

}  // namespace

void SynthHypersim(const SynthOptions& options) {
  // Scene folders are ai_001_NNN and frames frame.IIII.
  if (options.sequences > 999 || options.frames > 9999) {
    throw std::invalid_argument(
        "synth hypersim: sequences in [1, 999] and frames in [1, 9999]");
  }
  CreateFolder(options.out);
  const Scene scene = MakeSynthScene(options.seed);
  std::string camera_csv = CameraCsvHeader();
  std::string split_csv =
      "scene_name,camera_name,frame_id,included_in_public_release,"
      "exclude_reason,split_partition_name\n";
  SynthFrames frames_written = SynthSequenceFrames(options);
  for (int s = 0; s < options.sequences; ++s) {
    char name[32];
    std::snprintf(name, sizeof(name), "ai_001_%03d", s + 1);
    camera_csv += CameraCsvRow(name, SynthCamFromUv(s));
    WriteSynthScene(options, scene, s, name, split_csv, frames_written);
  }
  WriteFileBytes(options.out / kCameraParametersName, AsBytes(camera_csv));
  WriteFileBytes(options.out / kSplitFileName, AsBytes(split_csv));
}

}  // namespace panconvert
