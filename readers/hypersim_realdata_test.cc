// Hypersim on the shipped real sample: the reader's route from the stored
// depth and poses against an independent numpy route, and the self-pair flow
// of the real frame.

#include "core/depth_flow.h"
#include "formats/hdf5_dataset.h"
#include "formats/hypersim_csv.h"
#include "formats/npy.h"
#include "formats/test_util.h"
#include "readers/hypersim.h"
#include "readers/reader_test_util.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <string>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using testing::ExpectFileError;
using testing::TestDir;

// The test's folder is removed afterwards.
using Hypersim = testing::TestRemovingItsDir;

std::string ExactText(double value) {
  char text[40];
  std::snprintf(text, sizeof(text), "%.17g", value);
  return text;
}

// The real scene ai_037_002 (tilt-shift; frame 0 depth, cam_00 poses, the
// contrib camera CSV) laid out natively. Its metadata_scene.csv is not in the
// source repository: meters_per_asset_unit is taken from the CSV's
// settings_units_info_meters_scale (0.01 for this scene).
TEST_F(Hypersim, RealSceneAgreesWithAnIndependentNumpyRoute) {
  PANCONVERT_REAL_SAMPLE(real, "hypersim/ai_037_002");
  if (std::system("/usr/bin/python3 -c 'import h5py, numpy' 2>/dev/null") !=
      0) {
    GTEST_SKIP() << "/usr/bin/python3 with h5py and numpy is not available";
  }
  const fs::path root = TestDir() / "hypersim";
  const fs::path scene = root / "ai_037_002";
  fs::create_directories(scene / "_detail/cam_00");
  fs::create_directories(scene / "images/scene_cam_00_geometry_hdf5");
  fs::copy_file(real / "../metadata_camera_parameters.csv",
                root / "metadata_camera_parameters.csv");
  for (const char* name : {"camera_keyframe_orientations.hdf5",
                           "camera_keyframe_positions.hdf5"}) {
    fs::copy_file(real / "_detail/cam_00" / name,
                  scene / "_detail/cam_00" / name);
  }
  fs::copy_file(
      real / "images/scene_cam_00_geometry_hdf5/frame.0000.depth_meters.hdf5",
      scene / "images/scene_cam_00_geometry_hdf5/frame.0000.depth_meters.hdf5");
  const HypersimSceneCamera row =
      ReadHypersimCameraParameters(root / "metadata_camera_parameters.csv")
          .at("ai_037_002");
  WriteFileBytes(scene / "_detail/metadata_scene.csv",
                 AsBytes("parameter_name,parameter_value\n"
                         "meters_per_asset_unit," +
                         ExactText(row.meters_scale) + "\n"));

  const HypersimFrame frame =
      ReadHypersimFrame(root, "ai_037_002", "cam_00", 0);
  ASSERT_EQ(frame.distance.size(), cv::Size(1024, 768));
  EXPECT_NE(RayFromPixelMatrix(frame.camera)(2, 1), 0.0)
      << "ai_037_002 is a tilt-shift scene";
  // Our route: world point (asset units) = (cam_from_world^-1 X_cam) / mpau,
  // X_cam = Unproject(pixel centre, distance) in OpenCV axes.
  const Rigid3d world_from_cam = frame.cam_from_world.Inverse();
  cv::Mat ours(768, 1024, CV_64FC3);
  int finite = 0;
  for (int y = 0; y < 768; ++y) {
    for (int x = 0; x < 1024; ++x) {
      const float r = frame.distance.at<float>(y, x);
      if (!std::isfinite(r)) {
        ours.at<cv::Vec3d>(y, x) = cv::Vec3d::all(std::nan(""));
        continue;
      }
      ++finite;
      const Vector3d world =
          world_from_cam *
          Unproject(frame.camera, Vector2d(x, y), r, DepthKind::kRayDistance) /
          frame.meters_per_asset_unit;
      ours.at<cv::Vec3d>(y, x) = cv::Vec3d(world.x(), world.y(), world.z());
    }
  }
  EXPECT_EQ(finite, 1024 * 768) << "this frame sees geometry everywhere";

  // The numpy route of the authors' notebook 01 (contrib/mikeroberts3000):
  // u, v at pixel centres, ray = M_cam_from_uv [u, v, 1] in Hypersim camera
  // axes, point = R_world_from_cam (ray / |ray| * depth / mpau) + position.
  // It also projects the points back with M_proj and reports the largest
  // distance to the pixel centre (the pixel-centre convention check).
  const fs::path script = root / "route.py";
  const fs::path points = root / "points.npy";
  const fs::path report = root / "report.txt";
  WriteFileBytes(script, AsBytes(R"PY(
import csv, sys
import h5py, numpy as np
root, out, report = sys.argv[1], sys.argv[2], sys.argv[3]
with open(root + "/metadata_camera_parameters.csv") as f:
    row = [r for r in csv.DictReader(f) if r["scene_name"] == "ai_037_002"][0]
M = np.array([[float(row["M_cam_from_uv_%d%d" % (i, j)]) for j in range(3)] for i in range(3)])
P = np.array([[float(row["M_proj_%d%d" % (i, j)]) for j in range(4)] for i in range(4)])
mpau = float(row["settings_units_info_meters_scale"])
d = root + "/ai_037_002/"
depth = h5py.File(d + "images/scene_cam_00_geometry_hdf5/frame.0000.depth_meters.hdf5", "r")["dataset"][:].astype(np.float64)
R = h5py.File(d + "_detail/cam_00/camera_keyframe_orientations.hdf5", "r")["dataset"][0]
c = h5py.File(d + "_detail/cam_00/camera_keyframe_positions.hdf5", "r")["dataset"][0]
H, W = depth.shape
u = (2 * np.arange(W) + 1) / W - 1
v = 1 - (2 * np.arange(H) + 1) / H
uu, vv = np.meshgrid(u, v)
uv1 = np.stack([uu, vv, np.ones_like(uu)], axis=-1)
rays = uv1 @ M.T
rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
cam = rays * (depth / mpau)[..., None]
world = cam @ R.T + c
np.save(out, world)
clip = np.concatenate([cam, np.ones_like(cam[..., :1])], axis=-1) @ P.T
ndc = clip[..., :2] / clip[..., 3:4]
px = (ndc[..., 0] + 1) * W / 2 - 0.5
py = (1 - ndc[..., 1]) * H / 2 - 0.5
xx, yy = np.meshgrid(np.arange(W), np.arange(H))
open(report, "w").write("%.17g\n" % max(np.abs(px - xx).max(), np.abs(py - yy).max()))
)PY"));
  const std::string command = "/usr/bin/python3 " + script.string() + " " +
                              root.string() + " " + points.string() + " " +
                              report.string();
  ASSERT_EQ(std::system(command.c_str()), 0) << command;
  const cv::Mat theirs = ArrayToMat(ReadNpy(points), points, CV_64F);
  ASSERT_EQ(theirs.size(), ours.size());
  double max_diff = 0.0, max_coordinate = 0.0;
  for (int y = 0; y < 768; ++y) {
    for (int x = 0; x < 1024; ++x) {
      const cv::Vec3d a = ours.at<cv::Vec3d>(y, x);
      const cv::Vec3d b = theirs.at<cv::Vec3d>(y, x);
      max_diff = std::max(max_diff, cv::norm(a - b, cv::NORM_INF));
      max_coordinate = std::max(max_coordinate, cv::norm(b, cv::NORM_INF));
    }
  }
  // Both routes are double precision from the same float16 values. What
  // separates them: the stored rotation is orthonormal only to about 1e-8
  // (float32 origin), and our pose inverts it by transposition (cam_from_world
  // = [R^T | -R^T c], world_from_cam = its inverse), which moves points by
  // up to |R^T R - I| (|c| + |X|).
  const Array orientations = ReadHdf5Dataset(
      scene / "_detail/cam_00/camera_keyframe_orientations.hdf5", "dataset");
  Matrix3d r0;
  for (int k = 0; k < 9; ++k) r0(k / 3, k % 3) = orientations.GetAsDouble(k);
  const double orthonormality =
      (r0.transpose() * r0 - Matrix3d::Identity()).cwiseAbs().maxCoeff();
  EXPECT_LE(orthonormality, 1e-6);
  EXPECT_LE(max_diff, (6.0 * orthonormality + 1e-12) * 2.0 * max_coordinate)
      << "asset units; |R^T R - I| = " << orthonormality;
  double reprojection = std::numeric_limits<double>::quiet_NaN();
  std::ifstream report_in(report);
  ASSERT_TRUE(static_cast<bool>(report_in >> reprojection)) << report;
  EXPECT_LE(reprojection, 1e-6)
      << "M_proj reprojects the points onto the pixel centres (2x+1)/W - 1";
  std::printf(
      "hypersim real ai_037_002: world points agree to %.3g asset "
      "units (max |coordinate| %.1f, |R^T R - I| %.3g); M_proj reprojection "
      "%.3g px\n",
      max_diff,
      max_coordinate,
      orthonormality,
      reprojection);

  // Flow from the frame to itself: zero, valid wherever there is geometry.
  const DepthToFlowResult self = DepthPoseToFlow(frame.camera,
                                                 frame.distance,
                                                 frame.camera,
                                                 Rigid3d(),
                                                 DepthKind::kRayDistance,
                                                 frame.distance);
  // Valid everywhere except where rounding puts the reprojection of a border
  // pixel a hair outside [0, W - 1] x [0, H - 1]: core's in-view rule has no
  // rounding guard (the ray caster's has 1e-9 px).
  int border_out_of_view = 0;
  for (int y = 0; y < 768; ++y) {
    for (int x = 0; x < 1024; ++x) {
      if (self.flow.valid.at<uint8_t>(y, x) == kValid) continue;
      const bool border = x == 0 || y == 0 || x == 1023 || y == 767;
      const bool out_of_view =
          self.status.at<uint8_t>(y, x) ==
          static_cast<uint8_t>(CorrespondenceStatus::kOutOfView);
      EXPECT_TRUE(border && out_of_view) << x << "," << y;
      ++border_out_of_view;
    }
  }
  EXPECT_EQ(cv::countNonZero(self.flow.valid) + border_out_of_view, finite);
  EXPECT_LE(cv::norm(self.flow.flow, cv::NORM_INF), 1e-6);
  std::printf(
      "hypersim real self-pair: %d of %d pixels valid (%d border "
      "pixels out of view by rounding), max |flow| %.3g px\n",
      cv::countNonZero(self.flow.valid),
      finite,
      border_out_of_view,
      cv::norm(self.flow.flow, cv::NORM_INF));

  // The reader enumerates the single frame but forms no pair from it: the
  // framework's empty-enumeration error.
  ExpectFileError([&] { testing::OpenReader(HypersimReader(), root); },
                  "hypersim",
                  "holds no Hypersim sample");
}

}  // namespace
}  // namespace panconvert
