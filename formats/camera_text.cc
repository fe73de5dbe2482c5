#include "formats/camera_text.h"

#include "formats/binary_io.h"
#include "formats/text_util.h"

#include <Eigen/SVD>

#include <cmath>
#include <cstdio>
#include <locale>
#include <stdexcept>

namespace panconvert {

namespace fs = std::filesystem;

namespace {

// "[a b c; d e f; g h i]" -> 3x3.
Matrix3d ParseBracketMatrix(std::string_view text,
                            const fs::path& name,
                            size_t line,
                            const std::string& key) {
  text = Trim(text);
  if (text.size() < 2 || text.front() != '[' || text.back() != ']') {
    FailAtLine(
        name,
        line,
        key + " must be a bracketed 3x3 matrix \"[a b c; d e f; g h i]\"");
  }
  text = text.substr(1, text.size() - 2);
  Matrix3d m;
  int row = 0;
  size_t start = 0;
  while (true) {
    const size_t end = text.find(';', start);
    const std::string_view part = text.substr(
        start,
        end == std::string_view::npos ? std::string_view::npos : end - start);
    const std::vector<std::string_view> values = SplitWhitespace(part);
    if (row >= 3 || values.size() != 3) {
      FailAtLine(name, line, key + " must be a 3x3 matrix");
    }
    for (int c = 0; c < 3; ++c) {
      m(row, c) = ParseDouble(values[c], name, line, key);
      if (!std::isfinite(m(row, c)))
        FailAtLine(name, line, key + " is not finite");
    }
    ++row;
    if (end == std::string_view::npos) break;
    start = end + 1;
  }
  if (row != 3) FailAtLine(name, line, key + " must be a 3x3 matrix");
  return m;
}

std::string MatrixText(const Matrix3d& m) {
  std::string s = "[";
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      s += FormatDouble(m(r, c));
      if (c < 2) s += " ";
    }
    if (r < 2) s += "; ";
  }
  return s + "]";
}

void CheckFinite(double v,
                 const fs::path& name,
                 size_t line,
                 const std::string& what) {
  if (!std::isfinite(v)) FailAtLine(name, line, what + " is not finite");
}

}  // namespace

MiddleburyCalib ReadMiddleburyCalib(std::istream& in, const fs::path& name) {
  in.imbue(std::locale::classic());
  MiddleburyCalib calib;
  std::map<std::string, size_t> key_lines;
  std::string line;
  size_t line_number = 0;
  while (ReadTextLine(in, name, line_number, line)) {
    const std::string_view text = Trim(line);
    if (text.empty() || text.front() == '#') continue;
    const size_t eq = text.find('=');
    if (eq == std::string_view::npos) {
      FailAtLine(name, line_number, "expected key=value");
    }
    const std::string key(Trim(text.substr(0, eq)));
    if (calib.entries.count(key))
      FailAtLine(name, line_number, "duplicate key '" + key + "'");
    calib.entries[key] = std::string(Trim(text.substr(eq + 1)));
    key_lines[key] = line_number;
  }
  for (const char* required :
       {"cam0", "cam1", "doffs", "baseline", "width", "height"}) {
    if (!calib.entries.count(required)) {
      throw FileError(name,
                      std::string("calib.txt has no '") + required + "' entry");
    }
  }
  calib.cam0 = ParseBracketMatrix(
      calib.entries["cam0"], name, key_lines["cam0"], "cam0");
  calib.cam1 = ParseBracketMatrix(
      calib.entries["cam1"], name, key_lines["cam1"], "cam1");
  calib.doffs =
      ParseDouble(calib.entries["doffs"], name, key_lines["doffs"], "doffs");
  CheckFinite(calib.doffs, name, key_lines["doffs"], "doffs");
  calib.baseline = ParseDouble(
      calib.entries["baseline"], name, key_lines["baseline"], "baseline");
  CheckFinite(calib.baseline, name, key_lines["baseline"], "baseline");
  const int64_t w =
      ParseInt64(calib.entries["width"], name, key_lines["width"], "width");
  const int64_t h =
      ParseInt64(calib.entries["height"], name, key_lines["height"], "height");
  CheckImageSize(name, w, h, "calib.txt");
  calib.width = static_cast<int>(w);
  calib.height = static_cast<int>(h);
  if (calib.entries.count("ndisp")) {
    const int64_t n =
        ParseInt64(calib.entries["ndisp"], name, key_lines["ndisp"], "ndisp");
    if (n < 0 || n > kMaxImageSide)
      FailAtLine(name, key_lines["ndisp"], "ndisp out of range");
    calib.ndisp = static_cast<int>(n);
  }
  return calib;
}

