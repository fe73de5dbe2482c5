#include "formats/dynamic_replica_annotations.h"

#include "core/pose.h"
#include "formats/file_error.h"
#include "formats/test_util.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <stdexcept>
#include <string>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::ExpectFileError;
using testing::TestDir;

// Hand-worked PyTorch3D NDC example, 1280 x 720, ndc_isotropic: s = 360,
// f = 1.8 -> 648 px; p = (0.1, -0.05) -> PyTorch3D screen centre (640 - 36,
// 360 + 18) = (604, 378), integer-centre (603.5, 377.5). ndc_norm_image_bounds
// scales per axis: s = (640, 360).
TEST(PinholeFromPyTorch3DNdc, HandWorkedIntrinsics) {
  const PinholeCamera iso = PinholeFromPyTorch3DNdc(
      Vector2d(1.8, 1.8), Vector2d(0.1, -0.05), "ndc_isotropic", 1280, 720);
  EXPECT_DOUBLE_EQ(iso.fx, 648.0);
  EXPECT_DOUBLE_EQ(iso.fy, 648.0);
  EXPECT_DOUBLE_EQ(iso.cx, 603.5);
  EXPECT_DOUBLE_EQ(iso.cy, 377.5);
  const PinholeCamera bounds = PinholeFromPyTorch3DNdc(Vector2d(1.8, 1.8),
                                                       Vector2d(0.1, -0.05),
                                                       "ndc_norm_image_bounds",
                                                       1280,
                                                       720);
  EXPECT_DOUBLE_EQ(bounds.fx, 1152.0);
  EXPECT_DOUBLE_EQ(bounds.fy, 648.0);
  EXPECT_DOUBLE_EQ(bounds.cx, 640.0 - 64.0 - 0.5);
  EXPECT_DOUBLE_EQ(bounds.cy, 377.5);
  EXPECT_THROW(PinholeFromPyTorch3DNdc(
                   Vector2d(1, 1), Vector2d(0, 0), "screen", 640, 480),
               std::invalid_argument);
  EXPECT_THROW(PinholeFromPyTorch3DNdc(
                   Vector2d(-1, 1), Vector2d(0, 0), "ndc_isotropic", 640, 480),
               std::invalid_argument);
}

// A full PyTorch3D projection by hand: R = I, T = (0, 0, 5), world point
// (0.5, -0.25, 1): view = X R + T = (0.5, -0.25, 6); NDC x = f X/Z + p =
// 1.8 * 0.5 / 6 + 0.1 = 0.25, y = 1.8 * -0.25 / 6 - 0.05 = -0.125; screen
// (+X left, +Y up flipped): x = 640 - 360 * 0.25 = 550, y = 360 + 360 * 0.125
// = 405, i.e. pixel (549.5, 404.5) in the integer-centre convention. The
// converted camera must project the point there.
TEST(PinholeFromPyTorch3DNdc, ConvertedCameraReproducesAPyTorch3DProjection) {
  const PinholeCamera k = PinholeFromPyTorch3DNdc(
      Vector2d(1.8, 1.8), Vector2d(0.1, -0.05), "ndc_isotropic", 1280, 720);
  const Rigid3d cam_from_world =
      CamFromWorldFromPyTorch3D(Matrix3d::Identity(), Vector3d(0, 0, 5));
  const Vector3d x = cam_from_world * Vector3d(0.5, -0.25, 1.0);
  EXPECT_NEAR(k.fx * x.x() / x.z() + k.cx, 549.5, 1e-12);
  EXPECT_NEAR(k.fy * x.y() / x.z() + k.cy, 404.5, 1e-12);
}

// A record as the dataset ships it: R = I, T = (0, 0, 5), ndc_isotropic.
json Record(int frame, const std::string& camera) {
  const std::string name = "seq_source_" + camera;
  return {
      {"sequence_name", "seq"},
      {"frame_number", frame},
      {"camera_name", camera},
      {"image",
       {{"path", name + "/images/" + std::to_string(frame) + ".png"},
        {"size", json::array({720, 1280})}}},
      {"depth",
       {{"path", name + "/depths/" + std::to_string(frame) + ".png"},
        {"scale_adjustment", 0.5}}},
      {"viewpoint",
       {{"R",
         json::array({json::array({1, 0, 0}),
                      json::array({0, 1, 0}),
                      json::array({0, 0, 1})})},
        {"T", json::array({0, 0, 5})},
        {"focal_length", json::array({1.8, 1.8})},
        {"principal_point", json::array({0.1, -0.05})},
        {"intrinsics_format", "ndc_isotropic"}}},
      {"flow_forward", nullptr},
      {"flow_backward", nullptr},
  };
}

fs::path WriteIndex(const fs::path& dir, const std::string& text) {
  const fs::path index = dir / "frame_annotations_train.jgz";
  WriteFileBytes(index, GzipText(text));
  return index;
}

