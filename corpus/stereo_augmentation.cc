#include "corpus/stereo_augmentation.h"

#include "core/random.h"
#include "formats/image.h"

#include <algorithm>
#include <cstdlib>
#include <string>

namespace panconvert {
namespace {

using json = nlohmann::json;

PinholeCamera CameraFromJson(const json& K, int width, int height) {
  PinholeCamera camera;
  camera.width = width;
  camera.height = height;
  camera.fx = K.at(0).at(0).get<double>();
  camera.cx = K.at(0).at(2).get<double>();
  camera.fy = K.at(1).at(1).get<double>();
  camera.cy = K.at(1).at(2).get<double>();
  return camera;
}

json CameraToJson(const PinholeCamera& c) {
  return {{c.fx, 0.0, c.cx}, {0.0, c.fy, c.cy}, {0.0, 0.0, 1.0}};
}

class AugmentedSource : public SampleSource {
 public:
  AugmentedSource(std::unique_ptr<SampleSource> source,
                  const StereoAugmentation& augmentation,
                  uint64_t seed)
      : source_(std::move(source)), augmentation_(augmentation), seed_(seed) {}

  size_t NumSamples() const override { return source_->NumSamples(); }
  PlannedSample Describe(size_t i) const override {
    return source_->Describe(i);
  }
  Sample Convert(size_t i) const override {
    Sample sample = source_->Convert(i);
    if (source_->Describe(i).task != TaskKind::kStereo) return sample;
    const AugmentationDraw draw = DrawAugmentation(augmentation_,
                                                   seed_,
                                                   sample.key,
                                                   sample.flow.flow.cols,
                                                   sample.flow.flow.rows);
    return AugmentStereoSample(sample, draw, seed_);
  }
  nlohmann::json ByteOptions() const override {
    json options = source_->ByteOptions();
    options["stereo_augmentation"] = augmentation_.ToJson();
    options["stereo_augmentation"]["seed"] = seed_;
    return options;
  }

 private:
  std::unique_ptr<SampleSource> source_;
  StereoAugmentation augmentation_;
  uint64_t seed_;
};

}  // namespace

nlohmann::json AugmentationDraw::ToJson() const {
  const CropWindow crop1 = ShiftWindowDown(crop0, dy);
  return {{"crop0", {crop0.left, crop0.top, crop0.width, crop0.height}},
          {"crop1", {crop1.left, crop1.top, crop1.width, crop1.height}},
          {"dy", dy},
          {"k", k},
          {"order", {"vertical_shift", "rotate90"}}};
}

AugmentationDraw DrawAugmentation(const StereoAugmentation& augmentation,
                                  uint64_t seed,
                                  std::string_view key,
                                  int width,
                                  int height) {
  SplitMix64 rng = SplitMix64::FromSeedAndKey(seed, key);
  AugmentationDraw draw;
  if (rng.Bernoulli(augmentation.shift_probability)) {
    draw.dy = static_cast<int>(
        rng.UniformInt(augmentation.dy_min, augmentation.dy_max));
  }
  if (rng.Bernoulli(augmentation.rotation_probability)) {
    draw.k = augmentation.rotation_k.at(
        rng.UniformIndex(augmentation.rotation_k.size()));
  }
  const int ch = std::min(augmentation.crop_height, height - std::abs(draw.dy));
  const int cw = std::min(augmentation.crop_width, width);
  if (ch < 8 || cw < 8) {
    throw SampleError(std::string(key) + ": a " + std::to_string(width) + "x" +
                      std::to_string(height) +
                      " image leaves no room for a crop with dy = " +
                      std::to_string(draw.dy));
  }
  draw.crop0.height = ch;
  draw.crop0.width = cw;
  draw.crop0.top = static_cast<int>(rng.UniformInt(
      std::max(0, -draw.dy), height - ch - std::max(0, draw.dy)));
  draw.crop0.left = static_cast<int>(rng.UniformInt(0, width - cw));
  return draw;
}

Sample AugmentStereoSample(const Sample& sample,
                           const AugmentationDraw& draw,
                           uint64_t seed) {
  const cv::Mat image0 = DecodeImage(sample.image0, sample.key + ".img0");
  const cv::Mat image1 = DecodeImage(sample.image1, sample.key + ".img1");
  if (image0.size() != image1.size() ||
      image0.size() != sample.flow.flow.size()) {
    throw SampleError(sample.key +
                      ": stereo augmentation needs images and flow of one "
                      "size");
  }
  AugmentedPair pair =
      VerticalShiftCrop(image0, image1, sample.flow, draw.crop0, draw.dy);
  if (draw.k != 0) pair = Rotate90(pair, draw.k);

  Sample out;
  out.key = sample.key;
  out.image0 = EncodePng(pair.image0);
  out.image1 = EncodePng(pair.image1);
  out.image0_ext = "png";
  out.image1_ext = "png";
  out.flow = pair.gt;
  out.meta = sample.meta;
  json& meta = out.meta;
  meta["size0"] = {pair.image0.cols, pair.image0.rows};
  meta["size1"] = {pair.image1.cols, pair.image1.rows};
  const CropWindow crop1 = ShiftWindowDown(draw.crop0, draw.dy);
  const int width = image0.cols, height = image0.rows;
  for (const auto& [field, crop] :
       {std::pair{"K0", draw.crop0}, std::pair{"K1", crop1}}) {
    if (!meta.contains(field)) continue;
    const PinholeCamera camera = CameraFromJson(meta[field], width, height);
    meta[field] =
        CameraToJson(RotatePinhole90(CropPinhole(camera, crop), draw.k));
  }
  if (meta.contains("T_10") && draw.k != 0) {
    Matrix4d m;
    for (int r = 0; r < 4; ++r) {
      for (int c = 0; c < 4; ++c)
        m(r, c) = meta["T_10"].at(r).at(c).get<double>();
    }
    const Matrix4d turned =
        RotateRelativePose90(Rigid3d::FromMatrix(m), draw.k).ToMatrix();
    json rows = json::array();
    for (int r = 0; r < 4; ++r) {
      rows.push_back({turned(r, 0), turned(r, 1), turned(r, 2), turned(r, 3)});
    }
    meta["T_10"] = rows;
  }
  // The reverse sample got its own crop, shift and turn: it is no longer
  // this sample's reverse on a common grid (forward-backward checks and
  // losses must not pair them).
  if (meta.contains("reverse_key")) {
    meta["reverse_key_before_augmentation"] = meta["reverse_key"];
    meta.erase("reverse_key");
  }
  json record = draw.ToJson();
  record["seed"] = seed;
  record["source_size"] = {width, height};
  meta["augmentation"] = record;
  return out;
}

std::unique_ptr<SampleSource> AugmentStereoSamples(
    std::unique_ptr<SampleSource> source,
    const StereoAugmentation& augmentation,
    uint64_t seed) {
  return std::make_unique<AugmentedSource>(
      std::move(source), augmentation, seed);
}

}  // namespace panconvert
