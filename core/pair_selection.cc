#include "core/pair_selection.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <deque>
#include <exception>
#include <stdexcept>
#include <string>

namespace panconvert {
namespace {

void Require(bool condition, const std::string& message) {
  if (!condition)
    throw std::invalid_argument("PairSelectionOptions: " + message);
}

float DepthAt(const cv::Mat& depth, int row, int col) {
  switch (depth.depth()) {
    case CV_32F:
      return depth.at<float>(row, col);
    case CV_64F:
      return static_cast<float>(depth.at<double>(row, col));
    default:  // CV_16F, checked by the caller
      return static_cast<float>(depth.at<cv::float16_t>(row, col));
  }
}

}  // namespace

void PairSelectionOptions::Check() const {
  Require(window >= 1, "window must be >= 1");
  Require(std::isfinite(min_covisibility) && std::isfinite(max_covisibility) &&
              min_covisibility >= 0.0 && max_covisibility <= 1.0 &&
              min_covisibility <= max_covisibility,
          "covisibility range must satisfy 0 <= min <= max <= 1");
  Require(std::isfinite(max_rotation_degrees) && max_rotation_degrees >= 0.0,
          "max_rotation_degrees must be finite and >= 0");
  Require(std::isfinite(min_baseline) && min_baseline >= 0.0,
          "min_baseline must be finite and >= 0");
  Require(pairs_per_frame >= 1, "pairs_per_frame must be >= 1");
  Require(std::isfinite(depth_tolerance) && depth_tolerance > 0.0,
          "depth_tolerance must be finite and > 0");
  Require(sample_stride >= 1, "sample_stride must be >= 1");
}

SampledView SampleView(const PosedView& view, int stride) {
  if (stride < 1)
    throw std::invalid_argument("SampleView: stride must be >= 1");
  if (view.depth.empty()) {
    // A view without depth (unreadable): it keeps its pose, no samples.
    SampledView sampled;
    sampled.camera = view.camera;
    sampled.cam_from_world = view.cam_from_world;
    sampled.kind = view.kind;
    sampled.stride = stride;
    return sampled;
  }
  CheckCamera(view.camera);
  const int width = Width(view.camera);
  const int height = Height(view.camera);
  if (view.depth.channels() != 1 ||
      (view.depth.depth() != CV_32F && view.depth.depth() != CV_64F &&
       view.depth.depth() != CV_16F)) {
    throw std::invalid_argument(
        "SampleView: depth must be a one-channel float map");
  }
  if (view.depth.cols != width || view.depth.rows != height) {
    throw std::invalid_argument(
        "SampleView: depth is " + std::to_string(view.depth.cols) + "x" +
        std::to_string(view.depth.rows) + ", the camera " +
        std::to_string(width) + "x" + std::to_string(height));
  }
  SampledView sampled;
  sampled.camera = view.camera;
  sampled.cam_from_world = view.cam_from_world;
  sampled.kind = view.kind;
  sampled.stride = stride;
  sampled.offset = std::min(stride / 2, std::min(width, height) - 1);
  const int cols = (width - sampled.offset + stride - 1) / stride;
  const int rows = (height - sampled.offset + stride - 1) / stride;
  sampled.samples.create(rows, cols, CV_32FC1);
  sampled.rays.create(rows, cols, CV_64FC4);
  const Matrix3d ray_from_pixel = RayFromPixelMatrix(view.camera);
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      const float d = DepthAt(
          view.depth, sampled.offset + stride * r, sampled.offset + stride * c);
      sampled.samples.at<float>(r, c) = std::isfinite(d) && d > 0.0f ? d : 0.0f;
      const Vector3d ray =
          ray_from_pixel * Vector3d(sampled.offset + stride * c,
                                    sampled.offset + stride * r,
                                    1.0);
      const double scale =
          view.kind == DepthKind::kPlanarZ ? ray.z() : ray.norm();
      sampled.rays.at<cv::Vec4d>(r, c) =
          cv::Vec4d(ray.x(), ray.y(), ray.z(), scale);
    }
  }
  return sampled;
}

