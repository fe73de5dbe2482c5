#include "readers/sintel.h"

#include "formats/file_error.h"
#include "formats/flo.h"
#include "formats/image.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

constexpr std::string_view kDataset = "sintel";
constexpr std::string_view kValidRule =
    "flo value known (|u|, |v| <= 1e9, not NaN) and |u|, |v| < flow_bound_px, "
    "minus training/invalid/ mask pixels != 0 where shipped; occluded pixels "
    "stay valid (see occluded_pixels)";

const std::vector<std::string_view>& Passes() {
  static const std::vector<std::string_view> passes = {"clean", "final"};
  return passes;
}
const std::vector<std::string_view>& Splits() {
  static const std::vector<std::string_view> splits = {"training"};
  return splits;
}

// "frame_0007.flo" -> 7; -1 for any other name.
int FrameNumber(const std::string& name, std::string_view extension) {
  constexpr std::string_view kPrefix = "frame_";
  if (name.size() != kPrefix.size() + 4 + extension.size()) return -1;
  if (name.compare(0, kPrefix.size(), kPrefix) != 0) return -1;
  if (name.compare(kPrefix.size() + 4, extension.size(), extension) != 0) {
    return -1;
  }
  int number = 0;
  for (size_t i = kPrefix.size(); i < kPrefix.size() + 4; ++i) {
    if (!std::isdigit(static_cast<unsigned char>(name[i]))) return -1;
    number = number * 10 + (name[i] - '0');
  }
  return number;
}

std::string FrameName(int number, std::string_view extension) {
  char text[32];
  std::snprintf(text, sizeof(text), "frame_%04d", number);
  return std::string(text) + std::string(extension);
}

struct SintelEntry {
  PlannedSample planned;
  SourcePath image0, image1, flow, occlusions, invalid;  // invalid may be empty
  std::string scene;
  int frame = 0;
};

class SintelSource : public EntrySampleSource<SintelEntry> {
 public:
  SintelSource(std::vector<SintelEntry> entries,
               nlohmann::json byte_options,
               std::string pass)
      : EntrySampleSource(std::move(entries), std::move(byte_options)),
        pass_(std::move(pass)) {}

 protected:
  Sample ConvertEntry(const SintelEntry& entry) const override {
    FlowField field = ReadFlo(entry.flow);
    const cv::Size size = field.flow.size();
    if (!entry.invalid.empty()) {
      const cv::Mat invalid = ReadImage(entry.invalid, cv::IMREAD_GRAYSCALE);
      CheckSameSize(invalid.size(), size, entry.planned.key + " invalid mask");
      field.valid.setTo(0, invalid != 0);
    }
    FinalizeFlowField(field);
    int64_t occluded = -1;
    if (!entry.occlusions.empty()) {
      const cv::Mat occlusions =
          ReadImage(entry.occlusions, cv::IMREAD_GRAYSCALE);
      CheckSameSize(
          occlusions.size(), size, entry.planned.key + " occlusion mask");
      occluded = cv::countNonZero(occlusions);
    }
    SampleImage image0 = ReadSampleImage(entry.image0);
    SampleImage image1 = ReadSampleImage(entry.image1);
    CheckSameSize(image0.size, size, entry.planned.key + " img0");
    CheckSameSize(image1.size, size, entry.planned.key + " img1");

    Sample sample;
    sample.key = entry.planned.key;
    sample.image0 = std::move(image0.bytes);
    sample.image1 = std::move(image1.bytes);
    sample.image0_ext = image0.ext;
    sample.image1_ext = image1.ext;
    sample.flow = std::move(field);
    sample.meta = BaseSampleMeta(
        entry.planned, "training", "", image0.size, image1.size, kValidRule);
    sample.meta["role"] = "evaluation";
    sample.meta["pass"] = pass_;
    sample.meta["scene"] = entry.scene;
    sample.meta["frames"] = {entry.frame, entry.frame + 1};
    sample.meta["camera"] = "mono";
    sample.meta["camera_model"] = "pinhole";
    sample.meta["invalid_mask"] = !entry.invalid.empty();
    if (occluded >= 0) sample.meta["occluded_pixels"] = occluded;
    return sample;
  }

 private:
  std::string pass_;
};

