#pragma once

// The synthetic FlyingThings3D and Monkaa trees and the generator's rig that
// sceneflow_test.cc (stereo and flow samples) and sceneflow_posed_test.cc
// (posed samples) both check against.

#include "readers/reader_test_util.h"
#include "readers/sceneflow.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

namespace panconvert::testing {

namespace fs = std::filesystem;

inline fs::path TempDir(const std::string& name) {
  return FreshTempDir("sceneflow_" + name);
}

inline bool Contains(const std::vector<std::string>& keys,
                     const std::string& key) {
  return std::find(keys.begin(), keys.end(), key) != keys.end();
}

// Flow and stereo samples of `root`; the posed tests ask for posed samples
// (which need pair selection) explicitly.
inline ReaderOptions Options(const fs::path& root) {
  ReaderOptions options;
  options.root = root;
  options.tasks = {TaskKind::kFlow, TaskKind::kStereo};
  return options;
}

// One synthetic FlyingThings3D tree and one Monkaa tree, 2 frames each (the
// generator's default is 3), made once per test binary: rendering at 960x540
// is the expensive part.
class SceneFlowSynth : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    things_ = new fs::path(TempDir("things_synth"));
    monkaa_ = new fs::path(TempDir("monkaa_synth"));
    const auto start = std::chrono::steady_clock::now();
    SynthOptions options;
    options.out = *things_;
    options.frames = 2;
    FlyingThings3DReader().Synth(options);
    const auto middle = std::chrono::steady_clock::now();
    options.out = *monkaa_;
    options.frames = 2;
    MonkaaReader().Synth(options);
    const auto end = std::chrono::steady_clock::now();
    std::printf(
        "synth: flyingthings3d 2 frames %.2f s, monkaa 2 frames %.2f s\n",
        std::chrono::duration<double>(middle - start).count(),
        std::chrono::duration<double>(end - middle).count());
  }
  static void TearDownTestSuite() {
    fs::remove_all(*things_);
    fs::remove_all(*monkaa_);
    delete things_;
    delete monkaa_;
  }
  static inline fs::path* things_ = nullptr;
  static inline fs::path* monkaa_ = nullptr;
};

// The rig and poses the generator used, rebuilt from its contract (fixed
// intrinsics, baseline 1, SynthTrajectory with pose i + 1 = shipped frame i).
inline StereoRig SynthRig(int pose_index) {
  const PinholeCamera camera = PinholeCamera::SquarePixels(kSceneFlowWidth,
                                                           kSceneFlowHeight,
                                                           kSceneFlowFocalPx,
                                                           kSceneFlowCx,
                                                           kSceneFlowCy);
  SynthTrajectoryOptions trajectory;
  trajectory.distance_scale = 3.0;
  trajectory.step = 1.3;
  trajectory.turn_degrees = 2.0;
  const std::vector<Rigid3d> poses = SynthTrajectory(0, 0, 4, trajectory);
  return StereoRig{camera, poses.at(pose_index), kSceneFlowBaseline};
}

}  // namespace panconvert::testing
