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
      Legacy({"flyingchairs",
              "FlyingChairs",
              kTrain,
              {kFlow},
              "data/NNNNN_img1.ppm, _img2.ppm, _flow.flo; "
              "FlyingChairs_train_val.txt split"},
             FlyingChairsReader()),
      &FlyingThings3DReader(),
      &MonkaaReader(),
      Legacy({"autoflow",
              "AutoFlow",
              kTrain,
              {kFlow},
              "static_40k_png_<k>_of_4/<sample>/im0.png, im1.png, forward.flo"},
             AutoFlowReader()),
      Legacy({"dynamic_replica",
              "Dynamic Replica",
              kTrain,
              {kFlow, kStereo, kPosed},
              "<split>/frame_annotations_<split>.jgz index; float16-in-PNG "
              "depth and flow (2W wide) with masks; PyTorch3D cameras"},
             DynamicReplicaReader()),
      &TartanAirReader(),
      Legacy({"kubric",
              "Kubric",
              kTrain,
              {kFlow, kPosed},
              "MOVi-style exported frames: rgba PNG, uint16 flow PNG with "
              "data_ranges.json, distance depth, Blender cameras"},
             KubricReader()),
      Legacy(
          {"cvo",
           "CVO",
           kTrain,
           {kFlow},
           "LMDB cvo_train/cvo_test.lmdb, pyarrow-legacy arrays read natively; "
           "adjacent + from-frame-0 flows, both directions; clean/final"},
          CvoReader()),
      Legacy({"vkitti2",
              "Virtual KITTI 2",
              kTrain,
              {kFlow, kStereo, kPosed},
              "SceneXX/<variation>/frames: rgb JPG, depth PNG (cm), flow PNG, "
              "intrinsic.txt, extrinsic.txt"},
             Vkitti2Reader()),
      &HypersimReader(),
      &MegaDepthReader(),
      Legacy({"crestereo",
              "CREStereo",
              kTrain,
              {kStereo},
              "<subset>/<uuid>_left.jpg, _right.jpg, _left.disp.png, "
              "_right.disp.png (uint16 / 32)"},
             CreStereoReader()),
      Legacy({"fallingthings",
              "FallingThings",
              kTrain,
              {kStereo},
              "<scene>/NNNNNN.left.jpg, .right.jpg, .left.depth.png, "
              "_camera_settings.json"},
             FallingThingsReader()),
      Legacy({"sintel",
              "MPI Sintel",
              kEval,
              {kFlow},
              "training/<clean|final>/<scene>/frame_NNNN.png, flow .flo, "
              "occlusions"},
             SintelReader()),
      Legacy({"kitti2012",
              "KITTI 2012",
              kEval,
              {kFlow, kStereo},
              "training/colored_0, flow_occ, disp_occ 16-bit PNG, "
              "calib/NNNNNN.txt (optional)"},
             Kitti2012Reader()),
      Legacy({"kitti2015",
              "KITTI 2015",
              kEval,
              {kFlow, kStereo},
              "training/image_2, flow_occ, disp_occ_0 16-bit PNG, "
              "calib_cam_to_cam/NNNNNN.txt (optional)"},
             Kitti2015Reader()),
      Legacy({"middlebury2014",
              "Middlebury 2014",
              kEval,
              {kStereo},
              "trainingQ/H/<scene>/im0.png, im1.png, disp0GT.pfm, "
              "mask0nocc.png, calib.txt"},
             Middlebury2014Reader()),
      &Eth3dReader(),
      Legacy(
          {"spring",
           "Spring",
           kEval,
           {kFlow, kStereo},
           "train/<scene>/frame_{left,right}, flow_{FW,BW}_<cam> .flo5, "
           "disp1_<cam> .dsp5 (GT at 2x, [::2, ::2]), cam_data/intrinsics.txt"},
          SpringReader()),
      Legacy({"booster",
              "Booster",
              kEval,
              {kStereo},
              "train/balanced/<scene>/camera_00|02/im<k>.png, disp_00.npy, "
              "disp_02.npy, mask_00.png, calib_00-02.xml"},
             BoosterReader()),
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