MiddleburyCalib ReadMiddleburyCalib(const fs::path& path) {
  TextFile in = OpenTextFile(path);
  return ReadMiddleburyCalib(in, path);
}

void WriteMiddleburyCalib(std::ostream& out, const MiddleburyCalib& calib) {
  out.imbue(std::locale::classic());
  std::map<std::string, std::string> entries = calib.entries;
  entries["cam0"] = MatrixText(calib.cam0);
  entries["cam1"] = MatrixText(calib.cam1);
  entries["doffs"] = FormatDouble(calib.doffs);
  entries["baseline"] = FormatDouble(calib.baseline);
  entries["width"] = std::to_string(calib.width);
  entries["height"] = std::to_string(calib.height);
  if (calib.ndisp) entries["ndisp"] = std::to_string(*calib.ndisp);
  for (const char* key :
       {"cam0", "cam1", "doffs", "baseline", "width", "height"}) {
    out << key << "=" << entries[key] << "\n";
    entries.erase(key);
  }
  for (const auto& [key, value] : entries) out << key << "=" << value << "\n";
}

Rigid3d TartanAirPose::WorldFromCamNed() const {
  Rigid3d pose;
  pose.rotation =
      QuaternionFromCoefficients(quaternion_xyzw, QuaternionOrder::kXYZW)
          .toRotationMatrix();
  pose.translation = position;
  return pose;
}

Rigid3d TartanAirPose::CamFromWorld() const {
  return CamFromWorldFromNative(
      WorldFromCamNed(), PoseDirection::kWorldFromCam, CameraAxes::kNED);
}

std::vector<TartanAirPose> ReadTartanAirPoses(std::istream& in,
                                              const fs::path& name) {
  in.imbue(std::locale::classic());
  std::vector<TartanAirPose> poses;
  std::string line;
  size_t line_number = 0;
  while (ReadTextLine(in, name, line_number, line)) {
    if (Trim(line).empty()) continue;
    const std::vector<std::string_view> values = SplitWhitespace(line);
    if (values.size() != 7) {
      FailAtLine(name,
                 line_number,
                 "expected 7 numbers (tx ty tz qx qy qz qw), found " +
                     std::to_string(values.size()));
    }
    double v[7];
    for (int i = 0; i < 7; ++i) {
      v[i] = ParseDouble(values[i], name, line_number, "pose value");
      CheckFinite(v[i], name, line_number, "pose value");
    }
    TartanAirPose pose;
    pose.position = Vector3d(v[0], v[1], v[2]);
    pose.quaternion_xyzw = Vector4d(v[3], v[4], v[5], v[6]);
    const double norm = pose.quaternion_xyzw.norm();
    if (std::fabs(norm - 1.0) > 1e-3) {
      FailAtLine(name,
                 line_number,
                 "quaternion norm " + FormatDouble(norm) + " is not 1");
    }
    poses.push_back(pose);
  }
  if (poses.empty()) throw FileError(name, "pose file holds no poses");
  return poses;
}

std::vector<TartanAirPose> ReadTartanAirPoses(const fs::path& path) {
  TextFile in = OpenTextFile(path);
  return ReadTartanAirPoses(in, path);
}

