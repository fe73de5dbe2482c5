#include "formats/camera_text.h"

#include "formats/test_util.h"

#include <gtest/gtest.h>

#include <clocale>
#include <sstream>

namespace panconvert {
namespace {

using testing::ExpectFileError;

const char kCalib[] =
    "cam0=[999.421 0 294.182; 0 999.421 252.932; 0 0 1]\n"
    "cam1=[999.421 0 326.96; 0 999.421 252.932; 0 0 1]\n"
    "doffs=32.778\nbaseline=193.001\nwidth=741\nheight=497\nndisp=70\nvmin=7\n";

TEST(MiddleburyCalib, ParseAndRoundTrip) {
  std::istringstream in(kCalib);
  const MiddleburyCalib c = ReadMiddleburyCalib(in, "calib.txt");
  EXPECT_EQ(c.cam0(0, 0), 999.421);
  EXPECT_EQ(c.cam0(0, 2), 294.182);
  EXPECT_EQ(c.cam1(0, 2), 326.96);
  EXPECT_EQ(c.doffs, 32.778);
  EXPECT_EQ(c.baseline, 193.001);
  EXPECT_EQ(c.width, 741);
  EXPECT_EQ(c.height, 497);
  EXPECT_EQ(c.ndisp, 70);
  EXPECT_EQ(c.entries.at("vmin"), "7");
  std::ostringstream out;
  WriteMiddleburyCalib(out, c);
  std::istringstream again(out.str());
  const MiddleburyCalib d = ReadMiddleburyCalib(again, "calib.txt");
  EXPECT_EQ(d.cam0, c.cam0);
  EXPECT_EQ(d.cam1, c.cam1);
  EXPECT_EQ(d.doffs, c.doffs);
  EXPECT_EQ(d.entries, c.entries);
}

TEST(MiddleburyCalib, Errors) {
  auto parse = [](const std::string& text) {
    std::istringstream in(text);
    ReadMiddleburyCalib(in, "calib.txt");
  };
  ExpectFileError([&] { parse(""); }, "calib.txt", "no 'cam0'");
  std::string two_rows = kCalib;
  two_rows.erase(two_rows.find("; 0 0 1]"), 7);
  ExpectFileError(
      [&] { parse(two_rows); }, "calib.txt", "line 1: cam0 must be a 3x3");
  ExpectFileError(
      [&] { parse("garbage\n"); }, "calib.txt", "line 1: expected key=value");
  std::string bad = kCalib;
  bad.replace(bad.find("32.778"), 6, "3,2778");
  ExpectFileError(
      [&] { parse(bad); }, "calib.txt", "doffs '3,2778' is not a number");
  std::string big = kCalib;
  big.replace(big.find("width=741"), 9, "width=99999999");
  ExpectFileError([&] { parse(big); }, "calib.txt", "outside 1..");
  ExpectFileError(
      [&] { parse(std::string("cam0=\0x", 7)); }, "calib.txt", "NUL byte");
  std::string dup = kCalib;
  dup += "doffs=1\n";
  ExpectFileError([&] { parse(dup); }, "calib.txt", "duplicate key 'doffs'");
}

TEST(MiddleburyCalib, LocaleIndependent) {
  const char* old = std::setlocale(LC_ALL, nullptr);
  const std::string saved = old ? old : "C";
  if (std::setlocale(LC_ALL, "de_DE.UTF-8") == nullptr) {
    std::setlocale(LC_ALL, "C");
  }
  std::istringstream in(kCalib);
  EXPECT_EQ(ReadMiddleburyCalib(in, "calib.txt").doffs, 32.778);
  std::setlocale(LC_ALL, saved.c_str());
}

TEST(MiddleburyCalib, RealMotorcycle) {
  PANCONVERT_REAL_SAMPLE(path, "middlebury2014/trainingQ/Motorcycle/calib.txt");
  const MiddleburyCalib c = ReadMiddleburyCalib(path);
  EXPECT_EQ(c.cam0(0, 0), 999.421);
  EXPECT_EQ(c.cam0(1, 2), 252.932);
  EXPECT_EQ(c.cam1(0, 2), 326.96);
  EXPECT_EQ(c.doffs, 32.778);  // = cx1 - cx0 = 326.96 - 294.182
  EXPECT_NEAR(c.cam1(0, 2) - c.cam0(0, 2), c.doffs, 1e-9);
  EXPECT_EQ(c.baseline, 193.001);
  EXPECT_EQ(c.width, 741);
  EXPECT_EQ(c.height, 497);
  EXPECT_EQ(c.ndisp, 70);
  EXPECT_EQ(c.entries.size(), 12u);
}

TEST(TartanAirPoses, ParseRoundTripAndConvert) {
  std::istringstream in(
      "1 2 3 0 0 0 1\n\n4 5 6 0 0 0.7071067811865476 0.7071067811865476\n");
  const auto poses = ReadTartanAirPoses(in, "pose_left.txt");
  ASSERT_EQ(poses.size(), 2u);
  EXPECT_EQ(poses[0].position, Vector3d(1, 2, 3));
  EXPECT_EQ(poses[1].quaternion_xyzw[3], 0.7071067811865476);
  // Identity NED pose: camera x (forward) is OpenCV z. The camera centre maps
  // to the origin of cam_from_world.
  const Rigid3d cam_from_world = poses[0].CamFromWorld();
  EXPECT_NEAR((cam_from_world * Vector3d(1, 2, 3)).norm(), 0.0, 1e-12);
  std::ostringstream out;
  WriteTartanAirPoses(out, poses);
  std::istringstream again(out.str());
  const auto back = ReadTartanAirPoses(again, "pose_left.txt");
  EXPECT_EQ(back[1].position, poses[1].position);
  EXPECT_EQ(back[1].quaternion_xyzw, poses[1].quaternion_xyzw);
}

TEST(TartanAirPoses, Errors) {
  auto parse = [](const std::string& text) {
    std::istringstream in(text);
    ReadTartanAirPoses(in, "pose_left.txt");
  };
  ExpectFileError([&] { parse(""); }, "pose_left.txt", "no poses");
  ExpectFileError([&] { parse("1 2 3 0 0 0\n"); },
                  "pose_left.txt",
                  "line 1: expected 7 numbers");
  ExpectFileError(
      [&] { parse("1 2 3 0 0 0 2\n"); }, "pose_left.txt", "quaternion norm");
  ExpectFileError([&] { parse("1 2 3 0 0 0 1\n1 2 x 0 0 0 1\n"); },
                  "pose_left.txt",
                  "line 2: pose value 'x'");
  ExpectFileError(
      [&] { parse("nan 2 3 0 0 0 1\n"); }, "pose_left.txt", "not finite");
  ExpectFileError(
      [&] { ReadTartanAirPoses(testing::TestDir() / "pose_left.txt"); },
      "pose_left.txt",
      "no such file");
}

// Facts: SOURCES.md and python3 (189 non-empty lines, first line values).
TEST(TartanAirPoses, RealTrajectory) {
  PANCONVERT_REAL_SAMPLE(path, "tartanair_seq/pose_left.txt");
  const auto poses = ReadTartanAirPoses(path);
  ASSERT_EQ(poses.size(), 189u);
  EXPECT_EQ(poses[0].position.x(), -1.284026908874511719e+01);
  EXPECT_EQ(poses[0].quaternion_xyzw[3], 3.151265680789947510e-01);
  EXPECT_EQ(poses[188].position.y(), 2.674341583251953125e+01);
  for (const TartanAirPose& p : poses) {
    const Rigid3d c = p.CamFromWorld();
    EXPECT_NEAR(c.rotation.determinant(), 1.0, 1e-6);
  }
}

TEST(Vkitti2Text, IntrinsicsAndExtrinsicsRoundTrip) {
  std::istringstream in(
      "frame cameraID K[0,0] K[1,1] K[0,2] K[1,2]\n0 0 725.0087 725.0087 620.5 "
      "187\n"
      "0 1 725.0087 725.0087 620.5 187\n");
  const auto intr = ReadVkitti2Intrinsics(in, "intrinsic.txt");
  ASSERT_EQ(intr.size(), 2u);
  EXPECT_EQ(intr[1].camera, 1);
  EXPECT_EQ(intr[0].fx, 725.0087);
  EXPECT_EQ(intr[0].cy, 187.0);
  std::ostringstream out;
  WriteVkitti2Intrinsics(out, intr);
  std::istringstream again(out.str());
  EXPECT_EQ(ReadVkitti2Intrinsics(again, "intrinsic.txt")[1].cx, 620.5);

  std::vector<Vkitti2Extrinsics> ext(1);
  ext[0].frame = 3;
  ext[0].camera = 1;
  ext[0].matrix << 1, 0, 0, 0.5, 0, 1, 0, -0.25, 0, 0, 1, 10, 0, 0, 0, 1;
  std::ostringstream eout;
  WriteVkitti2Extrinsics(eout, ext);
  std::istringstream ein(eout.str());
  const auto eback = ReadVkitti2Extrinsics(ein, "extrinsic.txt");
  ASSERT_EQ(eback.size(), 1u);
  EXPECT_EQ(eback[0].frame, 3);
  EXPECT_EQ(eback[0].matrix, ext[0].matrix);
}

TEST(Vkitti2Text, Errors) {
  auto intr = [](const std::string& text) {
    std::istringstream in(text);
    ReadVkitti2Intrinsics(in, "intrinsic.txt");
  };
  ExpectFileError([&] { intr(""); }, "intrinsic.txt", "empty file");
  ExpectFileError([&] { intr("a b c\n"); }, "intrinsic.txt", "header");
  ExpectFileError([&] { intr("frame cameraID a b c d\n0 0 1 2 3\n"); },
                  "intrinsic.txt",
                  "line 2: expected 6 columns");
  ExpectFileError([&] { intr("frame cameraID a b c d\n-1 0 1 2 3 4\n"); },
                  "intrinsic.txt",
                  "out of range");
}

TEST(Vkitti2Text, ExtrinsicsHeaderAndCamFromWorld) {
  std::vector<Vkitti2Extrinsics> ext(1);
  ext[0].matrix << 0, 0, 1, 2, 0, 1, 0, -1.5, -1, 0, 0, 4, 0, 0, 0, 1;
  std::ostringstream out;
  WriteVkitti2Extrinsics(out, ext);
  const std::string text = out.str();
  EXPECT_EQ(text.substr(0, text.find('\n')),
            "frame cameraID r1,1 r1,2 r1,3 t1 r2,1 r2,2 r2,3 t2 r3,1 r3,2 "
            "r3,3 t3 0 0 0 1");
  // w2c in OpenCV axes: the world point (0, 0, 0) is at t in the camera.
  const Rigid3d cam_from_world = ext[0].CamFromWorld();
  EXPECT_EQ(cam_from_world * Vector3d::Zero(), Vector3d(2, -1.5, 4));
  Vkitti2Extrinsics skewed = ext[0];
  skewed.matrix(0, 0) = 2.0;
  EXPECT_THROW(skewed.CamFromWorld(), std::invalid_argument);
  ExpectFileError(
      [] {
        std::istringstream in(
            "frame cameraID r1,1 r1,2 r1,3 t1 r2,1 r2,2 r2,3 t2 r3,1 r3,2 "
            "r3,3 t3 0 0 0 1\n0 0 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0\n");
        ReadVkitti2Extrinsics(in, "extrinsic.txt");
      },
      "extrinsic.txt",
      "line 2: expected 18 columns, found 17");
}

// A c2w matrix with Blender camera axes: identity means the camera looks
// along world -z with its y axis along world +y (up in the image), so the
// world point (1, 2, -5) is at OpenCV (1, -2, 5): right, up, 5 in front.
TEST(SceneFlowCameraData, ParseConvertAndRoundTrip) {
  std::ostringstream text;
  text << "Frame 6\n"
          "L 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n"
          "R 1 0 0 1 0 1 0 0 0 0 1 0 0 0 0 1\n"
          "\n"
          "Frame 7\n"
          "L 0 -1 0 10 1 0 0 20 0 0 1 30 0.0 0.0 0.0 1.0\n"
          "R 0 -1 0 10 1 0 0 21 0 0 1 30 0.0 0.0 0.0 1.0\n";
  std::istringstream in(text.str());
  const auto frames = ReadSceneFlowCameraData(in, "camera_data.txt");
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_EQ(frames[0].frame, 6);
  EXPECT_EQ(frames[1].frame, 7);
  EXPECT_EQ(frames[1].left(1, 3), 20.0);
  const Rigid3d left = frames[0].LeftCamFromWorld();
  EXPECT_LT((left * Vector3d(1, 2, -5) - Vector3d(1, -2, 5)).norm(), 1e-12);
  // R is 1 unit along the left camera's x axis: -1 in its own x.
  const Rigid3d right = frames[0].RightCamFromWorld();
  EXPECT_LT((right * Vector3d(0, 0, -5) - Vector3d(-1, 0, 5)).norm(), 1e-12);
  // Frame 7: camera x axis = world +y; its centre (10, 21, 30) for R.
  const Rigid3d right7 = frames[1].RightCamFromWorld();
  EXPECT_LT((right7 * Vector3d(10, 21, 30)).norm(), 1e-12);
  EXPECT_LT((right7 * Vector3d(10, 22, 30) - Vector3d(1, 0, 0)).norm(), 1e-12);

  std::ostringstream out;
  WriteSceneFlowCameraData(out, frames);
  std::istringstream again(out.str());
  const auto back = ReadSceneFlowCameraData(again, "camera_data.txt");
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[1].frame, 7);
  EXPECT_EQ(back[1].left, frames[1].left);
  EXPECT_EQ(back[0].right, frames[0].right);
}

// Rotations printed from float32 (as in the shipped files, e.g. a diagonal
// of 1.00000011921) are accepted and projected onto the nearest rotation.
TEST(SceneFlowCameraData, Float32RotationsAreProjected) {
  std::istringstream in(
      "Frame 0\n"
      "L 1.00000011921 0 0 0 0 0.999999940395 0 0 0 0 1 0 0 0 0 1\n"
      "R 1 0 0 1 0 1 0 0 0 0 1 0 0 0 0 1\n");
  const auto frames = ReadSceneFlowCameraData(in, "camera_data.txt");
  const Rigid3d pose = frames[0].LeftCamFromWorld();
  EXPECT_LT(
      (pose.rotation * pose.rotation.transpose() - Matrix3d::Identity()).norm(),
      1e-12);
}

TEST(SceneFlowCameraData, Errors) {
  auto parse = [](const std::string& text) {
    std::istringstream in(text);
    ReadSceneFlowCameraData(in, "camera_data.txt");
  };
  const std::string l = "L 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n";
  const std::string r = "R 1 0 0 1 0 1 0 0 0 0 1 0 0 0 0 1\n";
  ExpectFileError([&] { parse(""); }, "camera_data.txt", "holds no frames");
  ExpectFileError([&] { parse("L 1 2\n"); },
                  "camera_data.txt",
                  "line 1: expected 'Frame <number>'");
  ExpectFileError([&] { parse("Frame x\n"); },
                  "camera_data.txt",
                  "line 1: frame number 'x'");
  ExpectFileError([&] { parse("Frame 1\n" + r); },
                  "camera_data.txt",
                  "line 2: expected 'L' and 16 numbers for frame 1");
  ExpectFileError([&] { parse("Frame 1\nL 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0\n"); },
                  "camera_data.txt",
                  "line 2: expected 'L' and 16 numbers for frame 1, found 16");
  ExpectFileError([&] { parse("Frame 1\n" + l); },
                  "camera_data.txt",
                  "ends inside the block of frame 1");
  ExpectFileError(
      [&] { parse("Frame 1\n" + l + "R 1 0 0 1 0 1 0 0 0 0 1 0 0 0 1 1\n"); },
      "camera_data.txt",
      "line 3: last matrix row is not 0 0 0 1");
  ExpectFileError(
      [&] { parse("Frame 1\nL 2 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n" + r); },
      "camera_data.txt",
      "line 2: rotation block is not a rotation");
  ExpectFileError(
      [&] { parse("Frame 1\nL 1 0 0 nan 0 1 0 0 0 0 1 0 0 0 0 1\n" + r); },
      "camera_data.txt",
      "line 2: value is not finite");
  ExpectFileError([&] { parse("Frame 1\n" + l + r + "\nFrame 1\n" + l + r); },
                  "camera_data.txt",
                  "line 5: frame 1 is listed again (first at line 1)");
  ExpectFileError(
      [&] { ReadSceneFlowCameraData(testing::TestDir() / "camera_data.txt"); },
      "camera_data.txt",
      "no such file");
}

TEST(SpringIntrinsics, ParseAndRoundTrip) {
  std::istringstream in(
      "1402.5 1402.5 960 540\n\n1.4e+03 1400.25 959.5 539.5\n");
  const std::vector<SpringIntrinsics> rows =
      ReadSpringIntrinsics(in, "intrinsics.txt");
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0].fx, 1402.5);
  EXPECT_EQ(rows[1].fx, 1400.0);
  EXPECT_EQ(rows[1].fy, 1400.25);
  EXPECT_EQ(rows[1].cx, 959.5);
  EXPECT_EQ(rows[1].cy, 539.5);
  std::ostringstream out;
  WriteSpringIntrinsics(out, rows);
  std::istringstream again(out.str());
  const std::vector<SpringIntrinsics> back =
      ReadSpringIntrinsics(again, "intrinsics.txt");
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[1].fy, rows[1].fy);
  EXPECT_EQ(back[0].cx, rows[0].cx);
}

