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
    const double value = camera[key].get<double>();
    if (!std::isfinite(value) || value <= 0.0) {
      throw FileError(path, std::string("camera.") + key + " must be > 0");
    }
    return value;
  };
  KubricCamera out;
  out.focal_length = number("focal_length");
  out.sensor_width = number("sensor_width");
  const json& positions = camera.value("positions", json());
  const json& quaternions = camera.value("quaternions", json());
  if (!positions.is_array() || !quaternions.is_array() ||
      positions.size() != quaternions.size()) {
    throw FileError(path,
                    "camera.positions and camera.quaternions must be arrays "
                    "of the same length");
  }
  for (size_t i = 0; i < positions.size(); ++i) {
    const json& p = positions[i];
    const json& q = quaternions[i];
    if (!p.is_array() || p.size() != 3 || !q.is_array() || q.size() != 4) {
      throw FileError(path,
                      "camera pose " + std::to_string(i) +
                          ": position needs 3 and quaternion 4 numbers");
    }
    Vector3d position;
    Vector4d coefficients;
    for (int k = 0; k < 3; ++k) {
      if (!p[k].is_number()) throw FileError(path, "position not a number");
      position[k] = p[k].get<double>();
    }
    for (int k = 0; k < 4; ++k) {
      if (!q[k].is_number()) throw FileError(path, "quaternion not a number");
      coefficients[k] = q[k].get<double>();
    }
    if (!position.allFinite()) {
      throw FileError(
          path, "camera position " + std::to_string(i) + " is not finite");
    }
    Rigid3d world_from_blender;
    try {
      world_from_blender.rotation =
          QuaternionFromCoefficients(coefficients, QuaternionOrder::kWXYZ)
              .toRotationMatrix();
    } catch (const std::invalid_argument& e) {
      throw FileError(
          path, "camera quaternion " + std::to_string(i) + ": " + e.what());
    }
    world_from_blender.translation = position;
    out.cam_from_world.push_back(CamFromWorldFromNative(
        world_from_blender, PoseDirection::kWorldFromCam, CameraAxes::kOpenGL));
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