void WriteTartanAirPoses(std::ostream& out,
                         const std::vector<TartanAirPose>& poses) {
  out.imbue(std::locale::classic());
  for (const TartanAirPose& p : poses) {
    out << FormatDouble(p.position.x()) << " " << FormatDouble(p.position.y())
        << " " << FormatDouble(p.position.z());
    for (int i = 0; i < 4; ++i)
      out << " " << FormatDouble(p.quaternion_xyzw[i]);
    out << "\n";
  }
}

namespace {

// Reads "frame cameraID v0 .. v(n-1)" rows after one header line.
template <typename Row, typename Fill>
std::vector<Row> ReadVkittiTable(std::istream& in,
                                 const fs::path& name,
                                 size_t values_per_row,
                                 Fill fill) {
  in.imbue(std::locale::classic());
  std::vector<Row> rows;
  std::string line;
  size_t line_number = 0;
  if (!ReadTextLine(in, name, line_number, line)) {
    throw FileError(name, "empty file, expected a header line");
  }
  const std::vector<std::string_view> header = SplitWhitespace(line);
  if (header.size() != values_per_row + 2 || header[0] != "frame") {
    FailAtLine(name,
               line_number,
               "expected a header 'frame cameraID ...' with " +
                   std::to_string(values_per_row + 2) + " columns");
  }
  while (ReadTextLine(in, name, line_number, line)) {
    if (Trim(line).empty()) continue;
    const std::vector<std::string_view> values = SplitWhitespace(line);
    if (values.size() != values_per_row + 2) {
      FailAtLine(name,
                 line_number,
                 "expected " + std::to_string(values_per_row + 2) +
                     " columns, found " + std::to_string(values.size()));
    }
    Row row;
    const int64_t frame = ParseInt64(values[0], name, line_number, "frame");
    const int64_t camera = ParseInt64(values[1], name, line_number, "cameraID");
    if (frame < 0 || frame > 10000000 || camera < 0 || camera > 1000) {
      FailAtLine(name, line_number, "frame or cameraID out of range");
    }
    row.frame = static_cast<int>(frame);
    row.camera = static_cast<int>(camera);
    std::vector<double> v(values_per_row);
    for (size_t i = 0; i < values_per_row; ++i) {
      v[i] = ParseDouble(values[i + 2], name, line_number, "value");
      CheckFinite(v[i], name, line_number, "value");
    }
    fill(row, v);
    rows.push_back(row);
  }
  return rows;
}

}  // namespace

std::vector<Vkitti2Intrinsics> ReadVkitti2Intrinsics(std::istream& in,
                                                     const fs::path& name) {
  return ReadVkittiTable<Vkitti2Intrinsics>(
      in, name, 4, [](Vkitti2Intrinsics& r, const std::vector<double>& v) {
        r.fx = v[0];
        r.fy = v[1];
        r.cx = v[2];
        r.cy = v[3];
      });
}

std::vector<Vkitti2Intrinsics> ReadVkitti2Intrinsics(const fs::path& path) {
  TextFile in = OpenTextFile(path);
  return ReadVkitti2Intrinsics(in, path);
}

void WriteVkitti2Intrinsics(std::ostream& out,
                            const std::vector<Vkitti2Intrinsics>& rows) {
  out.imbue(std::locale::classic());
  out << "frame cameraID K[0,0] K[1,1] K[0,2] K[1,2]\n";
  for (const Vkitti2Intrinsics& r : rows) {
    out << r.frame << " " << r.camera << " " << FormatDouble(r.fx) << " "
        << FormatDouble(r.fy) << " " << FormatDouble(r.cx) << " "
        << FormatDouble(r.cy) << "\n";
  }
}

