// Test-only driver of the shard pipeline (tests/shards_e2e_test.py).
//
//   shard_pipeline_tool run --out DIR [--samples N] [--threads T]
//       [--shard-samples S] [--shard-bytes B] [--format tar|hdf5]
//       [--flow-codec npy|kitti16] [--slow-ms MS] [--reject-every K]
//       [--dump FILE]
//   shard_pipeline_tool verify DIR [--json]     (the real `panconvert verify`)
//   shard_pipeline_tool inspect DIR [--json]    (the real `panconvert inspect`)
//
// `run` converts a procedural SampleSource: N pairs of two image sizes, img0
// PNG, img1 PNG or JPEG, a smooth flow field with an invalid region; every
// K-th sample fails with a data error. --slow-ms sleeps in every conversion so
// a test can kill the process mid-shard. --dump writes, per written sample,
// what a reader must decode (shapes and SHA-256 of the raw arrays), so the
// Python consumer can check values without re-implementing the generator.

#include "core/sha256.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/png16.h"
#include "formats/tar.h"
#include "pipeline/shard_pipeline.h"
#include "tools/commands.h"

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <thread>

namespace panconvert {
namespace {

uint64_t Mix(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

std::string HexOf(const void* data, size_t size) {
  return Sha256Hex(std::string_view(static_cast<const char*>(data), size));
}

std::string MatSha256(const cv::Mat& mat) {
  const cv::Mat c = mat.isContinuous() ? mat : mat.clone();
  return HexOf(c.data, c.total() * c.elemSize());
}

class ProceduralSource : public SampleSource {
 public:
  ProceduralSource(size_t n, int reject_every, int slow_ms)
      : n_(n), reject_every_(reject_every), slow_ms_(slow_ms) {}

  size_t NumSamples() const override { return n_; }

  PlannedSample Describe(size_t i) const override {
    PlannedSample p;
    char key[64];
    std::snprintf(
        key, sizeof(key), "synth_scene_%02zu_%04zu_%04zu", i % 3, i, i + 1);
    p.key = key;
    p.dataset = i % 4 == 3 ? "synth_stereo" : "synth_flow";
    p.task = i % 4 == 3 ? TaskKind::kStereo : TaskKind::kFlow;
    p.source_paths = {"scene_" + std::to_string(i % 3) + "/frame_" +
                          std::to_string(i) + ".png",
                      "scene_" + std::to_string(i % 3) + "/flow_" +
                          std::to_string(i) + ".flo"};
    return p;
  }

  Sample Convert(size_t i) const override {
    if (slow_ms_ > 0)
      std::this_thread::sleep_for(std::chrono::milliseconds(slow_ms_));
    const PlannedSample p = Describe(i);
    if (reject_every_ > 0 &&
        i % reject_every_ == static_cast<size_t>(reject_every_ - 1)) {
      throw FileError(p.source_paths[1],
                      "synthetic data error: flow file is truncated");
    }
    const bool wide = i % 2 == 1;
    const int w = wide ? 80 : 64, h = wide ? 40 : 48;
    cv::Mat image(h, w, CV_8UC3);
    const uint64_t seed = Mix(i);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const uint64_t r = Mix(
            seed ^ (static_cast<uint64_t>(y) << 32 | static_cast<uint64_t>(x)));
        image.at<cv::Vec3b>(y, x) =
            cv::Vec3b(static_cast<uint8_t>((x * 4 + r % 32) & 255),
                      static_cast<uint8_t>((y * 5 + (r >> 8) % 32) & 255),
                      static_cast<uint8_t>(r >> 16));
      }
    }
    Sample s;
    s.key = p.key;
    s.image0 = EncodePng(image);
    cv::Mat shifted;
    cv::flip(image, shifted, 1);
    if (i % 3 == 1) {
      std::vector<uchar> jpg;
      cv::imencode(".jpg", shifted, jpg, {cv::IMWRITE_JPEG_QUALITY, 90});
      s.image1 = Bytes(jpg.begin(), jpg.end());
      s.image1_ext = "jpg";
    } else {
      s.image1 = EncodePng(shifted);
    }
    const double a = static_cast<double>(seed % 1000) / 100.0 - 5.0;  // [-5, 5)
    const double b = static_cast<double>((seed >> 10) % 1000) / 4000.0;
    const double c = static_cast<double>((seed >> 20) % 1000) / 1000.0 - 0.5;
    s.flow.flow.create(h, w, CV_32FC2);
    s.flow.valid.create(h, w, CV_8UC1);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const bool ok = !(x > w / 2 && y < h / 4) && (x + 3 * y) % 17 != 0;
        const float u = p.task == TaskKind::kStereo
                            ? static_cast<float>(-(a + 6.0 + b * x))
                            : static_cast<float>(a + b * x - 0.3 * y);
        const float v = p.task == TaskKind::kStereo
                            ? 0.0f
                            : static_cast<float>(c * y + 0.0137 * x);
        s.flow.valid.at<uint8_t>(y, x) = ok ? kValid : kInvalid;
        s.flow.flow.at<cv::Vec2f>(y, x) =
            ok ? cv::Vec2f(u, v) : cv::Vec2f(0.0f, 0.0f);
      }
    }
    s.meta = {{"dataset", p.dataset},
              {"split", "train"},
              {"task", TaskKindName(p.task)},
              {"key", p.key},
              {"reverse_key", nullptr},
              {"source_paths", p.source_paths},
              {"size0", {w, h}},
              {"size1", {w, h}},
              {"valid_rule", "procedural"},
              {"converter_version", "shard_pipeline_tool 1"}};
    return s;
  }

  nlohmann::json ByteOptions() const override {
    return {{"samples", n_}, {"reject_every", reject_every_}};
  }

 private:
  size_t n_;
  int reject_every_;
  int slow_ms_;
};