double Covisibility(const SampledView& source,
                    const SampledView& target,
                    double depth_tolerance) {
  const Rigid3d target_from_source =
      RelativePose(target.cam_from_world, source.cam_from_world);
  // The kernels of core/camera.h, with their matrices hoisted out of the loop
  // (the source's rays come with its samples).
  const Matrix3d pixel_from_ray = PixelFromRayMatrix(target.camera);
  const int target_width = Width(target.camera);
  const int target_height = Height(target.camera);
  const int cols = target.samples.cols;
  const int rows = target.samples.rows;
  int valid = 0;
  int seen = 0;
  for (int r = 0; r < source.samples.rows; ++r) {
    for (int c = 0; c < source.samples.cols; ++c) {
      const float d = source.samples.at<float>(r, c);
      if (!(d > 0.0f)) continue;
      ++valid;
      const cv::Vec4d& ray_and_scale = source.rays.at<cv::Vec4d>(r, c);
      const Vector3d ray(ray_and_scale[0], ray_and_scale[1], ray_and_scale[2]);
      const double scale = ray_and_scale[3];
      const Vector3d point = target_from_source * ((d / scale) * ray);
      if (!(point.z() > 0.0)) continue;
      const Vector3d h = pixel_from_ray * point;
      if (!(h.z() > 0.0)) continue;
      const double x = h.x() / h.z();
      const double y = h.y() / h.z();
      if (!InView(target_width, target_height, x, y)) continue;
      const double predicted =
          target.kind == DepthKind::kPlanarZ ? point.z() : point.norm();
      // The up to four samples of the target grid around (x, y).
      const double gx = (x - target.offset) / target.stride;
      const double gy = (y - target.offset) / target.stride;
      const int c0 = std::clamp(static_cast<int>(std::floor(gx)), 0, cols - 1);
      const int r0 = std::clamp(static_cast<int>(std::floor(gy)), 0, rows - 1);
      const int c1 = std::min(c0 + 1, cols - 1);
      const int r1 = std::min(r0 + 1, rows - 1);
      // Seen when the nearest of them (in relative difference) is within the
      // tolerance, that is when any of them is: the first one that is ends
      // the test.
      bool near = false;
      for (const int rr : {r0, r1}) {
        for (const int cc : {c0, c1}) {
          const double map = target.samples.at<float>(rr, cc);
          near = near || (map > 0.0 &&
                          std::abs(map - predicted) / map <= depth_tolerance);
        }
      }
      if (near) ++seen;
    }
  }
  return valid == 0 ? 0.0 : static_cast<double>(seen) / valid;
}

