// Exactness of depth + pose -> flow (core/depth_flow.h DepthPoseToFlow) and of
// ray distance -> planar depth (DistanceToPlanarDepth) against the independent
// ray caster, for pinhole and Hypersim tilt-shift cameras (also mixed, and
// Hypersim's real ai_037_002 camera), plus the ray caster's Hypersim
// projection against the shipped M_proj and the rejection of malformed input.
// The bars are those of geometry_exactness_util.h.

#include "core/camera.h"
#include "core/depth_flow.h"
#include "core/disparity.h"
#include "core/pose.h"
#include "synth/ray_caster.h"
#include "tests/geometry_exactness_util.h"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

namespace panconvert {
namespace {

using testing::Cam1FromCam0;
using testing::kEye0;
using testing::kFloatEps;
using testing::kFlowTolerancePx;
using testing::kTarget;
using testing::PoseCase;
using testing::PoseCases;
using testing::TestPinhole;
using testing::TiltShiftCamera;

constexpr double kMinStatusAgreement = 0.995;

uint8_t StatusByte(CorrespondenceStatus status) {
  return static_cast<uint8_t>(status);
}

// True if the 4x4 block of img1 pixels around p1 straddles a depth
// discontinuity: different primitives, background, or a depth range above 3 %
// (sphere silhouettes, box edges seen edge-on).
bool NearDiscontinuity(const RenderResult& render1, const cv::Vec2d& p1) {
  const int x0 = static_cast<int>(std::floor(p1[0])) - 1;
  const int y0 = static_cast<int>(std::floor(p1[1])) - 1;
  int id = std::numeric_limits<int>::min();
  double z_min = std::numeric_limits<double>::infinity();
  double z_max = 0.0;
  for (int y = std::max(0, y0); y <= std::min(render1.depth.rows - 1, y0 + 3);
       ++y) {
    for (int x = std::max(0, x0); x <= std::min(render1.depth.cols - 1, x0 + 3);
         ++x) {
      const int here = render1.primitive.at<int32_t>(y, x);
      if (here < 0) return true;
      if (id != std::numeric_limits<int>::min() && here != id) return true;
      id = here;
      z_min = std::min(z_min, render1.depth64.at<double>(y, x));
      z_max = std::max(z_max, render1.depth64.at<double>(y, x));
    }
  }
  return z_max > 1.03 * z_min;
}

struct FlowStats {
  int pixels = 0;
  int truth_valid = 0;
  int core_valid = 0;
  int both_valid = 0;
  double max_error_stored = 0.0;  // vs ray-cast flow from the stored depth
  double max_error_exact = 0.0;   // vs exact geometry
  double max_float32_effect = 0.0;
  // Pixels where |stored truth - exact| exceeds its propagated bound.
  int float32_bound_violations = 0;
  int status_agree = 0;
  int disagree_unexplained = 0;
  std::string first_unexplained;

