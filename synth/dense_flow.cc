#include "synth/dense_flow.h"

#include "synth/synth_scene.h"

#include <vector>

namespace panconvert {

FlowField DenseRenderedFlow(const CorrespondenceResult& match) {
  const int rows = match.flow.rows;
  const int cols = match.flow.cols;
  FlowField flo;
  flo.flow.create(rows, cols, CV_32FC2);
  flo.valid.create(rows, cols, CV_8UC1);
  for (int y = 0; y < rows; ++y) {
    for (int x = 0; x < cols; ++x) {
      const auto status =
          static_cast<CorrespondenceStatus>(match.status.at<uint8_t>(y, x));
      const bool defined = status == CorrespondenceStatus::kValid ||
                           status == CorrespondenceStatus::kOutOfView ||
                           status == CorrespondenceStatus::kOccluded;
      const cv::Vec2d f = match.flow.at<cv::Vec2d>(y, x);
      flo.flow.at<cv::Vec2f>(y, x) =
          defined
              ? cv::Vec2f(static_cast<float>(f[0]), static_cast<float>(f[1]))
              : cv::Vec2f(0.0f, 0.0f);
      flo.valid.at<uint8_t>(y, x) = defined ? kValid : kInvalid;
    }
  }
  return flo;
}

RenderedFlowPair RenderFlowPair(const Scene& scene,
                                uint64_t seed,
                                int index,
                                int width,
                                int height,
                                double focal_px) {
  const PinholeCamera pinhole = PinholeCamera::SquarePixels(
      width, height, focal_px, (width - 1) / 2.0, (height - 1) / 2.0);
  SynthTrajectoryOptions motion;
  motion.step = 0.12;
  motion.turn_degrees = 1.5;
  const std::vector<Rigid3d> poses = SynthTrajectory(seed, index, 2, motion);
  const RayCastCamera camera0(pinhole, poses[0]);
  const RayCastCamera camera1(pinhole, poses[1]);
  RenderedFlowPair pair;
  pair.image0 = Render(scene, camera0).image;
  pair.image1 = Render(scene, camera1).image;
  pair.flow = DenseRenderedFlow(Correspondence(scene, camera0, camera1));
  return pair;
}

void RenderFlowPairs(
    const SynthOptions& options,
    int width,
    int height,
    double focal_px,
    const std::function<void(int index, const RenderedFlowPair& pair)>& write) {
  const Scene scene = MakeSynthScene(options.seed);
  const int pairs = options.sequences * options.frames;
  SynthFrames frames_written(options, static_cast<uint64_t>(pairs));
  for (int i = 0; i < pairs; ++i) {
    write(i, RenderFlowPair(scene, options.seed, i, width, height, focal_px));
    frames_written.Written();
  }
}

}  // namespace panconvert
