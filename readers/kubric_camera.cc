#include "readers/kubric_camera.h"

#include "formats/binary_io.h"
#include "formats/file_error.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <stdexcept>
#include <string>

namespace panconvert {

using json = nlohmann::json;
namespace fs = std::filesystem;

namespace {

// One c2w pose in Blender camera axes -> cam_from_world in OpenCV axes.
Rigid3d CamFromWorld(const Vector3d& position,
                     const Vector4d& wxyz,
                     size_t i,
                     const fs::path& name) {
  if (!position.allFinite()) {
    throw FileError(name,
                    "camera position " + std::to_string(i) + " is not finite");
  }
  Rigid3d world_from_blender;
  try {
    world_from_blender.rotation =
        QuaternionFromCoefficients(wxyz, QuaternionOrder::kWXYZ)
            .toRotationMatrix();
  } catch (const std::invalid_argument& e) {
    throw FileError(name,
                    "camera quaternion " + std::to_string(i) + ": " + e.what());
  }
  world_from_blender.translation = position;
  return CamFromWorldFromNative(
      world_from_blender, PoseDirection::kWorldFromCam, CameraAxes::kOpenGL);
}

void CheckPositive(double value, const char* key, const fs::path& name) {
  if (!std::isfinite(value) || value <= 0.0) {
    throw FileError(name, std::string("camera.") + key + " must be > 0");
  }
}

}  // namespace

KubricCamera ReadKubricCamera(const fs::path& path) {
  TextFile in = OpenTextFile(path);
  json doc;
  try {
    doc = json::parse(in);
  } catch (const json::exception& e) {
    throw FileError(path, std::string("not valid JSON: ") + e.what());
  }
  if (!doc.is_object() || !doc.contains("camera") ||
      !doc["camera"].is_object()) {
    throw FileError(path, "has no \"camera\" object (Kubric metadata.json)");
  }
  const json& camera = doc["camera"];
  auto number = [&](const char* key) {
    if (!camera.contains(key) || !camera[key].is_number()) {
      throw FileError(path, std::string("camera.") + key + " is not a number");
    }
    return camera[key].get<double>();
  };
  const double focal_length = number("focal_length");
  CheckPositive(focal_length, "focal_length", path);
  const double sensor_width = number("sensor_width");
  const json& positions = camera.value("positions", json());
  const json& quaternions = camera.value("quaternions", json());
  if (!positions.is_array() || !quaternions.is_array() ||
      positions.size() != quaternions.size()) {
    throw FileError(path,
                    "camera.positions and camera.quaternions must be arrays "
                    "of the same length");
  }
  std::vector<double> p_values, q_values;
  for (size_t i = 0; i < positions.size(); ++i) {
    const json& p = positions[i];
    const json& q = quaternions[i];
    if (!p.is_array() || p.size() != 3 || !q.is_array() || q.size() != 4) {
      throw FileError(path,
                      "camera pose " + std::to_string(i) +
                          ": position needs 3 and quaternion 4 numbers");
    }
    for (int k = 0; k < 3; ++k) {
      if (!p[k].is_number()) throw FileError(path, "position not a number");
      p_values.push_back(p[k].get<double>());
    }
    for (int k = 0; k < 4; ++k) {
      if (!q[k].is_number()) throw FileError(path, "quaternion not a number");
      q_values.push_back(q[k].get<double>());
    }
  }
  return KubricCameraFromValues(
      focal_length, sensor_width, p_values, q_values, path);
}

KubricCamera KubricCameraFromValues(double focal_length,
                                    double sensor_width,
                                    const std::vector<double>& positions,
                                    const std::vector<double>& quaternions,
                                    const fs::path& name) {
  CheckPositive(focal_length, "focal_length", name);
  CheckPositive(sensor_width, "sensor_width", name);
  if (positions.size() % 3 != 0 || quaternions.size() % 4 != 0 ||
      positions.size() / 3 != quaternions.size() / 4) {
    throw FileError(name,
                    "camera: " + std::to_string(positions.size()) +
                        " position values and " +
                        std::to_string(quaternions.size()) +
                        " quaternion values are not N x 3 and N x 4");
  }
  KubricCamera out;
  out.focal_length = focal_length;
  out.sensor_width = sensor_width;
  for (size_t i = 0; i < positions.size() / 3; ++i) {
    out.cam_from_world.push_back(CamFromWorld(
        Vector3d(positions[3 * i], positions[3 * i + 1], positions[3 * i + 2]),
        Vector4d(quaternions[4 * i],
                 quaternions[4 * i + 1],
                 quaternions[4 * i + 2],
                 quaternions[4 * i + 3]),
        i,
        name));
  }
  return out;
}

PinholeCamera PixelCamera(const KubricCamera& camera, const cv::Size& size) {
  PinholeCamera pinhole;
  pinhole.width = size.width;
  pinhole.height = size.height;
  pinhole.fx = pinhole.fy =
      camera.focal_length / camera.sensor_width * size.width;
  pinhole.cx = (size.width - 1) / 2.0;
  pinhole.cy = (size.height - 1) / 2.0;
  return pinhole;
}

}  // namespace panconvert