TEST(SpringIntrinsics, Errors) {
  auto parse = [](const std::string& text) {
    std::istringstream in(text);
    ReadSpringIntrinsics(in, "intrinsics.txt");
  };
  ExpectFileError([&] { parse(""); }, "intrinsics.txt", "holds no rows");
  ExpectFileError([&] { parse("1 1 2 2\n1 2 3\n"); },
                  "intrinsics.txt",
                  "line 2: expected 4 numbers (fx fy cx cy), found 3");
  ExpectFileError(
      [&] { parse("1 1 x 2\n"); }, "intrinsics.txt", "'x' is not a number");
  ExpectFileError(
      [&] { parse("0 1 2 2\n"); }, "intrinsics.txt", "line 1: focal lengths");
  ExpectFileError(
      [&] { parse("1 1 nan 2\n"); }, "intrinsics.txt", "not finite");
}

// Rows of a KITTI 2015 calib_cam_to_cam file (sequence 000000 values).
const char kKittiCamToCam[] =
    "calib_time: 09-Jan-2012 13:57:47\n"
    "corner_dist: 9.950000e-02\n"
    "P_rect_02: 7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 "
    "0.000000e+00 7.215377e+02 1.728540e+02 2.163791e-01 0.000000e+00 "
    "0.000000e+00 1.000000e+00 2.745884e-03\n"
    "P_rect_03: 7.215377e+02 0.000000e+00 6.095593e+02 -3.395242e+02 "
    "0.000000e+00 7.215377e+02 1.728540e+02 2.199936e+00 0.000000e+00 "
    "0.000000e+00 1.000000e+00 2.729905e-03\n";

