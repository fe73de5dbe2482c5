#include "core/pair_selection.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <mutex>
#include <stdexcept>
#include <string>
#include <vector>

namespace panconvert {
namespace {

// A 64x48 pinhole facing a fronto-parallel wall at planar depth kWall; camera
// k sits at x = k * kStep (world x = camera x), so the wall point seen at
// column x0 in camera i is at column x0 - fx (j - i) kStep / kWall in camera
// j: a shift of 5.37 px per frame (never integral for gaps up to 10, so
// no projection lands exactly on the border, where rounding would decide).
constexpr int kWidth = 64;
constexpr int kHeight = 48;
constexpr double kFocal = 50.0;
constexpr double kWall = 2.0;
constexpr double kStep = 0.2148;

PinholeCamera Pinhole() {
  return PinholeCamera{kWidth, kHeight, kFocal, kFocal, 31.5, 23.5};
}

Rigid3d CameraAt(double x) {
  Rigid3d cam_from_world;
  cam_from_world.translation = Vector3d(-x, 0.0, 0.0);
  return cam_from_world;
}

PosedView WallView(int frame) {
  PosedView view;
  view.camera = Pinhole();
  view.cam_from_world = CameraAt(frame * kStep);
  view.depth = cv::Mat(kHeight, kWidth, CV_32FC1, cv::Scalar(kWall));
  view.kind = DepthKind::kPlanarZ;
  return view;
}

// Expected covisibility of the wall by counting sample columns directly:
// samples at x = offset + stride * c; seen when x - shift is in [0, W - 1].
double ExpectedWallCovisibility(int stride, double shift) {
  const int offset = stride / 2;
  int total = 0, seen = 0;
  for (int x = offset; x < kWidth; x += stride) {
    ++total;
    const double x1 = x - shift;
    if (x1 >= 0.0 && x1 <= kWidth - 1.0) ++seen;
  }
  return static_cast<double>(seen) / total;
}

// WallView that records which frames were loaded; views are loaded a batch
// at a time on several threads, hence the lock.
class RecordingWallLoader {
 public:
  PosedView operator()(int frame) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      loaded_.push_back(frame);
    }
    return WallView(frame);
  }
  // Each of frames 0 .. frames - 1 loaded exactly once, in any order.
  void ExpectEachFrameOnce(int frames) {
    std::lock_guard<std::mutex> lock(mutex_);
    std::vector<int> sorted = loaded_;
    std::sort(sorted.begin(), sorted.end());
    ASSERT_EQ(sorted.size(), static_cast<size_t>(frames));
    for (int k = 0; k < frames; ++k) EXPECT_EQ(sorted[k], k);
  }

 private:
  std::mutex mutex_;
  std::vector<int> loaded_;
};

TEST(PairSelection, SampleViewPicksTheGridPixels) {
  PosedView view = WallView(0);
  for (int y = 0; y < kHeight; ++y) {
    for (int x = 0; x < kWidth; ++x) view.depth.at<float>(y, x) = x + 100 * y;
  }
  view.depth.at<float>(4, 12) = std::numeric_limits<float>::quiet_NaN();
  const SampledView sampled = SampleView(view, 8);
  EXPECT_EQ(sampled.offset, 4);
  ASSERT_EQ(sampled.samples.cols, 8);  // x = 4, 12, ..., 60
  ASSERT_EQ(sampled.samples.rows, 6);  // y = 4, 12, ..., 44
  EXPECT_EQ(sampled.samples.at<float>(0, 0), 4 + 400);
  EXPECT_EQ(sampled.samples.at<float>(5, 7), 60 + 4400);
  EXPECT_EQ(sampled.samples.at<float>(0, 1), 0.0f) << "NaN becomes no depth";
  // Half-precision depth is accepted as stored.
  cv::Mat half;
  view.depth.convertTo(half, CV_16F);
  view.depth = half;
  EXPECT_EQ(SampleView(view, 8).samples.at<float>(1, 1), 12 + 1200);
  view.depth = cv::Mat(10, 10, CV_32FC1, cv::Scalar(1.0));
  EXPECT_THROW(SampleView(view, 8), std::invalid_argument);
  EXPECT_THROW(SampleView(WallView(0), 0), std::invalid_argument);
}

TEST(PairSelection, CovisibilityOfAShiftedWallMatchesTheCount) {
  for (const int stride : {1, 4, 8}) {
    const SampledView view0 = SampleView(WallView(0), stride);
    for (int j = 1; j <= 12; ++j) {
      const SampledView view1 = SampleView(WallView(j), stride);
      const double shift = kFocal * j * kStep / kWall;  // 5.37 j px
      EXPECT_DOUBLE_EQ(Covisibility(view0, view1, 0.05),
                       ExpectedWallCovisibility(stride, shift))
          << "stride " << stride << " frame " << j;
      // Backward: the wall moves the other way, same count by symmetry.
      EXPECT_DOUBLE_EQ(Covisibility(view1, view0, 0.05),
                       ExpectedWallCovisibility(stride, -shift));
    }
  }
}