// Records come back by (sequence, camera), sorted by frame, paths resolved
// against the split folder, both flow path forms read, viewpoints converted.
TEST(DynamicReplicaAnnotations, ReadsRecordsByCameraSortedByFrame) {
  const fs::path dir = TestDir();
  json records =
      json::array({Record(1, "left"), Record(0, "left"), Record(0, "right")});
  records[1]["flow_forward"] = {{"path", "f/0.png"}};
  records[0]["flow_backward"] = "b/1.png";
  records[2].erase("depth");
  records[2].erase("viewpoint");
  const DynamicReplicaSequences views = ReadDynamicReplicaAnnotations(
      WriteIndex(dir, records.dump()), dir / "train");
  ASSERT_EQ(views.size(), 2u);
  const auto& left = views.at({"seq", "left"});
  ASSERT_EQ(left.size(), 2u);
  EXPECT_EQ(left[0].frame, 0);
  EXPECT_EQ(left[0].index, 1u);
  EXPECT_EQ(left[1].frame, 1);
  EXPECT_EQ(left[0].image, dir / "train" / "seq_source_left/images/0.png");
  EXPECT_EQ(left[0].size, cv::Size(1280, 720));
  EXPECT_EQ(left[0].depth_scale, 0.5);
  EXPECT_EQ(left[0].flow_forward, dir / "train" / "f/0.png");
  EXPECT_EQ(left[1].flow_backward, dir / "train" / "b/1.png");
  EXPECT_TRUE(left[1].flow_forward.empty());
  ASSERT_TRUE(left[0].has_viewpoint);
  EXPECT_DOUBLE_EQ(left[0].camera.fx, 648.0);
  EXPECT_DOUBLE_EQ(left[0].camera.cx, 603.5);
  // PyTorch3D's +X left, +Y up: the OpenCV camera looks down the same +Z.
  const Vector3d x = left[0].cam_from_world * Vector3d(0, 0, 1);
  EXPECT_NEAR(x.z(), 6.0, 1e-12);
  const auto& right = views.at({"seq", "right"});
  ASSERT_EQ(right.size(), 1u);
  EXPECT_FALSE(right[0].has_viewpoint);
  EXPECT_TRUE(right[0].depth.empty());
}

// Python's gzip module reads concatenated members as one stream.
TEST(DynamicReplicaAnnotations, ConcatenatedGzipMembersAreOneStream) {
  const fs::path dir = TestDir();
  const std::string text = json::array({Record(0, "left")}).dump();
  Bytes bytes = GzipText(text.substr(0, 10));
  const Bytes tail = GzipText(text.substr(10));
  bytes.insert(bytes.end(), tail.begin(), tail.end());
  const fs::path index = dir / "frame_annotations_train.jgz";
  WriteFileBytes(index, bytes);
  EXPECT_EQ(ReadDynamicReplicaAnnotations(index, dir).size(), 1u);
}

TEST(DynamicReplicaAnnotations, BadIndexGivesFileErrorsNamingIt) {
  const fs::path dir = TestDir();
  const std::string name = "frame_annotations_train.jgz";
  auto expect = [&](const std::string& text, const std::string& reason) {
    const fs::path index = WriteIndex(dir, text);
    ExpectFileError(
        [&] { ReadDynamicReplicaAnnotations(index, dir); }, name, reason);
  };
  expect("{not json", "is not valid JSON");
  expect("{}", "must hold a JSON list of frame annotations");
  json records = json::array({Record(0, "left")});
  records[0]["image"]["path"] = "../../etc/passwd";
  expect(records.dump(),
         "record 0 (sequence seq frame 0 left): image.path "
         "'../../etc/passwd' leaves the split");
  records = json::array({Record(0, "left")});
  records[0]["image"]["size"] = json::array({0, 1280});
  expect(records.dump(), "is not a plausible [H, W]");
  records[0] = Record(0, "top");
  expect(records.dump(), "camera_name 'top' is not left or right");
  records[0] = Record(0, "left");
  records[0]["viewpoint"].erase("T");
  expect(records.dump(), "missing field viewpoint.T");
  records = json::array({Record(2, "left"), Record(2, "left")});
  expect(records.dump(), "records 0 and 1 are both sequence seq frame 2 left");
  // A truncated stream.
  const fs::path index =
      WriteIndex(dir, json::array({Record(0, "left")}).dump());
  fs::resize_file(index, fs::file_size(index) / 2);
  ExpectFileError([&] { ReadDynamicReplicaAnnotations(index, dir); },
                  name,
                  "gzip stream is truncated");
  ExpectFileError(
      [&] { ReadDynamicReplicaAnnotations(dir / "absent.jgz", dir); },
      "absent.jgz",
      "");
}

}  // namespace
}  // namespace panconvert
