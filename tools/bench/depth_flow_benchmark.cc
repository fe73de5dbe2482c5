// Google Benchmark: posed depth -> flow with the occlusion test
// (panconvert::DepthPoseToFlow, core/depth_flow.h) at 1024x768 on a
// deterministic analytic scene, inside a tbb::task_arena of 1 or 2 threads.
//
// The scene is tools/bench/bench_scene.h's (the one `panconvert bench`
// uses).
//
// --kernel_level=N caps the row kernel level (0 scalar, 1 AVX2, 2 AVX-512;
// internal::DepthPoseToFlowAtKernelLevel, core/depth_flow_levels.h), to
// compare them; without it the widest the processor has runs, as in
// DepthPoseToFlow.
// --write_inputs=DIR (or env PANCONVERT_BENCH_DIR=DIR) writes, before the
// benchmarks run: depth0.npy, depth1.npy (float32, H x W), scene.json
// (cameras, cam1_from_cam0, occlusion threshold) and the C++ result
// cpp_flow.npy (float32, H x W x 2) and cpp_valid.npy (uint8, H x W), so that
// tools/bench/depth_flow_numpy.py computes on the same inputs and compares.

#include "core/camera.h"
#include "core/depth_flow.h"
#include "core/depth_flow_levels.h"
#include "core/pose.h"
#include "tools/bench/bench_scene.h"

#include <Eigen/Geometry>
#include <benchmark/benchmark.h>
#include <opencv2/core.hpp>
#include <tbb/task_arena.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace panconvert {
namespace {

constexpr int kWidth = 1024;
constexpr int kHeight = 768;
constexpr double kOcclusionThreshold = 0.01;

// The scene of `panconvert bench` (tools/bench/bench_scene.h).
using Scene = bench::BenchScene;

// The cap of --kernel_level; main() sets it before any benchmark runs.
int max_kernel_level = internal::kAvx512DepthFlowKernel;

const Scene& GetScene() {
  static const Scene scene = bench::MakeBenchScene(kWidth, kHeight);
  return scene;
}

DepthToFlowResult Run(const Scene& scene,
                      bool occlusion_test = true,
                      DepthKind kind = DepthKind::kPlanarZ) {
  DepthToFlowOptions options;
  options.occlusion_threshold = kOcclusionThreshold;
  return internal::DepthPoseToFlowAtKernelLevel(
      max_kernel_level,
      scene.camera0,
      scene.depth0,
      scene.camera1,
      scene.cam1_from_cam0,
      kind,
      occlusion_test ? scene.depth1 : cv::Mat(),
      options);
}

void BM_DepthPoseToFlow(benchmark::State& state) {
  const Scene& scene = GetScene();
  const int threads = static_cast<int>(state.range(0));
  tbb::task_arena arena(threads);
  for (auto _ : state) {
    arena.execute([&] {
      DepthToFlowResult result = Run(scene);
      benchmark::DoNotOptimize(result.flow.flow.data);
      benchmark::ClobberMemory();
    });
  }
  const DepthToFlowResult result = Run(scene);
  state.SetItemsProcessed(state.iterations() * kWidth * kHeight);
  state.counters["threads"] = threads;
  state.counters["valid_fraction"] =
      static_cast<double>(cv::countNonZero(result.flow.valid)) /
      (kWidth * kHeight);
}
BENCHMARK(BM_DepthPoseToFlow)
    ->ArgName("threads")
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// One thread, to see what parts of the kernel cost: without the occlusion
// test (no depth1), the projection and output passes alone; with the maps
// read as distances along the ray (Hypersim's and Kubric's depth), the
// kDistance geometry, which takes two square roots per pixel where the
// planar one takes none.
void BM_DepthPoseToFlowOneThread(benchmark::State& state,
                                 bool occlusion_test,
                                 DepthKind kind) {
  const Scene& scene = GetScene();
  tbb::task_arena arena(1);
  for (auto _ : state) {
    arena.execute([&] {
      DepthToFlowResult result = Run(scene, occlusion_test, kind);
      benchmark::DoNotOptimize(result.flow.flow.data);
      benchmark::ClobberMemory();
    });
  }
  state.SetItemsProcessed(state.iterations() * kWidth * kHeight);
}
BENCHMARK_CAPTURE(BM_DepthPoseToFlowOneThread,
                  NoOcclusion,
                  false,
                  DepthKind::kPlanarZ)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_DepthPoseToFlowOneThread,
                  RayDistance,
                  true,
                  DepthKind::kRayDistance)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// --- Inputs for the numpy reference -------------------------------------