// What a reader must find for every written sample.
nlohmann::json Dump(const ProceduralSource& source, FlowCodec codec) {
  nlohmann::json samples = nlohmann::json::object();
  for (size_t i = 0; i < source.NumSamples(); ++i) {
    Sample s;
    try {
      s = source.Convert(i);
    } catch (const FileError&) {
      continue;
    }
    FlowField stored = s.flow;
    if (codec == FlowCodec::kKitti16) {
      stored = ReadKittiFlowPng(EncodeKittiFlowPng(s.flow), "dump");
    }
    const cv::Mat img0 = DecodeImage(s.image0, "img0");
    nlohmann::json entry = {
        {"dataset", s.meta["dataset"]},
        {"task", s.meta["task"]},
        {"width", s.flow.width()},
        {"height", s.flow.height()},
        {"img0_ext", s.image0_ext},
        {"img1_ext", s.image1_ext},
        {"img0_sha256", HexOf(s.image0.data(), s.image0.size())},
        {"img1_sha256", HexOf(s.image1.data(), s.image1.size())},
        // img0 decoded as RGB (H, W, 3) uint8, C order.
        {"img0_rgb_sha256",
         [&] {
           cv::Mat rgb;
           cv::cvtColor(img0, rgb, cv::COLOR_BGR2RGB);
           return MatSha256(rgb);
         }()},
        {"flow_sha256", MatSha256(stored.flow)},
        {"valid_sha256", MatSha256(stored.valid)},
        {"valid_count", cv::countNonZero(stored.valid)},
        {"flow_sum_u", cv::sum(stored.flow)[0]},
        {"meta", s.meta}};
    samples[s.key] = entry;
  }
  return {{"flow_codec", FlowCodecName(codec)}, {"samples", samples}};
}

}  // namespace
}  // namespace panconvert

int main(int argc, char** argv) {
  using namespace panconvert;  // NOLINT(google-build-using-namespace)
  CLI::App app{"shard pipeline test driver"};
  app.require_subcommand(1);
  int exit_code = 0;
  CLI::App* run =
      app.add_subcommand("run", "Convert the procedural source into shards");
  std::string out, format = "tar", codec = "npy", dump;
  size_t samples = 24;
  int threads = 1, slow_ms = 0, reject_every = 7;
  uint64_t shard_samples = 5, shard_bytes = 0;
  run->add_option("--out", out)->required();
  run->add_option("--samples", samples);
  run->add_option("--threads", threads);
  run->add_option("--shard-samples", shard_samples);
  run->add_option("--shard-bytes", shard_bytes);
  run->add_option("--format", format);
  run->add_option("--flow-codec", codec);
  run->add_option("--slow-ms", slow_ms);
  run->add_option("--reject-every", reject_every);
  run->add_option("--dump", dump);
  run->callback([&] {
    const ProceduralSource source(samples, reject_every, slow_ms);
    PipelineOptions options;
    options.out_dir = out;
    options.prefix = "synth";
    options.format = ParseShardFormat(format);
    options.flow_codec = ParseFlowCodec(codec);
    options.shard_samples = shard_samples;
    options.shard_bytes = shard_bytes;
    options.threads = threads;
    const PipelineSummary summary = RunShardPipeline(source, options);
    if (!dump.empty()) {
      const ProceduralSource fast(samples, reject_every, 0);
      WriteFileBytes(dump, AsBytes(Dump(fast, options.flow_codec).dump(1)));
    }
    std::cout << summary.ToJson().dump() << "\n";
  });
  tools::AddVerifyCommand(app, &exit_code);
  tools::AddInspectCommand(app, &exit_code);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 1;
  } catch (const FileError& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 2;
  } catch (const std::invalid_argument& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 3;
  }
  return exit_code;
}