std::vector<Vkitti2Extrinsics> ReadVkitti2Extrinsics(std::istream& in,
                                                     const fs::path& name) {
  return ReadVkittiTable<Vkitti2Extrinsics>(
      in, name, 16, [](Vkitti2Extrinsics& r, const std::vector<double>& v) {
        for (int i = 0; i < 16; ++i) r.matrix(i / 4, i % 4) = v[i];
      });
}

std::vector<Vkitti2Extrinsics> ReadVkitti2Extrinsics(const fs::path& path) {
  TextFile in = OpenTextFile(path);
  return ReadVkitti2Extrinsics(in, path);
}

Rigid3d Vkitti2Extrinsics::CamFromWorld() const {
  return CamFromWorldFromNative(Rigid3d::FromMatrix(matrix),
                                PoseDirection::kCamFromWorld,
                                CameraAxes::kOpenCV);
}

void WriteVkitti2Extrinsics(std::ostream& out,
                            const std::vector<Vkitti2Extrinsics>& rows) {
  out.imbue(std::locale::classic());
  // The header of the shipped files, as quoted by public loaders.
  out << "frame cameraID r1,1 r1,2 r1,3 t1 r2,1 r2,2 r2,3 t2 r3,1 r3,2 r3,3 t3 "
         "0 0 0 1\n";
  for (const Vkitti2Extrinsics& r : rows) {
    out << r.frame << " " << r.camera;
    for (int i = 0; i < 16; ++i)
      out << " " << FormatDouble(r.matrix(i / 4, i % 4));
    out << "\n";
  }
}

namespace {

// Nearest rotation (SVD) of a stored c2w matrix with Blender camera axes,
// converted to cam_from_world in OpenCV axes.
Rigid3d SceneFlowCamFromWorld(const Matrix4d& world_from_cam) {
  const Eigen::JacobiSVD<Matrix3d> svd(
      world_from_cam.topLeftCorner<3, 3>(),
      Eigen::ComputeFullU | Eigen::ComputeFullV);
  Rigid3d pose;
  pose.rotation = svd.matrixU() * svd.matrixV().transpose();
  pose.translation = world_from_cam.topRightCorner<3, 1>();
  return CamFromWorldFromNative(
      pose, PoseDirection::kWorldFromCam, CameraAxes::kOpenGL);
}

// "L v0 .. v15" / "R v0 .. v15".
Matrix4d ParseSceneFlowMatrix(const std::string& line,
                              const fs::path& name,
                              size_t line_number,
                              const char* tag,
                              int frame) {
  const std::vector<std::string_view> values = SplitWhitespace(line);
  if (values.size() != 17 || values[0] != tag) {
    FailAtLine(
        name,
        line_number,
        std::string("expected '") + tag + "' and 16 numbers for frame " +
            std::to_string(frame) + ", found " + std::to_string(values.size()) +
            " fields" +
            (values.empty() ? ""
                            : " starting '" + std::string(values[0]) + "'"));
  }
  Matrix4d m;
  for (int i = 0; i < 16; ++i) {
    m(i / 4, i % 4) = ParseDouble(values[i + 1], name, line_number, "value");
    CheckFinite(m(i / 4, i % 4), name, line_number, "value");
  }
  if (m.row(3) != Eigen::RowVector4d(0.0, 0.0, 0.0, 1.0)) {
    FailAtLine(name, line_number, "last matrix row is not 0 0 0 1");
  }
  try {
    CheckRotation(m.topLeftCorner<3, 3>(), 1e-3);
  } catch (const std::invalid_argument&) {
    FailAtLine(name, line_number, "rotation block is not a rotation");
  }
  return m;
}

}  // namespace

Rigid3d SceneFlowCameraFrame::LeftCamFromWorld() const {
  return SceneFlowCamFromWorld(left);
}

Rigid3d SceneFlowCameraFrame::RightCamFromWorld() const {
  return SceneFlowCamFromWorld(right);
}

