#include "formats/colmap_model.h"

#include "formats/test_util.h"

#include <gtest/gtest.h>

#include <sstream>

namespace panconvert {
namespace {

using testing::ExpectFileError;

std::vector<ColmapCamera> Cameras() {
  return {{1, "PINHOLE", 1600, 1200, {1200.5, 1201.25, 800.5, 600.25}},
          {2, "SIMPLE_RADIAL", 640, 480, {500.0, 320.0, 240.0, -0.0125}}};
}

std::vector<ColmapImage> Images() {
  ColmapImage a;
  a.image_id = 7;
  a.qvec_wxyz = Vector4d(0.5, 0.5, -0.5, 0.5);
  a.tvec = Vector3d(0.25, -1.5, 3.0);
  a.camera_id = 1;
  a.name = "549917433_99b38abc41_o.jpg";
  a.points2D = {Vector2d(10.5, 20.25), Vector2d(1.0, 2.0)};
  a.point3D_ids = {42, kColmapInvalidPoint3D};
  ColmapImage b = a;
  b.image_id = 8;
  b.name = "b.jpg";
  b.points2D.clear();
  b.point3D_ids.clear();
  return {a, b};
}

std::vector<ColmapPoint3D> Points() {
  ColmapPoint3D p;
  p.point3D_id = 42;
  p.xyz = Vector3d(1.5, -2.25, 10.0);
  p.rgb = {255, 0, 17};
  p.error = 0.75;
  p.track = {{7, 0}, {8, 3}};
  return {p};
}

template <typename T>
void ExpectSameImages(const std::vector<T>& a, const std::vector<T>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].image_id, b[i].image_id);
    EXPECT_EQ(a[i].qvec_wxyz, b[i].qvec_wxyz);
    EXPECT_EQ(a[i].tvec, b[i].tvec);
    EXPECT_EQ(a[i].name, b[i].name);
    EXPECT_EQ(a[i].points2D, b[i].points2D);
    EXPECT_EQ(a[i].point3D_ids, b[i].point3D_ids);
  }
}

TEST(ColmapModel, TextRoundTrip) {
  std::ostringstream c, i, p;
  WriteColmapCamerasText(c, Cameras());
  WriteColmapImagesText(i, Images());
  WriteColmapPoints3DText(p, Points());
  std::istringstream cin(c.str()), iin(i.str()), pin(p.str());
  const auto cams = ReadColmapCamerasText(cin, "cameras.txt");
  ASSERT_EQ(cams.size(), 2u);
  EXPECT_EQ(cams[1].model, "SIMPLE_RADIAL");
  EXPECT_EQ(cams[1].params, Cameras()[1].params);
  ExpectSameImages(ReadColmapImagesText(iin, "images.txt"), Images());
  const auto pts = ReadColmapPoints3DText(pin, "points3D.txt");
  ASSERT_EQ(pts.size(), 1u);
  EXPECT_EQ(pts[0].rgb, Points()[0].rgb);
  EXPECT_EQ(pts[0].track[1].point2D_idx, 3u);
}

TEST(ColmapModel, BinaryRoundTripBitExact) {
  const Bytes c = EncodeColmapCamerasBinary(Cameras());
  const Bytes i = EncodeColmapImagesBinary(Images());
  const Bytes p = EncodeColmapPoints3DBinary(Points());
  EXPECT_EQ(
      EncodeColmapCamerasBinary(ReadColmapCamerasBinary(c, "cameras.bin")), c);
  EXPECT_EQ(EncodeColmapImagesBinary(ReadColmapImagesBinary(i, "images.bin")),
            i);
  EXPECT_EQ(
      EncodeColmapPoints3DBinary(ReadColmapPoints3DBinary(p, "points3D.bin")),
      p);
  const auto dir = testing::TestDir();
  WriteFileBytes(dir / "images.bin", i);
  ExpectSameImages(ReadColmapImages(dir / "images.bin"), Images());
}

TEST(ColmapModel, ConventionsAtTheBoundary) {
  const auto pinhole = Cameras()[0].ToPinhole();
  ASSERT_TRUE(pinhole.has_value());
  EXPECT_EQ(pinhole->cx, 800.0);  // half-pixel centres -> integer centres
  EXPECT_EQ(pinhole->cy, 599.75);
  EXPECT_FALSE(Cameras()[1].ToPinhole().has_value());
  const Rigid3d pose = Images()[0].CamFromWorld();
  EXPECT_NEAR(pose.rotation.determinant(), 1.0, 1e-12);
  EXPECT_EQ(pose.translation, Vector3d(0.25, -1.5, 3.0));
}

TEST(ColmapModel, Errors) {
  auto cams = [](const std::string& t) {
    std::istringstream in(t);
    ReadColmapCamerasText(in, "cameras.txt");
  };
  ExpectFileError([&] { cams("1 PINHOLE 10 10 1 2 3\n"); },
                  "cameras.txt",
                  "needs 4 params");
  ExpectFileError([&] { cams("1 FANCY 10 10 1\n"); },
                  "cameras.txt",
                  "unknown camera model");
  ExpectFileError([&] { cams("# c\n1 PINHOLE 0 10 1 2 3 4\n"); },
                  "cameras.txt",
                  "outside 1..");
  auto images = [](const std::string& t) {
    std::istringstream in(t);
    ReadColmapImagesText(in, "images.txt");
  };
  ExpectFileError([&] { images("1 1 0 0 0 0 0 0 1 a.jpg\n1 2\n"); },
                  "images.txt",
                  "triples");
  ExpectFileError([&] { images("1 2 0 0 0 0 0 0 1 a.jpg\n\n"); },
                  "images.txt",
                  "quaternion norm");
  const Bytes good = EncodeColmapImagesBinary(Images());
  for (size_t n : {size_t{0},
                   size_t{4},
                   size_t{8},
                   size_t{30},
                   good.size() / 2,
                   good.size() - 1}) {
    const Bytes b(good.begin(), good.begin() + n);
    EXPECT_THROW(ReadColmapImagesBinary(b, "images.bin"), FileError) << n;
  }
  Bytes absurd = EncodeColmapPoints3DBinary(Points());
  absurd[7] = 0x7f;  // count ~ 9e18
  ExpectFileError([&] { ReadColmapPoints3DBinary(absurd, "points3D.bin"); },
                  "points3D.bin",
                  "truncated: point3D count");
  Bytes model = EncodeColmapCamerasBinary(Cameras());
  model[12] = 99;  // model id of the first camera
  ExpectFileError([&] { ReadColmapCamerasBinary(model, "cameras.bin"); },
                  "cameras.bin",
                  "unknown COLMAP camera model id 99");
  ExpectFileError(
      [&] { ReadColmapCameras(testing::TestDir() / "cameras.txt"); },
      "cameras.txt",
      "no such file");
}

}  // namespace
}  // namespace panconvert