double RotationAngleDegrees(const Matrix3d& rotation) {
  const double cosine = std::clamp((rotation.trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(cosine) * 180.0 / M_PI;
}

namespace {

// The sampled views of frames [first, first + size) of a sequence. Frames
// enter in increasing order, a batch of window + 1 at a time loaded in
// parallel, and leave once no later candidate needs them: loading (decoding
// a depth map) runs on all cores even when a dataset has fewer sequences
// than cores.
class ViewWindow {
 public:
  ViewWindow(int num_frames,
             const std::function<PosedView(int frame)>& load_view,
             const PairSelectionOptions& options)
      : num_frames_(num_frames), load_view_(load_view), options_(options) {}

  // Frames before `frame` are no longer needed.
  void DropBefore(int frame) {
    while (first_ < frame) {
      views_.pop_front();
      ++first_;
    }
  }

  void EnsureLoaded(int frame) {
    const int loaded_end = first_ + static_cast<int>(views_.size());
    if (frame < loaded_end) return;
    const int batch_end = std::min(num_frames_, frame + options_.window + 1);
    std::vector<SampledView> batch(static_cast<size_t>(batch_end - loaded_end));
    std::vector<std::exception_ptr> errors(batch.size());
    tbb::parallel_for(size_t{0}, batch.size(), [&](size_t k) {
      try {
        batch[k] = SampleView(load_view_(loaded_end + static_cast<int>(k)),
                              options_.sample_stride);
      } catch (...) {
        errors[k] = std::current_exception();
      }
    });
    // The first failing frame's error, whatever the thread timing.
    for (const std::exception_ptr& error : errors) {
      if (error) std::rethrow_exception(error);
    }
    for (SampledView& v : batch) views_.push_back(std::move(v));
  }

  const SampledView& At(int frame) const {
    return views_[static_cast<size_t>(frame - first_)];
  }

 private:
  const int num_frames_;
  const std::function<PosedView(int frame)>& load_view_;
  const PairSelectionOptions& options_;
  std::deque<SampledView> views_;
  int first_ = 0;
};

// Pose tests first (cheap), covisibility only for pairs that pass them.
ScoredPair ScorePair(int frame0,
                     int frame1,
                     const SampledView& view0,
                     const SampledView& view1,
                     const PairSelectionOptions& options) {
  ScoredPair pair;
  pair.frame0 = frame0;
  pair.frame1 = frame1;
  const Rigid3d cam1_from_cam0 =
      RelativePose(view1.cam_from_world, view0.cam_from_world);
  pair.rotation_degrees = RotationAngleDegrees(cam1_from_cam0.rotation);
  // Centre of camera 0 in camera 1's frame is t_10: the baseline.
  pair.baseline = cam1_from_cam0.translation.norm();
  if (pair.rotation_degrees <= options.max_rotation_degrees &&
      pair.baseline >= options.min_baseline && !view0.samples.empty() &&
      !view1.samples.empty()) {
    pair.covisibility_01 = Covisibility(view0, view1, options.depth_tolerance);
    pair.covisibility_10 = Covisibility(view1, view0, options.depth_tolerance);
    pair.covisibility = std::min(pair.covisibility_01, pair.covisibility_10);
    pair.selected = pair.covisibility >= options.min_covisibility &&
                    pair.covisibility <= options.max_covisibility;
  }
  return pair;
}

// Keep at most pairs_per_frame of the passing candidates: the lowest
// covisibility first, then the nearer partner.
void KeepLowestCovisibility(int pairs_per_frame,
                            std::vector<ScoredPair>* candidates) {
  std::vector<size_t> order;
  for (size_t k = 0; k < candidates->size(); ++k) {
    if ((*candidates)[k].selected) order.push_back(k);
  }
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return (*candidates)[a].covisibility < (*candidates)[b].covisibility;
  });
  for (size_t k = static_cast<size_t>(pairs_per_frame); k < order.size(); ++k) {
    (*candidates)[order[k]].selected = false;
  }
}

}  // namespace

std::vector<ScoredPair> ScorePosedPairs(
    int num_frames,
    const std::function<PosedView(int frame)>& load_view,
    const PairSelectionOptions& options) {
  options.Check();
  if (num_frames < 0) {
    throw std::invalid_argument("ScorePosedPairs: num_frames must be >= 0");
  }
  std::vector<ScoredPair> pairs;
  ViewWindow views(num_frames, load_view, options);
  for (int i = 0; i < num_frames; ++i) {
    views.DropBefore(i);
    const int last = std::min(num_frames - 1, i + options.window);
    views.EnsureLoaded(last);
    std::vector<ScoredPair> candidates(static_cast<size_t>(last - i));
    // Each candidate's score depends on its two views only.
    tbb::parallel_for(size_t{0}, candidates.size(), [&](size_t k) {
      const int j = i + 1 + static_cast<int>(k);
      candidates[k] = ScorePair(i, j, views.At(i), views.At(j), options);
    });
    KeepLowestCovisibility(options.pairs_per_frame, &candidates);
    pairs.insert(pairs.end(), candidates.begin(), candidates.end());
  }
  return pairs;
}

std::vector<ScoredPair> SelectPosedPairs(
    int num_frames,
    const std::function<PosedView(int frame)>& load_view,
    const PairSelectionOptions& options) {
  std::vector<ScoredPair> selected;
  for (const ScoredPair& pair :
       ScorePosedPairs(num_frames, load_view, options)) {
    if (pair.selected) selected.push_back(pair);
  }
  return selected;
}

}  // namespace panconvert