std::vector<SceneFlowCameraFrame> ReadSceneFlowCameraData(
    std::istream& in, const fs::path& name) {
  in.imbue(std::locale::classic());
  std::vector<SceneFlowCameraFrame> frames;
  std::map<int, size_t> frame_lines;
  std::string line;
  size_t line_number = 0;
  // 0: expecting "Frame", 1: expecting "L", 2: expecting "R".
  int state = 0;
  while (ReadTextLine(in, name, line_number, line)) {
    if (Trim(line).empty()) continue;
    if (state == 0) {
      const std::vector<std::string_view> values = SplitWhitespace(line);
      if (values.size() != 2 || values[0] != "Frame") {
        FailAtLine(name, line_number, "expected 'Frame <number>'");
      }
      const int64_t frame =
          ParseInt64(values[1], name, line_number, "frame number");
      if (frame < 0 || frame > 10000000) {
        FailAtLine(name, line_number, "frame number out of range");
      }
      const auto [previous, inserted] =
          frame_lines.emplace(static_cast<int>(frame), line_number);
      if (!inserted) {
        FailAtLine(name,
                   line_number,
                   "frame " + std::to_string(frame) +
                       " is listed again (first at line " +
                       std::to_string(previous->second) + ")");
      }
      frames.emplace_back();
      frames.back().frame = static_cast<int>(frame);
      state = 1;
    } else if (state == 1) {
      frames.back().left = ParseSceneFlowMatrix(
          line, name, line_number, "L", frames.back().frame);
      state = 2;
    } else {
      frames.back().right = ParseSceneFlowMatrix(
          line, name, line_number, "R", frames.back().frame);
      state = 0;
    }
  }
  if (state != 0) {
    throw FileError(name,
                    "ends inside the block of frame " +
                        std::to_string(frames.back().frame) +
                        " (expected an 'L' and an 'R' line)");
  }
  if (frames.empty()) throw FileError(name, "camera file holds no frames");
  return frames;
}

std::vector<SceneFlowCameraFrame> ReadSceneFlowCameraData(
    const fs::path& path) {
  TextFile in = OpenTextFile(path);
  return ReadSceneFlowCameraData(in, path);
}

void WriteSceneFlowCameraData(std::ostream& out,
                              const std::vector<SceneFlowCameraFrame>& frames) {
  out.imbue(std::locale::classic());
  for (const SceneFlowCameraFrame& f : frames) {
    out << "Frame " << f.frame << "\n";
    for (const bool left : {true, false}) {
      const Matrix4d& m = left ? f.left : f.right;
      out << (left ? "L" : "R");
      for (int i = 0; i < 16; ++i) out << " " << FormatDouble(m(i / 4, i % 4));
      out << "\n";
    }
    out << "\n";
  }
}

}  // namespace panconvert

