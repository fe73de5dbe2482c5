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
#include "readers/megadepth.h"
#include "readers/middlebury2014.h"
#include "readers/reader.h"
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
constexpr auto kPlanned = ReaderStatus::kPlanned;

// The one list. Native layouts: ../shared/docs/datasets.md and docs/datasets/.
std::vector<DatasetInfo> DeclaredDatasets() {
  return {
      {"flyingchairs",
       "FlyingChairs",
       kTrain,
       {kFlow},
       "data/NNNNN_img1.ppm, _img2.ppm, _flow.flo; FlyingChairs_train_val.txt "
       "split",
       kPlanned,
       "issue 6"},
      {"flyingthings3d",
       "FlyingThings3D",
       kTrain,
       {kFlow, kStereo, kPosed},
       "SceneFlow frames_cleanpass/finalpass PNG, optical_flow and disparity "
       "PFM, camera_data.txt",
       kPlanned,
       "issue 6"},
      {"monkaa",
       "Monkaa",
       kTrain,
       {kFlow, kStereo, kPosed},
       "SceneFlow layout per scene: frames, optical_flow and disparity PFM, "
       "camera_data.txt",
       kPlanned,
       "issue 6"},
      {"autoflow",
       "AutoFlow",
       kTrain,
       {kFlow},
       "static_40k_png_<k>_of_4/<sample>/im0.png, im1.png, forward.flo",
       kPlanned,
       "issue 8"},
      {"dynamic_replica",
       "Dynamic Replica",
       kTrain,
       {kFlow, kStereo, kPosed},
       "<split>/frame_annotations_<split>.jgz index; float16-in-PNG depth "
       "and flow (2W wide) with masks; PyTorch3D cameras",
       kPlanned,
       "issue 8"},
      {"tartanair",
       "TartanAir",
       kTrain,
       {kFlow, kStereo, kPosed},
       "<env>/<Easy|Hard>/PNNN: image_left/right PNG, depth_left/right .npy "
       "(m), flow .npy + mask (left camera), pose_*.txt (c2w NED)",
       kPlanned,
       "issue 6"},
      {"kubric",
       "Kubric",
       kTrain,
       {kFlow, kPosed},
       "MOVi-style exported frames: rgba PNG, uint16 flow PNG with "
       "data_ranges.json, distance depth, Blender cameras",
       kPlanned,
       "issue 8"},
      {"cvo",
       "CVO",
       kTrain,
       {kFlow},
       "LMDB cvo_train/cvo_test.lmdb, pyarrow-legacy arrays read natively; "
       "adjacent + from-frame-0 flows, both directions; clean/final",
       kPlanned,
       "issue 8"},
      {"vkitti2",
       "Virtual KITTI 2",
       kTrain,
       {kFlow, kStereo, kPosed},
       "SceneXX/<variation>/frames: rgb JPG, depth PNG (cm), flow PNG, "
       "intrinsic.txt, extrinsic.txt",
       kPlanned,
       "issue 6"},
      {"hypersim",
       "Hypersim",
       kTrain,
       {kPosed},
       "ai_VVV_NNN: distance depth HDF5 (float16), keyframe poses HDF5, "
       "per-scene M_cam_from_uv, tonemap JPG",
       kPlanned,
       "issue 7"},
      {"megadepth",
       "MegaDepth",
       kTrain,
       {kPosed},
       "Undistorted_SfM COLMAP model (bin/txt), dense0 depth .h5, JPEG; "
       "D2-Net SfM-overlap pairs",
       kPlanned,
       "issue 7"},
      {"crestereo",
       "CREStereo",
       kTrain,
       {kStereo},
       "<subset>/<uuid>_left.jpg, _right.jpg, _left.disp.png, "
       "_right.disp.png (uint16 / 32)",
       kPlanned,
       "issue 6"},
      {"fallingthings",
       "FallingThings",
       kTrain,
       {kStereo},
       "<scene>/NNNNNN.left.jpg, .right.jpg, .left.depth.png, "
       "_camera_settings.json",
       kPlanned,
       "issue 6"},
      {"sintel",
       "MPI Sintel",
       kEval,
       {kFlow},
       "training/<clean|final>/<scene>/frame_NNNN.png, flow .flo, occlusions",
       kPlanned,
       "issue 10"},
      {"kitti2012",
       "KITTI 2012",
       kEval,
       {kFlow, kStereo},
       "training/colored_0, flow_occ, disp_occ 16-bit PNG, calib/NNNNNN.txt "
       "(optional)",
       kPlanned,
       "issue 10"},
      {"kitti2015",
       "KITTI 2015",
       kEval,
       {kFlow, kStereo},
       "training/image_2, flow_occ, disp_occ_0 16-bit PNG, "
       "calib_cam_to_cam/NNNNNN.txt (optional)",
       kPlanned,
       "issue 10"},
      {"middlebury2014",
       "Middlebury 2014",
       kEval,
       {kStereo},
       "trainingQ/H/<scene>/im0.png, im1.png, disp0GT.pfm, mask0nocc.png, "
       "calib.txt",
       kPlanned,
       "issue 10"},
      {"eth3d",
       "ETH3D two-view",
       kEval,
       {kStereo},
       "two_view_training/<scene>/im0.png, im1.png, disp0GT.pfm, mask0nocc.png",
       kPlanned,
       "issue 10"},
      {"spring",
       "Spring",
       kEval,
       {kFlow, kStereo},
       "train/<scene>/frame_{left,right}, flow_{FW,BW}_<cam> .flo5, "
       "disp1_<cam> .dsp5 (GT at 2x, [::2, ::2]), cam_data/intrinsics.txt",
       kPlanned,
       "issue 10"},
      {"booster",
       "Booster",
       kEval,
       {kStereo},
       "train/balanced/<scene>/camera_00|02/im<k>.png, disp_00.npy, "
       "disp_02.npy, mask_00.png, calib_00-02.xml",
       kPlanned,
       "issue 10"},
  };
}