TEST(KittiCalib, ParsesRowsAndRectifiedCameras) {
  std::istringstream in(kKittiCamToCam);
  const KittiCalib calib = ReadKittiCalib(in, "000000.txt");
  ASSERT_EQ(calib.rows.size(), 4u);
  EXPECT_EQ(calib.rows[0].second, "09-Jan-2012 13:57:47");
  EXPECT_EQ(calib.line_of.at("P_rect_03"), 4u);
  EXPECT_TRUE(calib.Has("corner_dist"));
  const Matrix3x4d p2 = calib.Matrix3x4("P_rect_02");
  EXPECT_EQ(p2(0, 3), 44.85728);
  EXPECT_EQ(p2(2, 3), 2.745884e-03);
  const KittiRectifiedCamera c2 = KittiCameraFromProjection(calib, "P_rect_02");
  const KittiRectifiedCamera c3 = KittiCameraFromProjection(calib, "P_rect_03");
  EXPECT_EQ(c2.K(0, 0), 721.5377);
  EXPECT_EQ(c2.K(1, 2), 172.854);
  // K t must give back the stored last column.
  EXPECT_LT((c2.K * c2.t - p2.col(3)).norm(), 1e-12);
  EXPECT_NEAR(c2.t.z(), 2.745884e-03, 1e-15);
  // Camera 2 (left colour) sits ~6 cm left of camera 0, camera 3 ~47 cm
  // right: the colour baseline is t2.x - t3.x ~ 0.53 m.
  EXPECT_NEAR(c2.t.x(), (44.85728 - 609.5593 * 2.745884e-03) / 721.5377, 1e-12);
  EXPECT_NEAR(c2.t.x() - c3.t.x(), 0.5327, 1e-3);
}