namespace panconvert {

std::vector<SpringIntrinsics> ReadSpringIntrinsics(std::istream& in,
                                                   const fs::path& name) {
  in.imbue(std::locale::classic());
  std::vector<SpringIntrinsics> rows;
  std::string line;
  size_t line_number = 0;
  while (ReadTextLine(in, name, line_number, line)) {
    if (Trim(line).empty()) continue;
    const std::vector<std::string_view> values = SplitWhitespace(line);
    if (values.size() != 4) {
      FailAtLine(name,
                 line_number,
                 "expected 4 numbers (fx fy cx cy), found " +
                     std::to_string(values.size()));
    }
    double v[4];
    for (int i = 0; i < 4; ++i) {
      v[i] = ParseDouble(values[i], name, line_number, "intrinsic");
      CheckFinite(v[i], name, line_number, "intrinsic");
    }
    if (v[0] <= 0.0 || v[1] <= 0.0) {
      FailAtLine(name, line_number, "focal lengths must be positive");
    }
    rows.push_back({v[0], v[1], v[2], v[3]});
  }
  if (rows.empty()) throw FileError(name, "intrinsics file holds no rows");
  return rows;
}

std::vector<SpringIntrinsics> ReadSpringIntrinsics(const fs::path& path) {
  TextFile in = OpenTextFile(path);
  return ReadSpringIntrinsics(in, path);
}

void WriteSpringIntrinsics(std::ostream& out,
                           const std::vector<SpringIntrinsics>& rows) {
  out.imbue(std::locale::classic());
  for (const SpringIntrinsics& r : rows) {
    out << FormatDouble(r.fx) << " " << FormatDouble(r.fy) << " "
        << FormatDouble(r.cx) << " " << FormatDouble(r.cy) << "\n";
  }
}

KittiCalib ReadKittiCalib(std::istream& in, const fs::path& name) {
  in.imbue(std::locale::classic());
  KittiCalib calib;
  calib.name = name;
  std::string line;
  size_t line_number = 0;
  while (ReadTextLine(in, name, line_number, line)) {
    const std::string_view text = Trim(line);
    if (text.empty()) continue;
    const size_t colon = text.find(':');
    if (colon == std::string_view::npos || colon == 0) {
      FailAtLine(name, line_number, "expected 'key: values'");
    }
    const std::string key(Trim(text.substr(0, colon)));
    if (calib.line_of.count(key)) {
      FailAtLine(name, line_number, "duplicate key '" + key + "'");
    }
    calib.line_of[key] = line_number;
    calib.rows.emplace_back(key, std::string(Trim(text.substr(colon + 1))));
  }
  if (calib.rows.empty()) throw FileError(name, "calibration file is empty");
  return calib;
}

KittiCalib ReadKittiCalib(const fs::path& path) {
  TextFile in = OpenTextFile(path);
  return ReadKittiCalib(in, path);
}

Matrix3x4d KittiCalib::Matrix3x4(const std::string& key) const {
  const auto line = line_of.find(key);
  if (line == line_of.end()) {
    throw FileError(name, "has no '" + key + "' row");
  }
  std::string_view value;
  for (const auto& [k, v] : rows) {
    if (k == key) value = v;
  }
  const std::vector<std::string_view> values = SplitWhitespace(value);
  if (values.size() != 12) {
    FailAtLine(name,
               line->second,
               key + " must hold 12 numbers (3x4 row-major), found " +
                   std::to_string(values.size()));
  }
  Matrix3x4d m;
  for (int i = 0; i < 12; ++i) {
    m(i / 4, i % 4) = ParseDouble(values[i], name, line->second, key);
    CheckFinite(m(i / 4, i % 4), name, line->second, key);
  }
  return m;
}

void WriteKittiCalibRow(std::ostream& out,
                        const std::string& key,
                        const std::vector<double>& values) {
  out << key << ":";
  char buffer[32];
  for (double v : values) {
    std::snprintf(buffer, sizeof(buffer), " %.6e", v);
    out << buffer;
  }
  out << "\n";
}

KittiRectifiedCamera KittiCameraFromProjection(const KittiCalib& calib,
                                               const std::string& key) {
  const Matrix3x4d p = calib.Matrix3x4(key);
  const Matrix3d k = p.leftCols<3>();
  if (!(k(0, 0) > 0.0) || !(k(1, 1) > 0.0) || k(0, 1) != 0.0 ||
      k(1, 0) != 0.0 || k(2, 0) != 0.0 || k(2, 1) != 0.0 || k(2, 2) != 1.0) {
    FailAtLine(calib.name,
               calib.line_of.at(key),
               key + " is not K [I | t] with K = [fx 0 cx; 0 fy cy; 0 0 1]");
  }
  KittiRectifiedCamera camera;
  camera.K = k;
  // K upper triangular: solve K t = p4 by back substitution.
  const Vector3d p4 = p.col(3);
  camera.t.z() = p4.z();
  camera.t.y() = (p4.y() - k(1, 2) * camera.t.z()) / k(1, 1);
  camera.t.x() = (p4.x() - k(0, 2) * camera.t.z()) / k(0, 0);
  return camera;
}

}  // namespace panconvert
