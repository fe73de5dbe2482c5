#include "readers/registry.h"

#include "readers/autoflow.h"
#include "readers/booster.h"
#include "readers/crestereo.h"
#include "readers/cvo.h"
#include "readers/dynamic_replica.h"
#include "readers/eth3d.h"
#include "readers/fallingthings.h"
#include "readers/flyingchairs.h"
#include "readers/hypersim.h"
#include "readers/kitti.h"
#include "readers/kubric.h"
#include "readers/legacy_reader.h"
#include "readers/megadepth.h"
#include "readers/middlebury2014.h"
#include "readers/sceneflow.h"
#include "readers/sintel.h"
#include "readers/spring.h"
#include "readers/tartanair.h"
#include "readers/vkitti2.h"

#include <stdexcept>
#include <string>

namespace panconvert {
namespace {

using enum TaskKind;
constexpr auto kTrain = DatasetRole::kTraining;
constexpr auto kEval = DatasetRole::kEvaluation;

// What the registry still states for a reader not yet written as an
// EntryReader (readers/legacy_reader.h).
struct LegacyFacts {
  std::string_view name;
  std::string_view display_name;
  DatasetRole role;
  std::vector<TaskKind> tasks;
  std::string_view layout;
};

const Reader* Legacy(const LegacyFacts& facts, const DatasetReader& reader) {
  ReaderSpec spec;
  spec.name = facts.name;
  spec.display_name = facts.display_name;
  spec.role = facts.role;
  spec.tasks = reader.tasks.empty() ? facts.tasks : reader.tasks;
  spec.layout = facts.layout;
  spec.docs = reader.docs;
  spec.splits = reader.splits;
  spec.passes = reader.passes;
  spec.cameras = reader.cameras;
  spec.exclusion_file = reader.exclusion_file;
  spec.split_file = reader.split_file;
  spec.synth = reader.synth;
  return new LegacyReader(std::move(spec), reader);
}

// Every reader, training sets first in the order of the paper's table, then
// the evaluation sets: one line each.
const std::vector<const Reader*>& Registry() {
  static const std::vector<const Reader*> readers = {
      &FlyingChairsReader(),
      Legacy({"flyingthings3d",
              "FlyingThings3D",
              kTrain,
              {kFlow, kStereo, kPosed},
              "SceneFlow frames_cleanpass/finalpass PNG, optical_flow and "
              "disparity PFM, camera_data.txt"},
             FlyingThings3DReader()),
      Legacy({"monkaa",
              "Monkaa",
              kTrain,
              {kFlow, kStereo, kPosed},
              "SceneFlow layout per scene: frames, optical_flow and disparity "
              "PFM, camera_data.txt"},
             MonkaaReader()),
      &AutoFlowReader(),
      &DynamicReplicaReader(),
      Legacy({"tartanair",
              "TartanAir",
              kTrain,
              {kFlow, kStereo, kPosed},
              "<env>/<Easy|Hard>/PNNN: image_left/right PNG, depth_left/right "
              ".npy (m), flow .npy + mask (left camera), pose_*.txt (c2w NED)"},
             TartanAirReader()),
      &KubricReader(),
      &CvoReader(),
      &Vkitti2Reader(),
      &HypersimReader(),
      &MegaDepthReader(),
      &CreStereoReader(),
      &FallingThingsReader(),
      &SintelReader(),
      &Kitti2012Reader(),
      &Kitti2015Reader(),
      &Middlebury2014Reader(),
      &Eth3dReader(),
      &SpringReader(),
      &BoosterReader(),
  };
  return readers;
}

}  // namespace

std::span<const Reader* const> Readers() { return Registry(); }

const Reader* FindReader(std::string_view name) {
  for (const Reader* reader : Registry()) {
    if (reader->name() == name) return reader;
  }
  return nullptr;
}

const Reader& GetReader(std::string_view name) {
  if (const Reader* reader = FindReader(name)) return *reader;
  std::string known;
  for (const Reader* reader : Registry()) {
    known += known.empty() ? "" : ", ";
    known += reader->name();
  }
  throw std::invalid_argument("unknown dataset '" + std::string(name) +
                              "'; known: " + known);
}

}  // namespace panconvert