// The readers that exist, by registry name: the one place a new reader is
// attached (its DatasetInfo above becomes kAvailable).
std::vector<DatasetInfo> AttachReaders(std::vector<DatasetInfo> registry) {
  const std::pair<std::string_view, const DatasetReader*> readers[] = {
      {"flyingchairs", &FlyingChairsReader()},
      {"flyingthings3d", &FlyingThings3DReader()},
      {"monkaa", &MonkaaReader()},
      {"tartanair", &TartanAirReader()},
      {"vkitti2", &Vkitti2Reader()},
      {"hypersim", &HypersimReader()},
      {"megadepth", &MegaDepthReader()},
      {"crestereo", &CreStereoReader()},
      {"fallingthings", &FallingThingsReader()},
      {"autoflow", &AutoFlowReader()},
      {"dynamic_replica", &DynamicReplicaReader()},
      {"kubric", &KubricReader()},
      {"cvo", &CvoReader()},
      {"sintel", &SintelReader()},
      {"kitti2012", &Kitti2012Reader()},
      {"kitti2015", &Kitti2015Reader()},
      {"middlebury2014", &Middlebury2014Reader()},
      {"eth3d", &Eth3dReader()},
      {"spring", &SpringReader()},
      {"booster", &BoosterReader()},
  };
  for (const auto& [name, reader] : readers) {
    if (reader->open == nullptr) continue;  // declared, not written yet
    for (DatasetInfo& info : registry) {
      if (info.name != name) continue;
      info.reader = reader;
      info.status = ReaderStatus::kAvailable;
      info.planned_in = {};
    }
  }
  return registry;
}

const std::vector<DatasetInfo>& Registry() {
  static const std::vector<DatasetInfo> registry =
      AttachReaders(DeclaredDatasets());
  return registry;
}

}  // namespace

std::span<const DatasetInfo> Datasets() { return Registry(); }

const DatasetInfo* FindDataset(std::string_view name) {
  for (const DatasetInfo& info : Registry()) {
    if (info.name == name) return &info;
  }
  return nullptr;
}

const DatasetInfo& GetDataset(std::string_view name) {
  if (const DatasetInfo* info = FindDataset(name)) return *info;
  std::string known;
  for (const DatasetInfo& info : Registry()) {
    known += known.empty() ? "" : ", ";
    known += info.name;
  }
  throw std::invalid_argument("unknown dataset '" + std::string(name) +
                              "'; known: " + known);
}

}  // namespace panconvert
