#include "formats/colmap_model.h"

#include "formats/text_util.h"

#include <cmath>
#include <limits>
#include <locale>
#include <stdexcept>

namespace panconvert {

namespace fs = std::filesystem;

namespace {

constexpr ColmapModelInfo kModels[] = {
    {0, "SIMPLE_PINHOLE", 3},
    {1, "PINHOLE", 4},
    {2, "SIMPLE_RADIAL", 4},
    {3, "RADIAL", 5},
    {4, "OPENCV", 8},
    {5, "OPENCV_FISHEYE", 8},
    {6, "FULL_OPENCV", 12},
    {7, "FOV", 5},
    {8, "SIMPLE_RADIAL_FISHEYE", 4},
    {9, "RADIAL_FISHEYE", 5},
    {10, "THIN_PRISM_FISHEYE", 12},
    {11, "RAD_TAN_THIN_PRISM_FISHEYE", 16},
};

constexpr uint64_t kMaxId = std::numeric_limits<uint32_t>::max();

uint32_t ParseId(std::string_view text,
                 const fs::path& name,
                 size_t line,
                 const std::string& what) {
  const int64_t v = ParseInt64(text, name, line, what);
  if (v < 0 || static_cast<uint64_t>(v) > kMaxId) {
    FailAtLine(name, line, what + " " + std::string(text) + " out of range");
  }
  return static_cast<uint32_t>(v);
}

double Finite(std::string_view text,
              const fs::path& name,
              size_t line,
              const std::string& what) {
  const double v = ParseDouble(text, name, line, what);
  if (!std::isfinite(v)) FailAtLine(name, line, what + " is not finite");
  return v;
}

// Next non-comment, non-blank line.
bool NextDataLine(std::istream& in,
                  const fs::path& name,
                  size_t& line_number,
                  std::string& line) {
  while (ReadTextLine(in, name, line_number, line)) {
    const std::string_view t = Trim(line);
    if (!t.empty() && t.front() != '#') return true;
  }
  return false;
}

void CheckCamera(const ColmapCamera& c,
                 const fs::path& name,
                 const std::string& where) {
  const auto model = ColmapModelByName(c.model);
  if (!model)
    throw FileError(name, where + ": unknown camera model '" + c.model + "'");
  if (static_cast<int>(c.params.size()) != model->num_params) {
    throw FileError(name,
                    where + ": model " + c.model + " needs " +
                        std::to_string(model->num_params) + " params, found " +
                        std::to_string(c.params.size()));
  }
  CheckImageSize(name, c.width, c.height, where);
}

// Binary record counts: each record needs at least `min_bytes`.
uint64_t Count(ByteReader& in, uint64_t min_bytes, const std::string& what) {
  const uint64_t n = in.U64LE(what + " count");
  if (n > in.remaining() / min_bytes) {
    in.Fail("truncated: " + what + " count " + std::to_string(n) +
            " needs at least " + std::to_string(min_bytes) + " bytes each, " +
            std::to_string(in.remaining()) + " bytes left");
  }
  return n;
}

double FiniteF64(ByteReader& in, const std::string& what) {
  const double v = in.F64LE(what);
  if (!std::isfinite(v))
    in.Fail(what + " is not finite at offset " +
            std::to_string(in.offset() - 8));
  return v;
}

}  // namespace

std::optional<ColmapModelInfo> ColmapModelByName(const std::string& name) {
  for (const ColmapModelInfo& m : kModels) {
    if (name == m.name) return m;
  }
  return std::nullopt;
}

std::optional<ColmapModelInfo> ColmapModelById(int id) {
  for (const ColmapModelInfo& m : kModels) {
    if (id == m.id) return m;
  }
  return std::nullopt;
}

std::optional<PinholeCamera> ColmapCamera::ToPinhole() const {
  if (model == "PINHOLE" && params.size() == 4) {
    return PinholeFromConvention(params[0],
                                 params[1],
                                 params[2],
                                 params[3],
                                 static_cast<int>(width),
                                 static_cast<int>(height),
                                 PixelCentre::kHalf);
  }
  if (model == "SIMPLE_PINHOLE" && params.size() == 3) {
    return PinholeFromConvention(params[0],
                                 params[0],
                                 params[1],
                                 params[2],
                                 static_cast<int>(width),
                                 static_cast<int>(height),
                                 PixelCentre::kHalf);
  }
  return std::nullopt;
}

Rigid3d ColmapImage::CamFromWorld() const {
  Rigid3d pose;
  pose.rotation = QuaternionFromCoefficients(qvec_wxyz, QuaternionOrder::kWXYZ)
                      .toRotationMatrix();
  pose.translation = tvec;
  return pose;
}

// ------------------------------------------------------------------- text

std::vector<ColmapCamera> ReadColmapCamerasText(std::istream& in,
                                                const fs::path& name) {
  in.imbue(std::locale::classic());
  std::vector<ColmapCamera> cameras;
  std::string line;
  size_t n = 0;
  while (NextDataLine(in, name, n, line)) {
    const auto f = SplitWhitespace(line);
    if (f.size() < 4)
      FailAtLine(name, n, "expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS...");
    ColmapCamera c;
    c.camera_id = ParseId(f[0], name, n, "CAMERA_ID");
    c.model = std::string(f[1]);
    c.width = ParseInt64(f[2], name, n, "WIDTH");
    c.height = ParseInt64(f[3], name, n, "HEIGHT");
    for (size_t i = 4; i < f.size(); ++i)
      c.params.push_back(Finite(f[i], name, n, "param"));
    CheckCamera(c, name, "line " + std::to_string(n));
    cameras.push_back(std::move(c));
  }
  return cameras;
}

std::vector<ColmapImage> ReadColmapImagesText(std::istream& in,
                                              const fs::path& name) {
  in.imbue(std::locale::classic());
  std::vector<ColmapImage> images;
  std::string line;
  size_t n = 0;
  while (NextDataLine(in, name, n, line)) {
    const auto f = SplitWhitespace(line);
    if (f.size() < 10) {
      FailAtLine(
          name, n, "expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME");
    }
    ColmapImage im;
    im.image_id = ParseId(f[0], name, n, "IMAGE_ID");
    for (int i = 0; i < 4; ++i)
      im.qvec_wxyz[i] = Finite(f[1 + i], name, n, "quaternion");
    for (int i = 0; i < 3; ++i)
      im.tvec[i] = Finite(f[5 + i], name, n, "translation");
    im.camera_id = ParseId(f[8], name, n, "CAMERA_ID");
    // The name is the rest of the line (it may contain spaces).
    const size_t name_start = static_cast<size_t>(f[9].data() - line.data());
    im.name = std::string(Trim(std::string_view(line).substr(name_start)));
    const double norm = im.qvec_wxyz.norm();
    if (std::fabs(norm - 1.0) > 1e-3) {
      FailAtLine(
          name, n, "quaternion norm " + FormatDouble(norm) + " is not 1");
    }
    // Points line (may be empty; comment lines are not allowed in between).
    std::string points;
    if (ReadTextLine(in, name, n, points)) {
      const auto p = SplitWhitespace(points);
      if (p.size() % 3 != 0)
        FailAtLine(name, n, "POINTS2D must be (X Y POINT3D_ID) triples");
      im.points2D.reserve(p.size() / 3);
      for (size_t i = 0; i < p.size(); i += 3) {
        im.points2D.emplace_back(Finite(p[i], name, n, "X"),
                                 Finite(p[i + 1], name, n, "Y"));
        const int64_t id = ParseInt64(p[i + 2], name, n, "POINT3D_ID");
        if (id < -1) FailAtLine(name, n, "POINT3D_ID must be >= -1");
        im.point3D_ids.push_back(id == -1 ? kColmapInvalidPoint3D
                                          : static_cast<uint64_t>(id));
      }
    }
    images.push_back(std::move(im));
  }
  return images;
}

std::vector<ColmapPoint3D> ReadColmapPoints3DText(std::istream& in,
                                                  const fs::path& name) {
  in.imbue(std::locale::classic());
  std::vector<ColmapPoint3D> points;
  std::string line;
  size_t n = 0;
  while (NextDataLine(in, name, n, line)) {
    const auto f = SplitWhitespace(line);
    if (f.size() < 8 || (f.size() - 8) % 2 != 0) {
      FailAtLine(
          name,
          n,
          "expected POINT3D_ID X Y Z R G B ERROR (IMAGE_ID POINT2D_IDX)...");
    }
    ColmapPoint3D p;
    const int64_t id = ParseInt64(f[0], name, n, "POINT3D_ID");
    if (id < 0) FailAtLine(name, n, "POINT3D_ID must be >= 0");
    p.point3D_id = static_cast<uint64_t>(id);
    for (int i = 0; i < 3; ++i) p.xyz[i] = Finite(f[1 + i], name, n, "XYZ");
    for (int i = 0; i < 3; ++i) {
      const int64_t c = ParseInt64(f[4 + i], name, n, "RGB");
      if (c < 0 || c > 255) FailAtLine(name, n, "RGB must be 0..255");
      p.rgb[i] = static_cast<uint8_t>(c);
    }
    p.error = ParseDouble(f[7], name, n, "ERROR");
    for (size_t i = 8; i < f.size(); i += 2) {
      p.track.push_back({ParseId(f[i], name, n, "IMAGE_ID"),
                         ParseId(f[i + 1], name, n, "POINT2D_IDX")});
    }
    points.push_back(std::move(p));
  }
  return points;
}

// ----------------------------------------------------------------- binary

std::vector<ColmapCamera> ReadColmapCamerasBinary(ByteSpan bytes,
                                                  const fs::path& name) {
  ByteReader in(bytes, name);
  if (bytes.empty()) in.Fail("empty file, expected a COLMAP cameras.bin");
  const uint64_t count = Count(in, 4 + 4 + 8 + 8, "camera");
  std::vector<ColmapCamera> cameras;
  cameras.reserve(static_cast<size_t>(count));
  for (uint64_t i = 0; i < count; ++i) {
    ColmapCamera c;
    c.camera_id = in.U32LE("camera id");
    const int32_t model_id = in.I32LE("camera model id");
    const auto model = ColmapModelById(model_id);
    if (!model)
      in.Fail("unknown COLMAP camera model id " + std::to_string(model_id));
    c.model = model->name;
    const uint64_t w = in.U64LE("camera width");
    const uint64_t h = in.U64LE("camera height");
    if (w > static_cast<uint64_t>(kMaxImageSide) ||
        h > static_cast<uint64_t>(kMaxImageSide)) {
      in.Fail("camera " + std::to_string(c.camera_id) + " declares size " +
              std::to_string(w) + "x" + std::to_string(h) + ", outside 1.." +
              std::to_string(kMaxImageSide));
    }
    c.width = static_cast<int64_t>(w);
    c.height = static_cast<int64_t>(h);
    for (int k = 0; k < model->num_params; ++k)
      c.params.push_back(FiniteF64(in, "camera param"));
    CheckCamera(c, name, "camera " + std::to_string(c.camera_id));
    cameras.push_back(std::move(c));
  }
  if (in.remaining() != 0)
    in.Fail("trailing data after " + std::to_string(count) + " cameras");
  return cameras;
}

std::vector<ColmapImage> ReadColmapImagesBinary(ByteSpan bytes,
                                                const fs::path& name) {
  ByteReader in(bytes, name);
  if (bytes.empty()) in.Fail("empty file, expected a COLMAP images.bin");
  const uint64_t count = Count(in, 4 + 7 * 8 + 4 + 1 + 8, "image");
  std::vector<ColmapImage> images;
  images.reserve(static_cast<size_t>(count));
  for (uint64_t i = 0; i < count; ++i) {
    ColmapImage im;
    im.image_id = in.U32LE("image id");
    for (int k = 0; k < 4; ++k)
      im.qvec_wxyz[k] = FiniteF64(in, "image quaternion");
    for (int k = 0; k < 3; ++k) im.tvec[k] = FiniteF64(in, "image translation");
    im.camera_id = in.U32LE("image camera id");
    while (true) {
      const uint8_t c = in.U8("image name (no NUL terminator)");
      if (c == 0) break;
      im.name.push_back(static_cast<char>(c));
      if (im.name.size() > 4096) in.Fail("image name longer than 4096 bytes");
    }
    if (std::fabs(im.qvec_wxyz.norm() - 1.0) > 1e-3) {
      in.Fail("image " + std::to_string(im.image_id) +
              ": quaternion norm is not 1");
    }
    const uint64_t n = Count(in, 24, "image points2D");
    im.points2D.reserve(static_cast<size_t>(n));
    im.point3D_ids.reserve(static_cast<size_t>(n));
    for (uint64_t k = 0; k < n; ++k) {
      const double x = FiniteF64(in, "point2D x");
      const double y = FiniteF64(in, "point2D y");
      im.points2D.emplace_back(x, y);
      im.point3D_ids.push_back(in.U64LE("point3D id"));
    }
    images.push_back(std::move(im));
  }
  if (in.remaining() != 0)
    in.Fail("trailing data after " + std::to_string(count) + " images");
  return images;
}

std::vector<ColmapPoint3D> ReadColmapPoints3DBinary(ByteSpan bytes,
                                                    const fs::path& name) {
  ByteReader in(bytes, name);
  if (bytes.empty()) in.Fail("empty file, expected a COLMAP points3D.bin");
  const uint64_t count = Count(in, 8 + 24 + 3 + 8 + 8, "point3D");
  std::vector<ColmapPoint3D> points;
  points.reserve(static_cast<size_t>(count));
  for (uint64_t i = 0; i < count; ++i) {
    ColmapPoint3D p;
    p.point3D_id = in.U64LE("point3D id");
    for (int k = 0; k < 3; ++k) p.xyz[k] = FiniteF64(in, "point3D xyz");
    for (int k = 0; k < 3; ++k) p.rgb[k] = in.U8("point3D rgb");
    p.error = in.F64LE("point3D error");
    const uint64_t n = Count(in, 8, "track");
    p.track.reserve(static_cast<size_t>(n));
    for (uint64_t k = 0; k < n; ++k) {
      ColmapTrackElement e;
      e.image_id = in.U32LE("track image id");
      e.point2D_idx = in.U32LE("track point2D index");
      p.track.push_back(e);
    }
    points.push_back(std::move(p));
  }
  if (in.remaining() != 0)
    in.Fail("trailing data after " + std::to_string(count) + " points");
  return points;
}

// ------------------------------------------------------------------ paths

namespace {

bool IsBinary(const fs::path& path) { return path.extension() == ".bin"; }

}  // namespace

std::vector<ColmapCamera> ReadColmapCameras(const fs::path& path) {
  if (IsBinary(path)) return ReadColmapCamerasBinary(ReadFileBytes(path), path);
  TextFile in = OpenTextFile(path);
  return ReadColmapCamerasText(in, path);
}

std::vector<ColmapImage> ReadColmapImages(const fs::path& path) {
  if (IsBinary(path)) return ReadColmapImagesBinary(ReadFileBytes(path), path);
  TextFile in = OpenTextFile(path);
  return ReadColmapImagesText(in, path);
}

std::vector<ColmapPoint3D> ReadColmapPoints3D(const fs::path& path) {
  if (IsBinary(path))
    return ReadColmapPoints3DBinary(ReadFileBytes(path), path);
  TextFile in = OpenTextFile(path);
  return ReadColmapPoints3DText(in, path);
}

// ---------------------------------------------------------------- writers

void WriteColmapCamerasText(std::ostream& out,
                            const std::vector<ColmapCamera>& cameras) {
  out.imbue(std::locale::classic());
  out << "# Camera list with one line of data per camera:\n"
         "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
         "# Number of cameras: "
      << cameras.size() << "\n";
  for (const ColmapCamera& c : cameras) {
    out << c.camera_id << " " << c.model << " " << c.width << " " << c.height;
    for (double p : c.params) out << " " << FormatDouble(p);
    out << "\n";
  }
}

void WriteColmapImagesText(std::ostream& out,
                           const std::vector<ColmapImage>& images) {
  out.imbue(std::locale::classic());
  out << "# Image list with two lines of data per image:\n"
         "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
         "#   POINTS2D[] as (X, Y, POINT3D_ID)\n";
  for (const ColmapImage& im : images) {
    out << im.image_id;
    for (int i = 0; i < 4; ++i) out << " " << FormatDouble(im.qvec_wxyz[i]);
    for (int i = 0; i < 3; ++i) out << " " << FormatDouble(im.tvec[i]);
    out << " " << im.camera_id << " " << im.name << "\n";
    for (size_t k = 0; k < im.points2D.size(); ++k) {
      if (k) out << " ";
      out << FormatDouble(im.points2D[k].x()) << " "
          << FormatDouble(im.points2D[k].y()) << " ";
      if (im.point3D_ids[k] == kColmapInvalidPoint3D) {
        out << -1;
      } else {
        out << im.point3D_ids[k];
      }
    }
    out << "\n";
  }
}

void WriteColmapPoints3DText(std::ostream& out,
                             const std::vector<ColmapPoint3D>& points) {
  out.imbue(std::locale::classic());
  out << "# 3D point list with one line of data per point:\n"
         "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, "
         "POINT2D_IDX)\n";
  for (const ColmapPoint3D& p : points) {
    out << p.point3D_id;
    for (int i = 0; i < 3; ++i) out << " " << FormatDouble(p.xyz[i]);
    for (int i = 0; i < 3; ++i) out << " " << static_cast<int>(p.rgb[i]);
    out << " " << FormatDouble(p.error);
    for (const ColmapTrackElement& e : p.track)
      out << " " << e.image_id << " " << e.point2D_idx;
    out << "\n";
  }
}

Bytes EncodeColmapCamerasBinary(const std::vector<ColmapCamera>& cameras) {
  Bytes out;
  AppendU64LE(out, cameras.size());
  for (const ColmapCamera& c : cameras) {
    const auto model = ColmapModelByName(c.model);
    if (!model || static_cast<int>(c.params.size()) != model->num_params) {
      throw std::invalid_argument(
          "EncodeColmapCamerasBinary: bad model or params");
    }
    AppendU32LE(out, c.camera_id);
    AppendU32LE(out, static_cast<uint32_t>(model->id));
    AppendU64LE(out, static_cast<uint64_t>(c.width));
    AppendU64LE(out, static_cast<uint64_t>(c.height));
    for (double p : c.params) AppendF64LE(out, p);
  }
  return out;
}

Bytes EncodeColmapImagesBinary(const std::vector<ColmapImage>& images) {
  Bytes out;
  AppendU64LE(out, images.size());
  for (const ColmapImage& im : images) {
    AppendU32LE(out, im.image_id);
    for (int i = 0; i < 4; ++i) AppendF64LE(out, im.qvec_wxyz[i]);
    for (int i = 0; i < 3; ++i) AppendF64LE(out, im.tvec[i]);
    AppendU32LE(out, im.camera_id);
    AppendString(out, im.name);
    out.push_back(0);
    AppendU64LE(out, im.points2D.size());
    for (size_t k = 0; k < im.points2D.size(); ++k) {
      AppendF64LE(out, im.points2D[k].x());
      AppendF64LE(out, im.points2D[k].y());
      AppendU64LE(out, im.point3D_ids[k]);
    }
  }
  return out;
}

Bytes EncodeColmapPoints3DBinary(const std::vector<ColmapPoint3D>& points) {
  Bytes out;
  AppendU64LE(out, points.size());
  for (const ColmapPoint3D& p : points) {
    AppendU64LE(out, p.point3D_id);
    for (int i = 0; i < 3; ++i) AppendF64LE(out, p.xyz[i]);
    for (int i = 0; i < 3; ++i) out.push_back(p.rgb[i]);
    AppendF64LE(out, p.error);
    AppendU64LE(out, p.track.size());
    for (const ColmapTrackElement& e : p.track) {
      AppendU32LE(out, e.image_id);
      AppendU32LE(out, e.point2D_idx);
    }
  }
  return out;
}

}  // namespace panconvert
