#include "synth/sintel.h"

#include "formats/file_error.h"
#include "formats/flo.h"
#include "formats/image.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <opencv2/imgproc.hpp>

#include <cstdio>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

// "frame_0007" + extension: Sintel's file names, frames from 0001.
std::string FrameName(int number, std::string_view extension) {
  char text[32];
  std::snprintf(text, sizeof(text), "frame_%04d", number);
  return std::string(text) + std::string(extension);
}

void CreateFolder(const fs::path& dir) {
  std::error_code error;
  fs::create_directories(dir, error);
  if (error) throw FileError(dir, "cannot create folder: " + error.message());
}

// Training scene names of the real dataset, used in order by synth.
constexpr const char* kScenes[] = {
    "alley_1", "ambush_2", "bamboo_1", "cave_2", "market_2", "temple_2"};

}  // namespace

void SynthSintel(const SynthOptions& options) {
  if (options.frames < 2 || options.sequences > 6) {
    throw std::invalid_argument(
        "synth sintel needs 1..6 sequences and frames >= 2");
  }
  // Sintel's frames are 1024x436; its focal length varies per shot (about
  // 1120 px in many .cam files), which the flow reader does not rely on.
  const PinholeCamera camera =
      PinholeCamera::SquarePixels(1024, 436, 1120.0, 511.5, 217.5);
  const Scene scene = MakeSynthScene(options.seed);
  const fs::path training = options.out / "training";
  SynthFrames frames_written = SynthSequenceFrames(options);
  for (int s = 0; s < options.sequences; ++s) {
    const std::string name = kScenes[s];
    for (const char* folder :
         {"clean", "final", "flow", "occlusions", "invalid"}) {
      CreateFolder(training / folder / name);
    }
    const std::vector<Rigid3d> poses =
        SynthTrajectory(options.seed, s, options.frames);
    std::vector<RayCastCamera> cameras;
    for (int f = 0; f < options.frames; ++f) {
      cameras.emplace_back(camera, poses[f]);
      const cv::Mat clean = Render(scene, cameras.back()).image;
      // The final pass adds blur and effects to the same render.
      cv::Mat final_image;
      cv::GaussianBlur(clean, final_image, cv::Size(3, 3), 0.8);
      WritePng(training / "clean" / name / FrameName(f + 1, ".png"), clean);
      WritePng(training / "final" / name / FrameName(f + 1, ".png"),
               final_image);
      frames_written.Written();
    }
    for (int f = 0; f + 1 < options.frames; ++f) {
      const CorrespondenceResult result =
          Correspondence(scene, cameras[f], cameras[f + 1]);
      // Sintel's flow is dense: every rendered point in front of the next
      // camera has its geometric flow, occluded or leaving the frame alike;
      // the occlusion mask marks those (255).
      FlowField flow;
      flow.flow = cv::Mat(result.flow.size(), CV_32FC2, cv::Scalar(0, 0));
      flow.valid = cv::Mat(result.flow.size(), CV_8UC1, cv::Scalar(0));
      cv::Mat occlusions(result.flow.size(), CV_8UC1, cv::Scalar(0));
      for (int y = 0; y < flow.flow.rows; ++y) {
        for (int x = 0; x < flow.flow.cols; ++x) {
          const auto status = static_cast<CorrespondenceStatus>(
              result.status.at<uint8_t>(y, x));
          if (status != CorrespondenceStatus::kValid) {
            occlusions.at<uint8_t>(y, x) = 255;
          }
          if (status != CorrespondenceStatus::kValid &&
              status != CorrespondenceStatus::kOccluded &&
              status != CorrespondenceStatus::kOutOfView) {
            continue;
          }
          const cv::Vec2d f2 = result.flow.at<cv::Vec2d>(y, x);
          flow.flow.at<cv::Vec2f>(y, x) =
              cv::Vec2f(static_cast<float>(f2[0]), static_cast<float>(f2[1]));
          flow.valid.at<uint8_t>(y, x) = kValid;
        }
      }
      WriteFlo(training / "flow" / name / FrameName(f + 1, ".flo"), flow);
      WritePng(training / "occlusions" / name / FrameName(f + 1, ".png"),
               occlusions);
      WritePng(training / "invalid" / name / FrameName(f + 1, ".png"),
               cv::Mat(result.flow.size(), CV_8UC1, cv::Scalar(0)));
    }
  }
}

}  // namespace panconvert
