#include "synth/synthetic_check.h"

#include "core/check.h"
#include "core/depth_flow.h"
#include "core/disparity.h"
#include "synth/ray_caster.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <sstream>
#include <utility>

namespace panconvert {
namespace {

// Validity agreement and max flow error on pixels valid in both.
void CompareFlow(const FlowField& converted,
                 const cv::Mat& valid_truth,
                 const cv::Mat& flow_stored_truth,
                 const cv::Mat& flow_exact_truth,
                 SyntheticCheckCase* c) {
  c->pixels = converted.flow.rows * converted.flow.cols;
  int agree = 0;
  for (int y = 0; y < converted.flow.rows; ++y) {
    for (int x = 0; x < converted.flow.cols; ++x) {
      const bool a = converted.valid.at<uint8_t>(y, x) != 0;
      const bool b = valid_truth.at<uint8_t>(y, x) != 0;
      agree += a == b;
      if (!a || !b) continue;
      ++c->valid_both;
      const cv::Vec2f f = converted.flow.at<cv::Vec2f>(y, x);
      const cv::Vec2d s = flow_stored_truth.at<cv::Vec2d>(y, x);
      const cv::Vec2d e = flow_exact_truth.at<cv::Vec2d>(y, x);
      c->max_error =
          std::max(c->max_error, std::hypot(f[0] - s[0], f[1] - s[1]));
      c->max_error_exact =
          std::max(c->max_error_exact, std::hypot(f[0] - e[0], f[1] - e[1]));
    }
  }
  c->status_agreement = static_cast<double>(agree) / c->pixels;
}

struct PosedCase {
  std::string name;
  Camera camera;
  Rigid3d cam0_from_world;
  Rigid3d cam1_from_world;
  DepthKind kind;
};

HypersimCamera TiltShiftCamera(int width, int height) {
  // A lens-shifted projective camera in the style of Hypersim's tilt-shift
  // scenes: the third row of M_cam_from_uv is not (0, 0, -1).
  HypersimCamera camera;
  camera.width = width;
  camera.height = height;
  const double tan_x = std::tan(M_PI / 6.0);
  camera.cam_from_uv << tan_x, 0.0, 0.02, 0.0, tan_x * height / width, -0.12,
      0.03, -0.06, -1.0;
  return camera;
}

SyntheticCheckCase MakeCase(std::string name,
                            std::string conversion,
                            std::string unit) {
  SyntheticCheckCase c;
  c.name = std::move(name);
  c.conversion = std::move(conversion);
  c.unit = std::move(unit);
  return c;
}

// A flow case passes when the error is within the bar, the validity masks
// agree and enough pixels were compared for that to mean something.
bool FlowCasePassed(const SyntheticCheckCase& c,
                    const SyntheticCheckOptions& options) {
  return c.max_error <= options.max_flow_error_px &&
         c.status_agreement >= options.min_status_agreement &&
         c.valid_both > c.pixels / 4;
}

// Principal point off centre so that a cx/cy mix-up shows.
PinholeCamera CheckPinhole(const SyntheticCheckOptions& options) {
  const int w = options.width;
  const int h = options.height;
  const double f = 0.9 * w;
  return PinholeCamera{w, h, f, f, 0.5 * (w - 1) + 3.25, 0.5 * (h - 1) - 2.5};
}

Rigid3d ReferenceCamFromWorld() {
  return LookAt(Vector3d(0.0, -3.0, -1.5), Vector3d(0.0, 0.0, 2.0));
}

// Both depth kinds, a forward and a sideways motion, and a camera whose
// projection is not a plain pinhole.
std::vector<PosedCase> PosedCases(const SyntheticCheckOptions& options,
                                  const PinholeCamera& pinhole,
                                  const Rigid3d& cam0) {
  const Rigid3d forward =
      LookAt(Vector3d(0.25, -2.8, -0.9), Vector3d(0.1, -0.1, 2.0));
  const Rigid3d sideways =
      LookAt(Vector3d(-0.6, -3.1, -1.4), Vector3d(0.2, 0.1, 2.0));
  return {
      {"posed/pinhole/planar", pinhole, cam0, forward, DepthKind::kPlanarZ},
      {"posed/pinhole/distance",
       pinhole,
       cam0,
       sideways,
       DepthKind::kRayDistance},
      {"posed/hypersim_tiltshift/distance",
       TiltShiftCamera(options.width, options.height),
       cam0,
       forward,
       DepthKind::kRayDistance},
  };
}

// Flow -> depth with the exact flow, compared with the rendered depth.
SyntheticCheckCase FlowToDepthCase(const PosedCase& p,
                                   const CorrespondenceResult& truth,
                                   const RenderResult& r0,
                                   const Rigid3d& cam1_from_cam0,
                                   const SyntheticCheckOptions& options) {
  FlowToDepthOptions lenient;
  lenient.min_parallax_factor = 0.0;
  const FlowToDepthResult depth = FlowPoseToDepth(truth.MaskedFlow(),
                                                  truth.valid,
                                                  p.camera,
                                                  p.camera,
                                                  cam1_from_cam0,
                                                  lenient);
  SyntheticCheckCase dc =
      MakeCase(p.name + "/flow_to_depth", "FlowPoseToDepth", "relative depth");
  const int w = options.width;
  const int h = options.height;
  dc.pixels = w * h;
  int agree = 0;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const bool a = depth.valid.at<uint8_t>(y, x) != 0;
      const bool b = truth.valid.at<uint8_t>(y, x) != 0;
      agree += a == b;
      if (!a || !b) continue;
      ++dc.valid_both;
      const double exact = r0.depth64.at<double>(y, x);
      const double rel = std::abs(depth.depth.at<float>(y, x) - exact) / exact;
      dc.max_error = std::max(dc.max_error, rel);
      dc.max_error_exact = dc.max_error;
    }
  }
  dc.status_agreement = static_cast<double>(agree) / dc.pixels;
  dc.passed = dc.max_error <= options.max_relative_depth_error &&
              dc.valid_both > dc.pixels / 4;
  return dc;
}