TEST(KittiCalib, WriteRowRoundTrips) {
  std::ostringstream out;
  WriteKittiCalibRow(out,
                     "P2",
                     {707.0912,
                      0,
                      601.8873,
                      46.88783,
                      0,
                      707.0912,
                      183.1104,
                      0.1178601,
                      0,
                      0,
                      1,
                      6.203223e-03});
  EXPECT_EQ(out.str().substr(0, 18), "P2: 7.070912e+02 0");
  std::istringstream in(out.str());
  const KittiCalib calib = ReadKittiCalib(in, "calib.txt");
  EXPECT_EQ(calib.Matrix3x4("P2")(1, 2), 183.1104);
  EXPECT_EQ(calib.Matrix3x4("P2")(2, 3), 6.203223e-03);
}

TEST(KittiCalib, Errors) {
  auto parse = [](const std::string& text) {
    std::istringstream in(text);
    return ReadKittiCalib(in, "000000.txt");
  };
  ExpectFileError([&] { parse(""); }, "000000.txt", "empty");
  ExpectFileError(
      [&] { parse("P0: 1\nno colon\n"); }, "000000.txt", "line 2: expected");
  ExpectFileError(
      [&] { parse("P0: 1\nP0: 2\n"); }, "000000.txt", "line 2: duplicate key");
  ExpectFileError([&] { parse("P0: 1 2 3\n").Matrix3x4("P2"); },
                  "000000.txt",
                  "has no 'P2' row");
  ExpectFileError([&] { parse("a: 1\nP2: 1 2 3\n").Matrix3x4("P2"); },
                  "000000.txt",
                  "line 2: P2 must hold 12 numbers");
  ExpectFileError(
      [&] { parse("P2: 1 0 0 0 0 1 0 0 0 0 1 y\n").Matrix3x4("P2"); },
      "000000.txt",
      "'y' is not a number");
  ExpectFileError(
      [&] {
        KittiCameraFromProjection(parse("P2: 1 0 0 0 0 1 0 0 0 0 2 0\n"), "P2");
      },
      "000000.txt",
      "line 1: P2 is not K [I | t]");
  ExpectFileError(
      [&] {
        KittiCameraFromProjection(parse("P2: -1 0 0 0 0 1 0 0 0 0 1 0\n"),
                                  "P2");
      },
      "000000.txt",
      "is not K [I | t]");
}

}  // namespace
}  // namespace panconvert