// Writes a C-order .npy file (format version 1.0).
void WriteNpy(const std::filesystem::path& path,
              const char* descr,
              const std::vector<int>& shape,
              const void* data,
              size_t bytes) {
  std::ostringstream header;
  header << "{'descr': '" << descr << "', 'fortran_order': False, 'shape': (";
  for (int dim : shape) header << dim << ", ";
  header << "), }";
  std::string text = header.str();
  // magic (6) + version (2) + length (2) + text + '\n', padded to 64 bytes.
  const size_t unpadded = 10 + text.size() + 1;
  text.append((64 - unpadded % 64) % 64, ' ');
  text.push_back('\n');
  std::ofstream out(path, std::ios::binary);
  const uint16_t length = static_cast<uint16_t>(text.size());
  const char preamble[8] = {'\x93', 'N', 'U', 'M', 'P', 'Y', 1, 0};
  out.write(preamble, sizeof(preamble));
  const char length_le[2] = {static_cast<char>(length & 0xff),
                             static_cast<char>(length >> 8)};
  out.write(length_le, 2);
  out.write(text.data(), static_cast<std::streamsize>(text.size()));
  out.write(static_cast<const char*>(data),
            static_cast<std::streamsize>(bytes));
  if (!out) throw std::runtime_error("cannot write " + path.string());
}

void WriteMat(const std::filesystem::path& path, const cv::Mat& mat) {
  const cv::Mat m = mat.isContinuous() ? mat : mat.clone();
  std::vector<int> shape = {m.rows, m.cols};
  if (m.channels() > 1) shape.push_back(m.channels());
  const char* descr = m.depth() == CV_32F ? "<f4" : "|u1";
  WriteNpy(path, descr, shape, m.data, m.total() * m.elemSize());
}

std::string CameraJson(const PinholeCamera& c) {
  char buffer[256];
  std::snprintf(buffer,
                sizeof(buffer),
                "{\"model\": \"pinhole\", \"width\": %d, \"height\": %d, "
                "\"fx\": %.17g, \"fy\": %.17g, \"cx\": %.17g, \"cy\": %.17g}",
                c.width,
                c.height,
                c.fx,
                c.fy,
                c.cx,
                c.cy);
  return buffer;
}

void WriteInputs(const std::filesystem::path& dir) {
  std::filesystem::create_directories(dir);
  const Scene& scene = GetScene();
  WriteMat(dir / "depth0.npy", scene.depth0);
  WriteMat(dir / "depth1.npy", scene.depth1);
  const DepthToFlowResult result = Run(scene);
  WriteMat(dir / "cpp_flow.npy", result.flow.flow);
  WriteMat(dir / "cpp_valid.npy", result.flow.valid);

  std::ofstream json(dir / "scene.json");
  char number[32];
  auto num = [&number](double value) {
    std::snprintf(number, sizeof(number), "%.17g", value);
    return std::string(number);
  };
  const Rigid3d& pose = scene.cam1_from_cam0;
  json << "{\n  \"camera0\": " << CameraJson(scene.camera0)
       << ",\n  \"camera1\": " << CameraJson(scene.camera1)
       << ",\n  \"cam1_from_cam0\": {\"rotation\": [";
  for (int r = 0; r < 3; ++r) {
    json << (r ? ", " : "") << "[" << num(pose.rotation(r, 0)) << ", "
         << num(pose.rotation(r, 1)) << ", " << num(pose.rotation(r, 2)) << "]";
  }
  json << "], \"translation\": [" << num(pose.translation.x()) << ", "
       << num(pose.translation.y()) << ", " << num(pose.translation.z())
       << "]},\n  \"depth_kind\": \"planar_z\",\n  \"occlusion_threshold\": "
       << num(kOcclusionThreshold) << "\n}\n";
  if (!json) throw std::runtime_error("cannot write scene.json");
  std::fprintf(stderr,
               "depth_flow_benchmark: wrote inputs to %s\n",
               dir.string().c_str());
}

}  // namespace
}  // namespace panconvert

int main(int argc, char** argv) {
  // Our own flag, removed before Google Benchmark parses the rest.
  std::string inputs_dir;
  if (const char* env = std::getenv("PANCONVERT_BENCH_DIR")) inputs_dir = env;
  const std::string flag = "--write_inputs=";
  const std::string level_flag = "--kernel_level=";
  int kernel_level = -1;
  int kept = 1;
  for (int i = 1; i < argc; ++i) {
    if (std::strncmp(argv[i], flag.c_str(), flag.size()) == 0) {
      inputs_dir = argv[i] + flag.size();
    } else if (std::strncmp(argv[i], level_flag.c_str(), level_flag.size()) ==
               0) {
      const std::string value = argv[i] + level_flag.size();
      if (value != "0" && value != "1" && value != "2") {
        std::fprintf(stderr, "--kernel_level must be 0, 1 or 2\n");
        return 1;
      }
      kernel_level = value[0] - '0';
    } else {
      argv[kept++] = argv[i];
    }
  }
  argc = kept;
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  if (kernel_level >= 0) {
    panconvert::max_kernel_level = kernel_level;
    std::fprintf(stderr,
                 "depth_flow_benchmark: kernel level %d\n",
                 std::min(kernel_level,
                          panconvert::internal::WidestDepthFlowKernelLevel()));
  }
  if (!inputs_dir.empty()) panconvert::WriteInputs(inputs_dir);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
