#pragma once

// `panconvert validate` / `show`: validation of shards by warping, per
// dataset (docs/validation.md). Reads shards through formats/shard_reader.h,
// checks samples with core/convention_check.h, measures forward-backward
// consistency of paired samples (KEY.json reverse_key) with core/warp.h, and
// aggregates per dataset: pass / fail / undecided counts, median ratios per
// alternative and a verdict naming the most likely convention error.

#include "core/convention_check.h"
#include "core/progress.h"
#include "formats/shard_reader.h"
#include "formats/shard_sample.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace panconvert {

// The samples of what a path names (ResolveShardTarget): one shard file, a
// dataset folder or every dataset of a corpus.
class ShardSamples {
 public:
  // Throws FileError when the path is none of these, a shard does not open
  // or a key appears twice.
  explicit ShardSamples(const std::filesystem::path& path);

  const ShardTarget& target() const { return target_; }
  // Keys in shard order.
  const std::vector<std::string>& keys() const { return keys_; }
  bool Contains(const std::string& key) const;
  // FileError for an unknown key, naming up to 5 nearest keys.
  Sample GetSample(const std::string& key) const;
  // KEY.json only (cheap for tar shards: one member is read).
  nlohmann::json GetMeta(const std::string& key) const;

 private:
  ShardTarget target_;
  std::vector<std::unique_ptr<ShardReader>> shards_;
  std::vector<std::string> keys_;
  std::map<std::string, const ShardReader*> reader_of_key_;
};

// The two images of a sample decoded (BGR or gray, 8 bit).
struct DecodedPair {
  cv::Mat image0;
  cv::Mat image1;
};
// Decodes img0/img1; FileError naming the key when they do not decode or
// img0 does not match the flow's size.
DecodedPair DecodeSampleImages(const Sample& sample);

// The matcher named by KEY.json "prediction" (written by `panconvert infer
// --out`): the sample's flow is that matcher's prediction. Empty when the
// flow is ground truth.
std::string PredictingMatcher(const nlohmann::json& meta);

struct ValidationOptions {
  // Samples checked per dataset, chosen at random with `seed` (0 = all).
  uint64_t samples_per_dataset = 0;
  uint64_t seed = 0;
  int threads = 0;  // 0 = all cores
  ConventionCheckOptions check;
  // A dataset fails when more than this fraction of its decided samples
  // fail (and at least one does).
  double max_fail_fraction = 0.05;
  // Forward-backward: consistent where |F(p) + B(p + F(p))| <=
  // fb_absolute_px + fb_relative * |F(p)|.
  double fb_absolute_px = 0.5;
  double fb_relative = 0.05;
  // Panels of the worst samples per dataset in the HTML report.
  int panels_per_dataset = 4;
  // After each checked sample (rejected = could not be decoded); returning
  // false stops the run (ProgressCancelled).
  ProgressCallback progress;

  std::string Check() const;
};

struct SampleValidation {
  std::string key;
  std::string dataset;
  std::string task;
  ConventionCheck check;     // maps released (empty) after aggregation
  std::string error;         // decode failure: the sample counts as fail
  std::string predicted_by;  // PredictingMatcher of its KEY.json
  // Forward-backward consistency with reverse_key, when both exist.
  std::string reverse_key;
  std::optional<double> fb_consistent_fraction;
  int64_t fb_pixels = 0;
  // Lowest ratio over tested alternatives (how close the best wrong
  // convention comes); NaN when none was tested.
  double min_ratio = 0.0;
};

struct DatasetValidation {
  std::string name;
  uint64_t samples = 0;  // in the shards
  uint64_t checked = 0;
  uint64_t passed = 0;
  uint64_t failed = 0;
  uint64_t undecided = 0;
  uint64_t errors = 0;  // samples that did not decode (counted as failed)
  // Alternative id -> median ratio over samples where it was measured.
  std::map<std::string, double> median_ratios;
  // Alternative id -> failing samples it was the most likely error of.
  std::map<std::string, uint64_t> named_failures;
  Verdict verdict = Verdict::kUndecided;
  std::string verdict_text;  // e.g. "u sign flipped in 97 % of failing samples"
  uint64_t fb_pairs = 0;
  double fb_consistent_fraction = 0.0;  // mean over pairs
  std::vector<std::string> worst_keys;  // lowest min_ratio first
};

struct ValidationReport {
  std::filesystem::path path;
  ShardTargetKind target_kind = ShardTargetKind::kDataset;
  std::vector<DatasetValidation> datasets;
  std::vector<SampleValidation> samples;
  double seconds = 0.0;
  ValidationOptions options;

  bool any_failed() const;
  // The matchers whose predictions were checked (sorted), empty for ground
  // truth; predicted_samples() of samples().size() samples were predictions.
  std::vector<std::string> PredictionMatchers() const;
  uint64_t predicted_samples() const;
  // "ground truth", "predicted" or "mixed" (some of each).
  std::string FlowSource() const;
  nlohmann::json ToJson() const;
  // A table per dataset, human-readable.
  std::string Text() const;
  // One line per dataset and a total (`validate CORPUS`).
  std::string Summary() const;
};

// Validates the shards at `path`. Throws FileError when the shards cannot be
// opened; a sample that cannot be decoded is reported (error) and counted as
// failed. std::invalid_argument on bad options.
ValidationReport ValidateShards(const std::filesystem::path& path,
                                const ValidationOptions& options);

// Writes DIR/index.html (a table per dataset, the worst samples with their
// panels) and DIR/panels/KEY.png. Throws IoError naming the file on failure.
void WriteValidationReport(const ValidationReport& report,
                           const ShardSamples& samples,
                           const std::filesystem::path& dir);

}  // namespace panconvert