TEST(PairSelection, DepthTestRejectsOccludedSamples) {
  // Target camera 1 frame to the right; an occluder at depth 1 covers the
  // left half of its image, so wall points that land there fail the test.
  PosedView target = WallView(1);
  target.depth.colRange(0, kWidth / 2).setTo(1.0);
  const SampledView view0 = SampleView(WallView(0), 1);
  const SampledView view1 = SampleView(target, 1);
  // Source column x lands at x1 = x - 5.37, whose test looks at columns
  // floor(x1) and floor(x1) + 1: it passes iff the second is wall (>= 32).
  int expected = 0;
  for (int x = 0; x < kWidth; ++x) {
    const double x1 = x - 5.37;
    expected += (x1 >= 0.0 && std::floor(x1) + 1 >= 32) ? 1 : 0;
  }
  EXPECT_DOUBLE_EQ(Covisibility(view0, view1, 0.05),
                   static_cast<double>(expected) / kWidth);
  // A tolerance wider than the occluder's gap (50 %) lets them through.
  EXPECT_DOUBLE_EQ(Covisibility(view0, view1, 1.5),
                   ExpectedWallCovisibility(1, 5.37));
  // No valid source sample: covisibility 0.
  PosedView empty = WallView(0);
  empty.depth.setTo(0.0);
  EXPECT_EQ(Covisibility(SampleView(empty, 1), view1, 0.05), 0.0);
}

// A window shorter than the sequence: views are loaded in several batches
// and dropped behind the window, and every candidate still gets its score.
TEST(PairSelection, ShortWindowLoadsEachViewOnceInBatches) {
  PairSelectionOptions options;
  options.sample_stride = 1;
  options.window = 3;
  options.pairs_per_frame = 100;
  const int frames = 20;
  RecordingWallLoader load;
  const std::vector<ScoredPair> scored =
      ScorePosedPairs(frames, std::ref(load), options);
  load.ExpectEachFrameOnce(frames);
  size_t next = 0;
  for (int i = 0; i < frames; ++i) {
    for (int j = i + 1; j <= std::min(frames - 1, i + 3); ++j, ++next) {
      ASSERT_LT(next, scored.size());
      EXPECT_EQ(scored[next].frame0, i);
      EXPECT_EQ(scored[next].frame1, j);
      EXPECT_DOUBLE_EQ(scored[next].covisibility,
                       (64.0 - std::ceil(5.37 * (j - i))) / 64.0);
    }
  }
  EXPECT_EQ(next, scored.size());
}

// Two unreadable views in one batch: the error of the first is reported,
// whichever thread fails first.
TEST(PairSelection, FirstFailingViewsErrorIsReported) {
  PairSelectionOptions options;
  options.sample_stride = 4;
  options.window = 4;
  for (int attempt = 0; attempt < 20; ++attempt) {
    try {
      ScorePosedPairs(
          10,
          [](int frame) {
            if (frame == 2 || frame == 3) {
              throw std::runtime_error("frame " + std::to_string(frame));
            }
            return WallView(frame);
          },
          options);
      FAIL() << "no error";
    } catch (const std::runtime_error& e) {
      EXPECT_STREQ(e.what(), "frame 2");
    }
  }
}