std::unique_ptr<SampleSource> OpenSintel(const ReaderOptions& options) {
  CheckDatasetRoot(options.root, kDataset);
  if (options.tasks.count(TaskKind::kPosed) > 0) {
    throw std::invalid_argument(
        "posed pairs for sintel come with pair selection (issue 7); use "
        "--tasks flow");
  }
  if (options.tasks.count(TaskKind::kStereo) > 0) {
    throw std::invalid_argument(
        "sintel: the stereo add-on (training/clean_left, disparities/) is not "
        "read; use --tasks flow");
  }
  CheckChoice(kDataset, "split", options.split, Splits());
  CheckChoice(kDataset, "pass", options.pass, Passes());
  CheckChoice(kDataset, "camera", options.camera, {});
  const std::string pass = options.pass.empty() ? "clean" : options.pass;
  const fs::path training = options.root / "training";
  const fs::path flow_root = training / "flow";
  if (!IsDirectory(flow_root)) {
    throw FileError(options.root,
                    "holds no training/flow/ folder (MPI Sintel layout: "
                    "training/flow/<scene>/frame_NNNN.flo)");
  }
  std::vector<SintelEntry> entries;
  for (const fs::path& scene_dir : ListDirectory(flow_root)) {
    if (!IsDirectory(scene_dir)) continue;
    const std::string scene = scene_dir.filename().string();
    const fs::path invalid_dir = training / "invalid" / scene;
    const fs::path occlusion_dir = training / "occlusions" / scene;
    const bool has_invalid = IsDirectory(invalid_dir);
    const bool has_occlusions = IsDirectory(occlusion_dir);
    for (const fs::path& flo :
         ListDirectory(scene_dir, [](const std::string& name) {
           return FrameNumber(name, ".flo") >= 0;
         })) {
      const int frame = FrameNumber(flo.filename().string(), ".flo");
      SintelEntry entry;
      entry.scene = scene;
      entry.frame = frame;
      entry.flow = flo;
      const fs::path images = training / pass / scene;
      entry.image0 = images / FrameName(frame, ".png");
      entry.image1 = images / FrameName(frame + 1, ".png");
      // A scene folder of the mask is shipped whole: a missing mask file in
      // it is a FileError at conversion, not a silently unmasked sample.
      if (has_invalid) entry.invalid = invalid_dir / FrameName(frame, ".png");
      if (has_occlusions) {
        entry.occlusions = occlusion_dir / FrameName(frame, ".png");
      }
      char frames[32];
      std::snprintf(frames, sizeof(frames), "%04d_%04d", frame, frame + 1);
      entry.planned.key = MakeSampleKey(std::string(kDataset) + "_" + pass +
                                        "_" + scene + "_" + frames);
      entry.planned.dataset = std::string(kDataset);
      entry.planned.task = TaskKind::kFlow;
      entry.planned.source_paths = {RelativeToRoot(options.root, entry.image0),
                                    RelativeToRoot(options.root, entry.image1),
                                    RelativeToRoot(options.root, entry.flow)};
      if (has_occlusions) {
        entry.planned.source_paths.push_back(
            RelativeToRoot(options.root, entry.occlusions));
      }
      if (has_invalid) {
        entry.planned.source_paths.push_back(
            RelativeToRoot(options.root, entry.invalid));
      }
      // Two ~0.5 MB PNGs + float32 flow + mask of 1024x436.
      entry.planned.estimated_bytes = 1000000 + 1024ull * 436 * 9;
      entries.push_back(std::move(entry));
    }
  }
  if (entries.empty()) {
    throw FileError(flow_root,
                    "holds no <scene>/frame_NNNN.flo (MPI Sintel layout)");
  }
  ApplyLimit(entries, options.limit);
  nlohmann::json byte_options = {
      {"tasks", {"flow"}},
      {"split", "training"},
      {"pass", pass},
      {"limit", options.limit},
  };
  return std::make_unique<SintelSource>(
      std::move(entries), std::move(byte_options), pass);
}

void CreateFolder(const fs::path& dir) {
  std::error_code error;
  fs::create_directories(dir, error);
  if (error) throw FileError(dir, "cannot create folder: " + error.message());
}

// Training scene names of the real dataset, used in order by synth.
constexpr const char* kScenes[] = {
    "alley_1", "ambush_2", "bamboo_1", "cave_2", "market_2", "temple_2"};

void SynthSintel(const SynthOptions& options) {
  if (options.out.empty()) {
    throw std::invalid_argument("synth sintel: --out is required");
  }
  if (options.sequences < 1 || options.frames < 2 || options.sequences > 6) {
    throw std::invalid_argument(
        "synth sintel needs 1..6 sequences and frames >= 2");
  }
  // Sintel's frames are 1024x436; its focal length varies per shot (about
  // 1120 px in many .cam files), which the flow reader does not rely on.
  PinholeCamera camera;
  camera.width = 1024;
  camera.height = 436;
  camera.fx = camera.fy = 1120.0;
  camera.cx = 511.5;
  camera.cy = 217.5;
  const Scene scene = MakeSynthScene(options.seed);
  const fs::path training = options.out / "training";
  SynthFrames frames_written(options,
                             static_cast<uint64_t>(options.sequences) *
                                 static_cast<uint64_t>(options.frames));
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

}  // namespace

const DatasetReader& SintelReader() {
  static const DatasetReader reader{&OpenSintel,
                                    &SynthSintel,
                                    Splits(),
                                    Passes(),
                                    {},
                                    "docs/datasets/sintel.md",
                                    {TaskKind::kFlow}};
  return reader;
}

}  // namespace panconvert
