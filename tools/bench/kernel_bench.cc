#include "tools/bench/kernel_bench.h"

#include "core/depth_flow.h"
#include "core/disparity.h"
#include "core/warp.h"
#include "formats/npy.h"
#include "tools/bench/bench_scene.h"
#include "tools/bench/subprocess.h"

#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <fstream>
#include <functional>
#include <stdexcept>

namespace panconvert::bench {
namespace {

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

struct Timing {
  double wall_ms = 0.0;  // fastest call
  double median_wall_ms = 0.0;
  double cpu_ms = 0.0;  // median
};

// Timed calls per side: at least `repeats`, and more (up to kMaxCalls) until
// they add up to `min_seconds`, as timeit's autorange; kernels_numpy.py
// applies the same rule.
constexpr int kMaxCalls = 5000;

// Calls of `fn` in an arena of `threads` threads, after one warm-up call
// (first-touch page faults of the allocator are part of every call on both
// sides: each call allocates its outputs). Ratios use the fastest call on
// both sides, as timeit advises: on this shared VM slower calls measure other
// tenants (medians of one kernel varied by 30 % between runs).
Timing TimeKernel(const std::function<void()>& fn,
                  int threads,
                  int repeats,
                  double min_seconds) {
  tbb::task_arena arena(threads);
  std::vector<double> wall;
  std::vector<double> cpu;
  arena.execute([&] {
    fn();
    double total_ms = 0.0;
    for (int i = 0;
         i < repeats || (total_ms < 1e3 * min_seconds && i < kMaxCalls);
         ++i) {
      const double c0 = ProcessCpuSeconds();
      const auto t0 = std::chrono::steady_clock::now();
      fn();
      const auto t1 = std::chrono::steady_clock::now();
      cpu.push_back(1e3 * (ProcessCpuSeconds() - c0));
      wall.push_back(1e3 * std::chrono::duration<double>(t1 - t0).count());
      total_ms += wall.back();
    }
  });
  return {
      *std::min_element(wall.begin(), wall.end()), Median(wall), Median(cpu)};
}

void Save(const std::filesystem::path& path, const cv::Mat& mat) {
  WriteNpy(path, ArrayFromMat(mat.isContinuous() ? mat : mat.clone()));
}

nlohmann::json MatrixJson(const Matrix3d& m) {
  nlohmann::json rows = nlohmann::json::array();
  for (int r = 0; r < 3; ++r) rows.push_back({m(r, 0), m(r, 1), m(r, 2)});
  return rows;
}

// Tolerances of the agreement check (numpy float32 vs our double-precision
// geometry): flow 1e-3 px (measured 2e-4 px: float32 projection near the
// right edge), at most 0.01 % of pixels with a different valid/in-view
// decision (a target within float32 rounding of a boundary), depth 1e-6
// relative, warped values 5e-2 grey levels (numpy's x + u in float32 is off
// by up to 6e-5 px near x = 1023, times texture gradients of up to 255
// levels per pixel; measured 1.1e-2).
bool Agrees(const std::string& kernel, const nlohmann::json& a) {
  const auto mismatch_ok = [&](const char* key) {
    return !a.contains(key) || a.at(key).get<double>() <= 1e-4;
  };
  if (kernel == "depth_pose_to_flow") {
    return a.at("max_abs_diff").get<double>() <= 1e-3 &&
           mismatch_ok("mask_mismatch_fraction");
  }
  if (kernel == "distance_to_planar") {
    return a.at("max_rel_diff").get<double>() <= 1e-6;
  }
  if (kernel == "disparity_to_flow") {
    return a.at("max_abs_diff").get<double>() == 0.0 &&
           a.at("mask_mismatch_fraction").get<double>() == 0.0;
  }
  if (kernel == "backward_warp") {
    return a.at("max_abs_diff").get<double>() <= 5e-2 &&
           mismatch_ok("mask_mismatch_fraction");
  }
  return false;
}

}  // namespace

double KernelTiming::SpeedupVsNumpy() const {
  return numpy_fast_ms > 0.0 && cpp_ms_1 > 0.0 ? numpy_fast_ms / cpp_ms_1
                                               : -1.0;
}

double KernelTiming::ThreadScaling() const {
  return cpp_ms_2 > 0.0 ? cpp_ms_1 / cpp_ms_2 : -1.0;
}

nlohmann::json KernelBenchResult::ToJson() const {
  nlohmann::json out = {{"numpy", numpy_info},
                        {"kernels", nlohmann::json::array()}};
  for (const KernelTiming& k : kernels) {
    out["kernels"].push_back({
        {"name", k.name},
        {"cpp_ms_1_thread", k.cpp_ms_1},
        {"cpp_median_ms_1_thread", k.cpp_median_ms_1},
        {"cpp_cpu_ms_1_thread", k.cpp_cpu_ms_1},
        {"cpp_ms_2_threads", k.cpp_ms_2},
        {"numpy_float32_ms", k.numpy_fast_ms},
        {"numpy_float32_median_ms", k.numpy_fast_median_ms},
        {"numpy_float32_cpu_ms", k.numpy_fast_cpu_ms},
        {"numpy_naive_float64_ms", k.numpy_naive_ms},
        {"speedup_vs_numpy", k.SpeedupVsNumpy()},
        {"speedup_vs_naive",
         k.numpy_naive_ms > 0.0 ? k.numpy_naive_ms / k.cpp_ms_1 : -1.0},
        {"thread_scaling", k.ThreadScaling()},
        {"agreement", k.agreement},
        {"agrees", k.agrees},
    });
  }
  return out;
}

namespace {

DepthToFlowResult SceneDepthFlow(const BenchScene& scene,
                                 const DepthToFlowOptions& flow_options) {
  return DepthPoseToFlow(scene.camera0,
                         scene.depth0,
                         scene.camera1,
                         scene.cam1_from_cam0,
                         DepthKind::kPlanarZ,
                         scene.depth1,
                         flow_options);
}

// The C++ side: every kernel on 1 and on 2 threads; `warp_flow` is what
// backward_warp warps by.
std::vector<KernelTiming> TimeCppKernels(const BenchScene& scene,
                                         const DepthToFlowOptions& flow_options,
                                         const cv::Mat& warp_flow,
                                         const KernelBenchOptions& options) {
  struct Kernel {
    std::string name;
    std::function<void()> run;
  };
  // Each call keeps its result alive until the next one (as a converter
  // does), so that the allocation cost is the same on both sides.
  cv::Mat sink;
  const std::vector<Kernel> kernels = {
      {"depth_pose_to_flow",
       [&] { sink = SceneDepthFlow(scene, flow_options).flow.flow; }},
      {"distance_to_planar",
       [&] {
         sink = DistanceToPlanarDepth(scene.hypersim_camera, scene.distance);
       }},
      {"disparity_to_flow",
       [&] {
         sink = DisparityToFlow(scene.disparity, StereoReference::kLeft).flow;
       }},
      {"backward_warp",
       [&] { sink = BackwardWarp(scene.image1, warp_flow).image; }},
  };

  std::vector<KernelTiming> timings;
  ProgressCounter progress(options.progress, kernels.size());
  for (const Kernel& k : kernels) {
    progress.ThrowIfStopped();
    KernelTiming t;
    t.name = k.name;
    const Timing one =
        TimeKernel(k.run, 1, options.repeats, options.min_seconds);
    const Timing two =
        TimeKernel(k.run, 2, options.repeats, options.min_seconds);
    t.cpp_ms_1 = one.wall_ms;
    t.cpp_median_ms_1 = one.median_wall_ms;
    t.cpp_cpu_ms_1 = one.cpu_ms;
    t.cpp_ms_2 = two.wall_ms;
    timings.push_back(t);
    progress.Advance();
  }
  progress.ThrowIfStopped();
  return timings;
}

// The scene's cameras and pose as kernels_numpy.py reads them.
nlohmann::json SceneJson(const BenchScene& scene) {
  const auto camera_json = [](const PinholeCamera& c) {
    return nlohmann::json{
        {"width", c.width}, {"height", c.height}, {"K", MatrixJson(c.K())}};
  };
  return {
      {"camera0", camera_json(scene.camera0)},
      {"camera1", camera_json(scene.camera1)},
      {"R_10", MatrixJson(scene.cam1_from_cam0.rotation)},
      {"t_10",
       {scene.cam1_from_cam0.translation.x(),
        scene.cam1_from_cam0.translation.y(),
        scene.cam1_from_cam0.translation.z()}},
      {"occlusion_threshold", scene.occlusion_threshold},
      {"hypersim_ray_from_pixel",
       MatrixJson(RayFromPixelMatrix(scene.hypersim_camera))},
      // DisparityToFlow's default ceiling: the flow bound of the map.
      {"max_disparity",
       FlowValidityBound(scene.disparity.cols, scene.disparity.rows)},
  };
}

// Inputs and our outputs for the numpy side, in `dir`.
void WriteNumpyInputs(const std::filesystem::path& dir,
                      const BenchScene& scene,
                      const DepthToFlowResult& flow_result) {
  const cv::Mat& warp_flow = flow_result.flow.flow;
  std::filesystem::create_directories(dir);
  Save(dir / "depth0.npy", scene.depth0);
  Save(dir / "depth1.npy", scene.depth1);
  Save(dir / "distance.npy", scene.distance);
  Save(dir / "disparity.npy", scene.disparity);
  Save(dir / "image1.npy", scene.image1);
  Save(dir / "warp_flow.npy", warp_flow);
  Save(dir / "cpp_flow.npy", flow_result.flow.flow);
  Save(dir / "cpp_valid.npy", flow_result.flow.valid);
  Save(dir / "cpp_planar.npy",
       DistanceToPlanarDepth(scene.hypersim_camera, scene.distance));
  const FlowField disparity_flow =
      DisparityToFlow(scene.disparity, StereoReference::kLeft);
  Save(dir / "cpp_disparity_flow.npy", disparity_flow.flow);
  Save(dir / "cpp_disparity_valid.npy", disparity_flow.valid);
  const WarpResult warped = BackwardWarp(scene.image1, warp_flow);
  Save(dir / "cpp_warp.npy", warped.image);
  Save(dir / "cpp_warp_in_view.npy", warped.in_view);
  std::ofstream(dir / "scene.json") << SceneJson(scene).dump(2);
}

// Runs kernels_numpy.py on what WriteNumpyInputs wrote: result->numpy_info
// says whether it ran (and why not), the timings get the numpy side.
void RunNumpyReference(const KernelBenchOptions& options,
                       KernelBenchResult* result) {
  const std::filesystem::path& dir = options.work_dir;
  ProcessResult py;
  try {
    py = RunProcess({options.python,
                     options.numpy_script.string(),
                     "--inputs",
                     dir.string(),
                     "--repeats",
                     std::to_string(options.repeats),
                     "--min-seconds",
                     std::to_string(options.min_seconds)},
                    dir / "numpy_run");
  } catch (const std::exception& e) {
    result->numpy_info = {{"ran", false}, {"reason", e.what()}};
    return;
  }
  if (py.exit_code == 77) {  // the script's "numpy cannot be imported"
    result->numpy_info = {{"ran", false}, {"reason", py.err}};
    return;
  }
  if (py.exit_code != 0) {
    throw std::runtime_error("numpy reference " +
                             options.numpy_script.string() + " failed (exit " +
                             std::to_string(py.exit_code) + "): " + py.err);
  }
  const nlohmann::json report = nlohmann::json::parse(py.out);
  result->numpy_info = report.at("info");
  result->numpy_info["ran"] = true;
  for (KernelTiming& t : result->kernels) {
    const nlohmann::json& k = report.at("kernels").at(t.name);
    t.numpy_fast_ms = k.at("fast").at("min_ms");
    t.numpy_fast_median_ms = k.at("fast").at("median_ms");
    t.numpy_fast_cpu_ms = k.at("fast").at("cpu_median_ms");
    t.numpy_naive_ms = k.at("naive").at("min_ms");
    t.agreement = k.at("agreement");
    t.agrees = Agrees(t.name, t.agreement);
  }
}

}  // namespace

KernelBenchResult RunKernelBench(const KernelBenchOptions& options) {
  if (options.repeats < 1) throw std::invalid_argument("repeats must be >= 1");
  const BenchScene scene = MakeBenchScene(options.width, options.height);
  DepthToFlowOptions flow_options;
  flow_options.occlusion_threshold = scene.occlusion_threshold;
  const DepthToFlowResult flow_result = SceneDepthFlow(scene, flow_options);
  KernelBenchResult result;
  result.kernels =
      TimeCppKernels(scene, flow_options, flow_result.flow.flow, options);
  if (!options.run_numpy) {
    result.numpy_info = {{"ran", false}, {"reason", "--no-numpy"}};
    return result;
  }
  WriteNumpyInputs(options.work_dir, scene, flow_result);
  RunNumpyReference(options, &result);
  return result;
}

}  // namespace panconvert::bench