  double Agreement() const {
    return static_cast<double>(status_agree) / pixels;
  }
  std::string Describe() const {
    std::ostringstream out;
    out << both_valid << "/" << pixels << " px valid in both (truth "
        << truth_valid << ", core " << core_valid
        << "), max |err| vs stored-value truth " << max_error_stored
        << " px, vs exact geometry " << max_error_exact
        << " px, float32 depth effect " << max_float32_effect
        << " px, status agreement " << 100.0 * Agreement() << " %, unexplained "
        << disagree_unexplained;
    return out.str();
  }
};

// Ray-cast ground truth of one posed pair, shared by both depth kinds.
struct PairTruth {
  RayCastCamera rc0;
  RayCastCamera rc1;
  RenderResult render0;
  RenderResult render1;
  CorrespondenceResult truth;
};

PairTruth MakePairTruth(const Scene& scene,
                        const Camera& camera0,
                        const Rigid3d& cam0_from_world,
                        const Camera& camera1,
                        const Rigid3d& cam1_from_world) {
  const RayCastCamera rc0(camera0, cam0_from_world);
  const RayCastCamera rc1(camera1, cam1_from_world);
  const RenderOptions geometry_only{.image = false};
  return {rc0,
          rc1,
          Render(scene, rc0, geometry_only),
          Render(scene, rc1, geometry_only),
          Correspondence(scene, rc0, rc1)};
}

// Compares core's DepthPoseToFlow against the ray caster for one pair.
FlowStats CompareDepthPoseToFlow(const PairTruth& pair, DepthKind kind) {
  const bool planar = kind == DepthKind::kPlanarZ;
  const cv::Mat& depth0 = planar ? pair.render0.depth : pair.render0.distance;
  const cv::Mat& depth1 = planar ? pair.render1.depth : pair.render1.distance;
  const cv::Mat& depth0_exact =
      planar ? pair.render0.depth64 : pair.render0.distance64;

  const DepthToFlowResult core = DepthPoseToFlow(
      pair.rc0.camera(),
      depth0,
      pair.rc1.camera(),
      Cam1FromCam0(pair.rc1.cam_from_world(), pair.rc0.cam_from_world()),
      kind,
      depth1);
  const CorrespondenceResult& truth = pair.truth;
  // Truth from the values actually stored (float32 depth).
  const DepthProjectionResult stored =
      ProjectDepthMap(pair.rc0, depth0, kind, pair.rc1);
  // Propagated float32 bound: rounding moves a depth by at most 2^-24 of its
  // value, so the stored-value truth may differ from the exact geometry by
  // at most the flow change under a 2^-24 relative depth change (linear
  // at this scale; 1.5x and 1e-9 px of slack for the double arithmetic).
  const cv::Mat depth0_nudged = depth0_exact * (1.0 + 0x1.0p-24);
  const DepthProjectionResult nudged =
      ProjectDepthMap(pair.rc0, depth0_nudged, kind, pair.rc1);

  FlowStats stats;
  stats.pixels = depth0.rows * depth0.cols;
  for (int y = 0; y < depth0.rows; ++y) {
    for (int x = 0; x < depth0.cols; ++x) {
      const uint8_t truth_status = truth.status.at<uint8_t>(y, x);
      const uint8_t core_status = core.status.at<uint8_t>(y, x);
      const bool truth_ok =
          truth_status == StatusByte(CorrespondenceStatus::kValid);
      const bool core_ok = core.flow.valid.at<uint8_t>(y, x) == kValid;
      EXPECT_EQ(core_ok,
                core_status == StatusByte(CorrespondenceStatus::kValid))
          << "valid mask and status disagree at (" << x << ", " << y << ")";
      const cv::Vec2f f = core.flow.flow.at<cv::Vec2f>(y, x);
      if (!core_ok) {
        EXPECT_EQ(f, cv::Vec2f(0.0f, 0.0f))
            << "invalid pixel holds a non-zero flow";
      }
      stats.truth_valid += truth_ok;
      stats.core_valid += core_ok;
      if (truth_status == core_status) {
        ++stats.status_agree;
      } else {
        const cv::Vec2d f_exact = truth.flow.at<cv::Vec2d>(y, x);
        const cv::Vec2d p1(x + f_exact[0], y + f_exact[1]);
        const bool projectable =
            truth_status != StatusByte(CorrespondenceStatus::kNoDepth) &&
            truth_status != StatusByte(CorrespondenceStatus::kBehindTarget);
        if (!projectable || !NearDiscontinuity(pair.render1, p1)) {
          if (stats.disagree_unexplained++ == 0) {
            std::ostringstream out;
            out << "(" << x << ", " << y << ") truth " << int{truth_status}
                << " core " << int{core_status} << " p1 (" << p1[0] << ", "
                << p1[1] << ")";
            stats.first_unexplained = out.str();
          }
        }
      }
      if (!(truth_ok && core_ok)) continue;
      ++stats.both_valid;
      const cv::Vec2d s = stored.flow.at<cv::Vec2d>(y, x);
      const cv::Vec2d e = truth.flow.at<cv::Vec2d>(y, x);
      const cv::Vec2d n = nudged.flow.at<cv::Vec2d>(y, x);
      stats.max_error_stored = std::max(stats.max_error_stored,
                                        std::hypot(f[0] - s[0], f[1] - s[1]));
      stats.max_error_exact =
          std::max(stats.max_error_exact, std::hypot(f[0] - e[0], f[1] - e[1]));
      const double effect = std::hypot(s[0] - e[0], s[1] - e[1]);
      stats.max_float32_effect = std::max(stats.max_float32_effect, effect);
      const double bound = 1.5 * std::hypot(n[0] - e[0], n[1] - e[1]) + 1e-9;
      stats.float32_bound_violations += effect > bound;
    }
  }
  return stats;
}

void ExpectFlowStats(const FlowStats& stats, int min_valid_percent) {
  std::printf("[ measured ] %s\n", stats.Describe().c_str());
  EXPECT_GE(stats.both_valid, stats.pixels * min_valid_percent / 100)
      << "too few pixels compared: " << stats.Describe();
  // The bar of DESIGN.md §7 against the values actually stored.
  EXPECT_LE(stats.max_error_stored, kFlowTolerancePx) << stats.Describe();
  // Against the exact geometry: within the propagated float32 bound, which
  // is itself far below the 1e-4 px bar here.
  EXPECT_EQ(stats.float32_bound_violations, 0) << stats.Describe();
  EXPECT_LE(stats.max_error_exact, kFlowTolerancePx) << stats.Describe();
  EXPECT_GE(stats.Agreement(), kMinStatusAgreement) << stats.Describe();
  EXPECT_EQ(stats.disagree_unexplained, 0)
      << "status disagreements away from depth discontinuities, first at "
      << stats.first_unexplained << "; " << stats.Describe();
}

// Camera 0 at LookAt(kEye0, kTarget), camera 1 at each PoseCases() pose; both
// depth kinds from the same renders.
void RunPoseCases(const Camera& camera0, const Camera& camera1) {
  const Scene scene = MakeDemoScene();
  const Rigid3d cam0_from_world = LookAt(kEye0, kTarget);
  for (const PoseCase& pose : PoseCases()) {
    SCOPED_TRACE(pose.name);
    const PairTruth pair = MakePairTruth(
        scene, camera0, cam0_from_world, camera1, pose.cam1_from_world);
    for (const DepthKind kind :
         {DepthKind::kPlanarZ, DepthKind::kRayDistance}) {
      const char* kind_name =
          kind == DepthKind::kPlanarZ ? "planar z" : "ray distance";
      SCOPED_TRACE(kind_name);
      std::printf("[ measured ] %s, %s: ", pose.name, kind_name);
      ExpectFlowStats(CompareDepthPoseToFlow(pair, kind),
                      pose.min_valid_percent);
    }
  }
}

// The status comparisons run at 640x480: core's occlusion test (nearest of the
// 4 target pixels within 1 %) and the ray caster's ray test differ in a band
// about one img1 pixel wide along occlusion boundaries and on grazing faces
// (sphere limbs). In this scene that band is ~0.25-0.5 % of the pixels at
// 640x480 but ~0.5-1 % at 320x240 and ~1-1.6 % at 160x120: the 99.5 % bar
// presumes realistic resolutions (Hypersim renders 1024x768).
constexpr int kPosedWidth = 640;
constexpr int kPosedHeight = 480;

TEST(DepthPoseToFlow, PinholeMatchesRayCasterBothDepthKinds) {
  const PinholeCamera camera = TestPinhole(kPosedWidth, kPosedHeight);
  RunPoseCases(camera, camera);
}

TEST(DepthPoseToFlow, HypersimTiltShiftMatchesRayCasterBothDepthKinds) {
  const HypersimCamera camera = TiltShiftCamera(kPosedWidth, kPosedHeight);
  RunPoseCases(camera, camera);
}

// Different models and sizes on the two sides: p1 lives in img1's grid.
TEST(DepthPoseToFlow, MixedCamerasAndSizesMatchRayCaster) {
  RunPoseCases(TestPinhole(kPosedWidth, kPosedHeight),
               TiltShiftCamera(720, 540));
  RunPoseCases(TiltShiftCamera(kPosedWidth, kPosedHeight),
               TestPinhole(576, 432));
}

// Splits one CSV line, honouring double quotes ("AColor(0, 0, 0, 0)").
std::vector<std::string> SplitCsvLine(const std::string& line) {
  std::vector<std::string> fields(1);
  bool quoted = false;
  for (const char c : line) {
    if (c == '"') {
      quoted = !quoted;
    } else if (c == ',' && !quoted) {
      fields.emplace_back();
    } else if (c != '\r') {
      fields.back() += c;
    }
  }
  return fields;
}

// A rows x cols matrix named `prefix`<r><c> (M_cam_from_uv_00, M_proj_00, ...)
// of one scene of Hypersim's metadata_camera_parameters.csv.
std::optional<Eigen::MatrixXd> ReadHypersimMatrix(const std::string& path,
                                                  const std::string& scene,
                                                  const std::string& prefix,
                                                  int rows,
                                                  int cols) {
  std::ifstream in(path);
  std::string line;
  if (!in || !std::getline(in, line)) return std::nullopt;
  const std::vector<std::string> header = SplitCsvLine(line);
  std::map<std::string, size_t> column;
  for (size_t i = 0; i < header.size(); ++i) column[header[i]] = i;
  if (!column.count("scene_name")) return std::nullopt;
  while (std::getline(in, line)) {
    const std::vector<std::string> fields = SplitCsvLine(line);
    if (fields.size() != header.size() ||
        fields[column["scene_name"]] != scene) {
      continue;
    }
    Eigen::MatrixXd m(rows, cols);
    for (int r = 0; r < rows; ++r) {
      for (int c = 0; c < cols; ++c) {
        const std::string name = prefix + std::to_string(r) + std::to_string(c);
        if (!column.count(name)) return std::nullopt;
        m(r, c) = std::stod(fields[column[name]]);
      }
    }
    return m;
  }
  return std::nullopt;
}

// Path of the shipped Hypersim camera table, or "" when the real-data folder
// is not reachable.
std::string HypersimCameraCsv() {
  const char* source = std::getenv("PANCONVERT_SOURCE_DIR");
  if (source == nullptr) return "";
  const std::string path =
      std::string(source) +
      "/../shared/realdata/hypersim/metadata_camera_parameters.csv";
  return std::ifstream(path).good() ? path : "";
}

// The real tilt-shift camera of ai_037_002 (third row (0, 0.0041, -1.0039)),
// at a reduced resolution (M works in normalised uv, so the field of view is
// unchanged).
TEST(DepthPoseToFlow, HypersimSceneAi037002CameraMatchesRayCaster) {
  const std::string path = HypersimCameraCsv();
  if (path.empty()) {
    GTEST_SKIP() << "real data absent: needs PANCONVERT_SOURCE_DIR (set by "
                    "ctest) and ../shared/realdata/hypersim beside the source";
  }
  const std::optional<Eigen::MatrixXd> m =
      ReadHypersimMatrix(path, "ai_037_002", "M_cam_from_uv_", 3, 3);
  if (!m) GTEST_SKIP() << "no ai_037_002 row in " << path;
  EXPECT_NEAR((*m)(2, 1), 0.004054126980668954, 1e-15) << "unexpected CSV row";
  EXPECT_NE((*m)(2, 1), 0.0) << "ai_037_002 should be a tilt-shift scene";
  HypersimCamera camera;
  camera.width = kPosedWidth;
  camera.height = kPosedHeight;
  camera.cam_from_uv = *m;
  RunPoseCases(camera, camera);
}

// The ray caster's Hypersim rays and projection against Hypersim's own
// projection matrix M_proj (OpenGL clip coordinates of Hypersim camera-frame
// points): u = clip.x / clip.w, v = clip.y / clip.w at the full 1024x768.
TEST(RayCaster, HypersimProjectionMatchesShippedMProj) {
  const std::string path = HypersimCameraCsv();
  if (path.empty()) {
    GTEST_SKIP() << "real data absent: needs PANCONVERT_SOURCE_DIR (set by "
                    "ctest) and ../shared/realdata/hypersim beside the source";
  }
  const std::optional<Eigen::MatrixXd> m =
      ReadHypersimMatrix(path, "ai_037_002", "M_cam_from_uv_", 3, 3);
  const std::optional<Eigen::MatrixXd> proj =
      ReadHypersimMatrix(path, "ai_037_002", "M_proj_", 4, 4);
  if (!m || !proj) GTEST_SKIP() << "no ai_037_002 matrices in " << path;
  HypersimCamera camera;  // 1024x768
  camera.cam_from_uv = *m;
  const RayCastCamera rc(camera, LookAt(kEye0, kTarget));
  double max_ray_err = 0.0;
  double max_projection_err = 0.0;
  int compared = 0;
  for (int y = 0; y < camera.height; y += 37) {
    for (int x = 0; x < camera.width; x += 41) {
      const Vector3d point = rc.centre() + 3.7 * rc.Ray(x, y).world;
      // World -> OpenCV camera -> Hypersim camera axes.
      const Vector3d cam = rc.cam_from_world().rotation * (point - rc.centre());
      const Vector4d clip = *proj * Vector4d(cam.x(), -cam.y(), -cam.z(), 1.0);
      const double u = clip.x() / clip.w();
      const double v = clip.y() / clip.w();
      const Vector2d from_proj(((u + 1.0) * camera.width - 1.0) / 2.0,
                               ((1.0 - v) * camera.height - 1.0) / 2.0);
      max_ray_err = std::max(max_ray_err, (from_proj - Vector2d(x, y)).norm());
      const PointProjection p = rc.ProjectPoint(point);
      ASSERT_TRUE(p.in_front);
      max_projection_err =
          std::max(max_projection_err, (p.pixel - from_proj).norm());
      ++compared;
    }
  }
  std::printf(
      "[ measured ] M_proj vs ray caster (ai_037_002, 1024x768): rays %g px, "
      "projection %g px over %d points\n",
      max_ray_err,
      max_projection_err,
      compared);
  EXPECT_GT(compared, 400);
  EXPECT_LT(max_ray_err, 1e-9);
  EXPECT_LT(max_projection_err, 1e-9);
}

TEST(DistanceToPlanarDepth, MatchesRayCastPlanarDepth) {
  const Scene scene = MakeDemoScene();
  const Rigid3d pose = LookAt(kEye0, kTarget);
  for (const Camera& camera :
       {Camera(TestPinhole()), Camera(TiltShiftCamera())}) {
    const RenderResult render = Render(scene, RayCastCamera(camera, pose));
    const cv::Mat z = DistanceToPlanarDepth(camera, render.distance);
    ASSERT_EQ(z.type(), CV_32FC1);
    ASSERT_EQ(z.size(), render.distance.size());
    double max_rel = 0.0;
    int compared = 0;
    for (int y = 0; y < z.rows; ++y) {
      for (int x = 0; x < z.cols; ++x) {
        const double exact = render.depth64.at<double>(y, x);
        if (!std::isfinite(exact)) continue;
        ++compared;
        max_rel =
            std::max(max_rel, std::abs(z.at<float>(y, x) - exact) / exact);
      }
    }
    std::printf(
        "[ measured ] DistanceToPlanarDepth model %zu: max relative error %g\n",
        camera.index(),
        max_rel);
    EXPECT_EQ(compared, z.rows * z.cols);
    // Float32 distance in (relative 2^-24) and float32 z out: a few ulps.
    EXPECT_LE(max_rel, 3.0 * kFloatEps);
  }
  // No hit (+inf) stays non-finite: never a finite made-up depth.
  cv::Mat distance(120, 160, CV_32FC1, cv::Scalar(2.0f));
  distance.at<float>(3, 4) = std::numeric_limits<float>::infinity();
  distance.at<float>(5, 6) = std::numeric_limits<float>::quiet_NaN();
  const cv::Mat z = DistanceToPlanarDepth(TestPinhole(), distance);
  EXPECT_FALSE(std::isfinite(z.at<float>(3, 4)));
  EXPECT_FALSE(std::isfinite(z.at<float>(5, 6)));
}

// Bad input: exceptions for malformed arguments, invalid pixels for bad values.
TEST(DepthPoseToFlow, RejectsMalformedInput) {
  const PinholeCamera camera = TestPinhole(32, 24);
  const cv::Mat depth(24, 32, CV_32FC1, cv::Scalar(3.0f));
  const Rigid3d pose{Matrix3d::Identity(), Vector3d(0.1, 0.0, 0.0)};
  EXPECT_THROW(
      DepthPoseToFlow(camera, cv::Mat(), camera, pose, DepthKind::kPlanarZ),
      std::invalid_argument)
      << "empty depth0";
  EXPECT_THROW(DepthPoseToFlow(camera,
                               cv::Mat(24, 31, CV_32FC1, cv::Scalar(3.0f)),
                               camera,
                               pose,
                               DepthKind::kPlanarZ),
               std::invalid_argument)
      << "depth0 size differs from camera 0";
  EXPECT_THROW(DepthPoseToFlow(camera,
                               depth,
                               camera,
                               pose,
                               DepthKind::kPlanarZ,
                               cv::Mat(23, 32, CV_32FC1, cv::Scalar(3.0f))),
               std::invalid_argument)
      << "depth1 size differs from camera 1";
  EXPECT_THROW(DepthPoseToFlow(camera,
                               cv::Mat(24, 32, CV_32FC2, cv::Scalar(3.0f)),
                               camera,
                               pose,
                               DepthKind::kPlanarZ),
               std::invalid_argument)
      << "two-channel depth";
  PinholeCamera zero_focal = camera;
  zero_focal.fy = 0.0;
  EXPECT_THROW(
      DepthPoseToFlow(zero_focal, depth, camera, pose, DepthKind::kPlanarZ),
      std::invalid_argument)
      << "singular camera 0";
  EXPECT_THROW(
      DepthPoseToFlow(camera, depth, zero_focal, pose, DepthKind::kPlanarZ),
      std::invalid_argument)
      << "singular camera 1";
  HypersimCamera singular = TiltShiftCamera(32, 24);
  singular.cam_from_uv.row(2) = singular.cam_from_uv.row(0);
  EXPECT_THROW(
      DepthPoseToFlow(singular, depth, singular, pose, DepthKind::kRayDistance),
      std::invalid_argument)
      << "singular M_cam_from_uv";
  PinholeCamera nan_camera = camera;
  nan_camera.cx = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(
      DepthPoseToFlow(nan_camera, depth, camera, pose, DepthKind::kPlanarZ),
      std::invalid_argument)
      << "non-finite intrinsics";

  EXPECT_THROW(DistanceToPlanarDepth(camera, cv::Mat()), std::invalid_argument);
  EXPECT_THROW(DistanceToPlanarDepth(camera, cv::Mat(10, 10, CV_32FC1)),
               std::invalid_argument);
  EXPECT_THROW(DistanceToPlanarDepth(zero_focal, depth), std::invalid_argument);

  const cv::Mat flow(24, 32, CV_32FC2, cv::Scalar(1.0f, 0.0f));
  EXPECT_THROW(FlowPoseToDepth(cv::Mat(), cv::Mat(), camera, camera, pose),
               std::invalid_argument)
      << "empty flow";
  EXPECT_THROW(
      FlowPoseToDepth(cv::Mat(20, 32, CV_32FC2, cv::Scalar(1.0f, 0.0f)),
                      cv::Mat(),
                      camera,
                      camera,
                      pose),
      std::invalid_argument)
      << "flow size differs from camera 0";
  EXPECT_THROW(FlowPoseToDepth(flow,
                               cv::Mat(24, 31, CV_8UC1, cv::Scalar(255)),
                               camera,
                               camera,
                               pose),
               std::invalid_argument)
      << "mask size differs from the flow";
  EXPECT_THROW(FlowPoseToDepth(flow, cv::Mat(), zero_focal, camera, pose),
               std::invalid_argument)
      << "singular camera";

  EXPECT_THROW(DisparityToFlow(cv::Mat(), StereoReference::kLeft),
               std::invalid_argument);
  EXPECT_THROW(DisparityToFlow(cv::Mat(4, 4, CV_32FC2), StereoReference::kLeft),
               std::invalid_argument);
}

TEST(DepthPoseToFlow, NonFiniteAndNonPositiveDepthAreInvalidNotUndefined) {
  const Scene scene = MakeDemoScene();
  const Camera camera = TestPinhole();
  const Rigid3d cam0 = LookAt(kEye0, kTarget);
  const Rigid3d cam1 = PoseCases()[0].cam1_from_world;
  const RenderResult render0 = Render(scene, RayCastCamera(camera, cam0));
  const RenderResult render1 = Render(scene, RayCastCamera(camera, cam1));
  const Rigid3d pose = Cam1FromCam0(cam1, cam0);
  const DepthToFlowResult clean = DepthPoseToFlow(
      camera, render0.depth, camera, pose, DepthKind::kPlanarZ, render1.depth);

  cv::Mat bad0 = render0.depth.clone();
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  const std::vector<std::pair<cv::Point, float>> poison = {{{60, 40}, nan},
                                                           {{61, 40}, inf},
                                                           {{62, 40}, -inf},
                                                           {{63, 40}, 0.0f},
                                                           {{64, 40}, -2.0f},
                                                           {{0, 0}, nan},
                                                           {{159, 119}, nan}};
  cv::Mat poisoned(bad0.size(), CV_8UC1, cv::Scalar(0));
  for (const auto& [p, value] : poison) {
    bad0.at<float>(p) = value;
    poisoned.at<uint8_t>(p) = 1;
  }
  // A NaN hole in the target map only removes candidates of the occlusion test.
  cv::Mat bad1 = render1.depth.clone();
  bad1(cv::Rect(100, 30, 6, 6)).setTo(nan);
  const DepthToFlowResult r =
      DepthPoseToFlow(camera, bad0, camera, pose, DepthKind::kPlanarZ, bad1);
  for (const auto& [p, value] : poison) {
    EXPECT_EQ(r.status.at<uint8_t>(p),
              StatusByte(CorrespondenceStatus::kNoDepth))
        << "depth " << value << " at (" << p.x << ", " << p.y << ")";
    EXPECT_EQ(r.flow.valid.at<uint8_t>(p), kInvalid);
    EXPECT_EQ(r.flow.flow.at<cv::Vec2f>(p), cv::Vec2f(0.0f, 0.0f));
  }
  int changed = 0;
  int hole_targets = 0;
  for (int y = 0; y < bad0.rows; ++y) {
    for (int x = 0; x < bad0.cols; ++x) {
      const cv::Vec2f f = r.flow.flow.at<cv::Vec2f>(y, x);
      ASSERT_TRUE(std::isfinite(f[0]) && std::isfinite(f[1])) << "NaN flow";
      if (poisoned.at<uint8_t>(y, x) != 0) continue;
      if (r.status.at<uint8_t>(y, x) == clean.status.at<uint8_t>(y, x)) {
        if (r.flow.valid.at<uint8_t>(y, x) == kValid) {
          ASSERT_EQ(r.flow.flow.at<cv::Vec2f>(y, x),
                    clean.flow.flow.at<cv::Vec2f>(y, x));
        }
        continue;
      }
      ++changed;
      // Only pixels whose target lies in the hole may change, to kOccluded.
      EXPECT_EQ(r.status.at<uint8_t>(y, x),
                StatusByte(CorrespondenceStatus::kOccluded));
      const cv::Vec2f c = clean.flow.flow.at<cv::Vec2f>(y, x);
      const double x1 = x + c[0];
      const double y1 = y + c[1];
      const bool in_hole = x1 > 99.0 && x1 < 106.0 && y1 > 29.0 && y1 < 36.0;
      hole_targets += in_hole;
      EXPECT_TRUE(in_hole) << "(" << x << ", " << y << ") -> (" << x1 << ", "
                           << y1 << ")";
    }
  }
  EXPECT_GT(changed, 0) << "the hole in depth1 should occlude some targets";
  EXPECT_EQ(changed, hole_targets);
}

}  // namespace
}  // namespace panconvert