TEST(PairSelection, RotationAngle) {
  EXPECT_NEAR(RotationAngleDegrees(Matrix3d::Identity()), 0.0, 1e-12);
  const Matrix3d r =
      Eigen::AngleAxisd(0.3, Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  EXPECT_NEAR(RotationAngleDegrees(r), 0.3 * 180.0 / M_PI, 1e-9);
  const Matrix3d flip = Vector3d(1, -1, -1).asDiagonal();
  EXPECT_NEAR(RotationAngleDegrees(flip), 180.0, 1e-9);
}

TEST(PairSelection, SelectsWithinWindowRangeAndPerFrameCap) {
  // Stride 1: covisibility of frames i, j is (64 - ceil(5.37 |j - i|)) / 64,
  // so with [0.4, 0.95] gaps 1 (0.91), 2 (0.83), ... 7 (0.41) pass; 8 (0.33)
  // fails.
  PairSelectionOptions options;
  options.sample_stride = 1;
  options.window = 10;
  options.pairs_per_frame = 100;
  const int frames = 12;
  RecordingWallLoader load;
  const std::vector<ScoredPair> scored =
      ScorePosedPairs(frames, std::ref(load), options);
  load.ExpectEachFrameOnce(frames);  // the window cache
  size_t expected_candidates = 0;
  for (int i = 0; i < frames; ++i)
    expected_candidates += std::min(10, frames - 1 - i);
  ASSERT_EQ(scored.size(), expected_candidates);
  for (const ScoredPair& pair : scored) {
    const int gap = pair.frame1 - pair.frame0;
    ASSERT_GE(gap, 1);
    ASSERT_LE(gap, 10);
    const double expected = (64.0 - std::ceil(5.37 * gap)) / 64.0;
    EXPECT_DOUBLE_EQ(pair.covisibility, expected);
    EXPECT_NEAR(pair.baseline, gap * kStep, 1e-12);
    EXPECT_EQ(pair.selected, gap <= 7) << pair.frame0 << "," << pair.frame1;
  }

  // Two pairs per frame: the lowest passing covisibility (gaps 7 and 6, or
  // what remains near the end of the sequence).
  options.pairs_per_frame = 2;
  const std::vector<ScoredPair> capped =
      SelectPosedPairs(frames, WallView, options);
  for (int i = 0; i < frames; ++i) {
    std::vector<int> partners;
    for (const ScoredPair& pair : capped) {
      if (pair.frame0 == i) partners.push_back(pair.frame1);
    }
    const int max_gap = std::min(7, frames - 1 - i);
    std::vector<int> expected;
    for (int gap = max_gap; gap >= 1 && expected.size() < 2; --gap)
      expected.push_back(i + gap);
    EXPECT_EQ(partners.size(), expected.size()) << "frame " << i;
    std::sort(partners.begin(), partners.end());
    std::sort(expected.begin(), expected.end());
    EXPECT_EQ(partners, expected) << "frame " << i;
  }
  // Deterministic.
  const std::vector<ScoredPair> again =
      SelectPosedPairs(frames, WallView, options);
  ASSERT_EQ(again.size(), capped.size());
  for (size_t k = 0; k < again.size(); ++k) {
    EXPECT_EQ(again[k].frame0, capped[k].frame0);
    EXPECT_EQ(again[k].frame1, capped[k].frame1);
  }

  // Baseline gate: gaps below 3 (0.64 units) are never scored or kept.
  options.pairs_per_frame = 100;
  options.min_baseline = 0.5;
  for (const ScoredPair& pair : ScorePosedPairs(frames, WallView, options)) {
    const int gap = pair.frame1 - pair.frame0;
    EXPECT_EQ(pair.selected, gap >= 3 && gap <= 7);
    if (gap < 3) {
      EXPECT_EQ(pair.covisibility, 0.0);
    }
  }
  // Narrow window.
  options.min_baseline = 0.0;
  options.window = 2;
  EXPECT_EQ(SelectPosedPairs(frames, WallView, options).size(),
            static_cast<size_t>(11 + 10));
}

TEST(PairSelection, RotationGateAndBadOptions) {
  // Frame 1 yawed by 20 degrees about its centre: rejected at 10 degrees.
  auto load = [](int frame) {
    PosedView view = WallView(0);
    if (frame == 1) {
      view.cam_from_world.rotation =
          Eigen::AngleAxisd(20.0 * M_PI / 180.0, Vector3d::UnitY())
              .toRotationMatrix();
    }
    return view;
  };
  PairSelectionOptions options;
  options.max_covisibility = 1.0;
  options.min_covisibility = 0.0;
  const std::vector<ScoredPair> all = ScorePosedPairs(2, load, options);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_NEAR(all[0].rotation_degrees, 20.0, 1e-9);
  EXPECT_TRUE(all[0].selected);
  options.max_rotation_degrees = 10.0;
  EXPECT_TRUE(SelectPosedPairs(2, load, options).empty());
  EXPECT_TRUE(SelectPosedPairs(0, load, options).empty());
  EXPECT_TRUE(SelectPosedPairs(1, load, options).empty());

  PairSelectionOptions bad;
  bad.window = 0;
  EXPECT_THROW(bad.Check(), std::invalid_argument);
  bad = {};
  bad.min_covisibility = 0.9;
  bad.max_covisibility = 0.5;
  EXPECT_THROW(bad.Check(), std::invalid_argument);
  bad = {};
  bad.pairs_per_frame = 0;
  EXPECT_THROW(ScorePosedPairs(3, WallView, bad), std::invalid_argument);
  bad = {};
  bad.depth_tolerance = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(bad.Check(), std::invalid_argument);
}

}  // namespace
}  // namespace panconvert