// Depth + pose -> flow against the ray-cast correspondence; the planar case
// also runs the inverse conversion. The first pair rendered is kept for the
// pictures.
void RunPosedCase(const Scene& scene,
                  const PosedCase& p,
                  const SyntheticCheckOptions& options,
                  SyntheticCheckSummary* summary) {
  DepthToFlowOptions depth_options;
  depth_options.occlusion_threshold = options.occlusion_threshold;
  const RayCastCamera rc0(p.camera, p.cam0_from_world);
  const RayCastCamera rc1(p.camera, p.cam1_from_world);
  const RenderResult r0 = Render(scene, rc0);
  const RenderResult r1 = Render(scene, rc1);
  const cv::Mat& d0 = p.kind == DepthKind::kPlanarZ ? r0.depth : r0.distance;
  const cv::Mat& d1 = p.kind == DepthKind::kPlanarZ ? r1.depth : r1.distance;
  const Rigid3d cam1_from_cam0 =
      RelativePose(p.cam1_from_world, p.cam0_from_world);
  const DepthToFlowResult converted = DepthPoseToFlow(
      p.camera, d0, p.camera, cam1_from_cam0, p.kind, d1, depth_options);
  const CorrespondenceResult truth = Correspondence(scene, rc0, rc1);
  const DepthProjectionResult stored = ProjectDepthMap(rc0, d0, p.kind, rc1);

  SyntheticCheckCase c = MakeCase(p.name, "DepthPoseToFlow", "px");
  CompareFlow(converted.flow, truth.valid, stored.flow, truth.flow, &c);
  c.passed = FlowCasePassed(c, options);
  summary->cases.push_back(c);
  if (summary->image0.empty()) {
    summary->image0 = r0.image;
    summary->image1 = r1.image;
    summary->flow = converted.flow;
  }
  if (p.kind == DepthKind::kPlanarZ) {
    summary->cases.push_back(
        FlowToDepthCase(p, truth, r0, cam1_from_cam0, options));
  }
}

// Rectified stereo disparity -> flow for one reference side.
SyntheticCheckCase StereoCase(const Scene& scene,
                              const StereoRig& rig,
                              StereoReference ref,
                              const SyntheticCheckOptions& options) {
  const int w = options.width;
  const int h = options.height;
  const StereoResult stereo = StereoDisparity(scene, rig, ref);
  cv::Mat disparity32;
  stereo.disparity.convertTo(disparity32, CV_32F);
  disparity32.setTo(0.0f, stereo.valid == 0);
  const FlowField converted = DisparityToFlow(disparity32, ref);
  // Ground truth from the stored float32 disparity: (-d, 0) / (+d, 0) in
  // double, so the bar checks the conversion, not the storage.
  cv::Mat stored(h, w, CV_64FC2);
  const double sign = ref == StereoReference::kLeft ? -1.0 : 1.0;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      stored.at<cv::Vec2d>(y, x) = {sign * disparity32.at<float>(y, x), 0.0};
    }
  }
  SyntheticCheckCase c =
      MakeCase(ref == StereoReference::kLeft ? "stereo/left" : "stereo/right",
               "DisparityToFlow",
               "px");
  CompareFlow(converted, stereo.valid, stored, stereo.correspondence.flow, &c);
  c.passed = FlowCasePassed(c, options);
  return c;
}

}  // namespace

bool SyntheticCheckSummary::AllPassed() const {
  return !cases.empty() &&
         std::all_of(cases.begin(),
                     cases.end(),
                     [](const SyntheticCheckCase& c) { return c.passed; });
}

std::string SyntheticCheckSummary::BriefReport() const {
  std::ostringstream out;
  for (const SyntheticCheckCase& c : cases) {
    out << (c.passed ? "PASS " : "FAIL ") << c.name << " (" << c.conversion
        << "): " << c.valid_both << "/" << c.pixels << " px valid, max error "
        << std::scientific << std::setprecision(2) << c.max_error << " "
        << c.unit << " (exact geometry: " << c.max_error_exact
        << "), validity agreement " << std::fixed << std::setprecision(3)
        << 100.0 * c.status_agreement << " %\n";
  }
  out << (AllPassed() ? "all synthetic checks passed" : "SOME CHECKS FAILED")
      << "\n";
  return out.str();
}

SyntheticCheckSummary RunSyntheticCheck(const SyntheticCheckOptions& options) {
  PANCONVERT_CHECK_MSG(options.width >= 16 && options.height >= 16,
                       "image size must be at least 16x16, got "
                           << options.width << "x" << options.height);
  const Scene scene = MakeDemoScene();
  const PinholeCamera pinhole = CheckPinhole(options);
  const Rigid3d cam0 = ReferenceCamFromWorld();

  SyntheticCheckSummary summary;
  for (const PosedCase& p : PosedCases(options, pinhole, cam0)) {
    RunPosedCase(scene, p, options, &summary);
  }
  // Rectified stereo, both reference sides.
  const StereoRig rig{pinhole, cam0, 0.12};
  for (StereoReference ref :
       {StereoReference::kLeft, StereoReference::kRight}) {
    summary.cases.push_back(StereoCase(scene, rig, ref, options));
  }
  return summary;
}

}  // namespace panconvert
