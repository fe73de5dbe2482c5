#include "evaluate/validation.h"

#include "core/text.h"
#include "core/warp.h"
#include "evaluate/panel.h"
#include "evaluate/report_fields.h"
#include "formats/binary_io.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/tar.h"
#include "formats/text_util.h"

#include <opencv2/imgcodecs.hpp>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <sstream>
#include <stdexcept>

namespace panconvert {
namespace fs = std::filesystem;
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// FNV-1a 64 of (seed, key): the per-sample random order of --sample,
// identical on every platform.
uint64_t SampleHash(uint64_t seed, const std::string& key) {
  uint64_t h = 1469598103934665603ull;
  const auto mix = [&h](uint8_t byte) {
    h ^= byte;
    h *= 1099511628211ull;
  };
  for (int i = 0; i < 8; ++i) mix(static_cast<uint8_t>(seed >> (8 * i)));
  for (const char c : key) mix(static_cast<uint8_t>(c));
  return h;
}

double Median(std::vector<double> values) {
  if (values.empty()) return kNaN;
  const size_t mid = values.size() / 2;
  std::nth_element(
      values.begin(), values.begin() + static_cast<long>(mid), values.end());
  return values[mid];
}

std::string Format(const char* format, double value) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), format, value);
  return buffer;
}

// Fraction of F's valid pixels, landing in view on a valid pixel of B, whose
// forward-backward error is within the tolerance.
void ForwardBackward(const FlowField& forward,
                     const FlowField& backward,
                     const ValidationOptions& options,
                     SampleValidation* out) {
  const ForwardBackwardResult fb =
      ForwardBackwardError(forward.flow, backward.flow);
  int64_t pixels = 0, consistent = 0;
  for (int y = 0; y < forward.flow.rows; ++y) {
    const cv::Vec2f* f = forward.flow.ptr<cv::Vec2f>(y);
    const uint8_t* v = forward.valid.ptr<uint8_t>(y);
    const float* e = fb.error.ptr<float>(y);
    const uint8_t* in = fb.in_view.ptr<uint8_t>(y);
    for (int x = 0; x < forward.flow.cols; ++x) {
      if (v[x] == 0 || in[x] == 0) continue;
      const int x1 = static_cast<int>(std::lround(x + f[x][0]));
      const int y1 = static_cast<int>(std::lround(y + f[x][1]));
      if (x1 < 0 || y1 < 0 || x1 >= backward.flow.cols ||
          y1 >= backward.flow.rows || backward.valid.at<uint8_t>(y1, x1) == 0)
        continue;
      ++pixels;
      const double magnitude = std::hypot(f[x][0], f[x][1]);
      if (e[x] <= options.fb_absolute_px + options.fb_relative * magnitude)
        ++consistent;
    }
  }
  out->fb_pixels = pixels;
  if (pixels > 0)
    out->fb_consistent_fraction =
        static_cast<double>(consistent) / static_cast<double>(pixels);
}

SampleValidation ValidateOne(const ShardSamples& store,
                             const std::string& key,
                             const ValidationOptions& options) {
  SampleValidation result;
  result.key = key;
  result.min_ratio = kNaN;
  try {
    const Sample sample = store.GetSample(key);
    result.dataset = StringField(sample.meta, "dataset", "unknown");
    result.task = StringField(sample.meta, "task", "");
    result.predicted_by = PredictingMatcher(sample.meta);
    const DecodedPair images = DecodeSampleImages(sample);
    result.check = CheckConventions(
        images.image0, images.image1, sample.flow, options.check);
    result.check.error_map.release();
    result.check.warped_gray.release();
    for (const AlternativeResult& r : result.check.alternatives) {
      if (r.tested &&
          (std::isnan(result.min_ratio) || r.ratio < result.min_ratio))
        result.min_ratio = r.ratio;
    }
    result.reverse_key = StringField(sample.meta, "reverse_key", "");
    if (!result.reverse_key.empty() && store.Contains(result.reverse_key)) {
      const Sample reverse = store.GetSample(result.reverse_key);
      ForwardBackward(sample.flow, reverse.flow, options, &result);
    }
  } catch (const FileError& e) {
    result.error = e.what();
    result.check.verdict = Verdict::kFail;
    result.check.reason = "unreadable sample";
  }
  return result;
}

// Counts the verdicts, the named failures and the forward-backward pairs of
// `rows`, and the median ratio of each tested alternative.
void CountVerdicts(const std::vector<const SampleValidation*>& rows,
                   DatasetValidation& d) {
  std::map<std::string, std::vector<double>> ratios;
  double fb_sum = 0.0;
  for (const SampleValidation* s : rows) {
    if (!s->error.empty()) ++d.errors;
    switch (s->check.verdict) {
      case Verdict::kPass:
        ++d.passed;
        break;
      case Verdict::kFail:
        ++d.failed;
        break;
      case Verdict::kUndecided:
        ++d.undecided;
        break;
    }
    if (s->check.verdict == Verdict::kFail) {
      const std::string id =
          s->check.most_likely
              ? std::string(AlternativeId(*s->check.most_likely))
              : std::string("unreadable");
      ++d.named_failures[id];
    }
    for (const AlternativeResult& r : s->check.alternatives) {
      if (r.tested)
        ratios[std::string(AlternativeId(r.alternative))].push_back(r.ratio);
    }
    if (s->fb_consistent_fraction) {
      ++d.fb_pairs;
      fb_sum += *s->fb_consistent_fraction;
    }
  }
  for (auto& [id, values] : ratios) d.median_ratios[id] = Median(values);
  if (d.fb_pairs > 0) d.fb_consistent_fraction = fb_sum / d.fb_pairs;
}

// The dataset's verdict from its counts: fail when more than
// max_fail_fraction of the decided samples fail (naming the most frequent
// alternative), pass when some pass, else undecided.
void DecideVerdict(const std::vector<const SampleValidation*>& rows,
                   const ValidationOptions& options,
                   DatasetValidation& d) {
  const uint64_t decided = d.passed + d.failed;
  if (d.failed > 0 &&
      static_cast<double>(d.failed) >
          options.max_fail_fraction * static_cast<double>(decided)) {
    d.verdict = Verdict::kFail;
    const auto top = std::max_element(
        d.named_failures.begin(),
        d.named_failures.end(),
        [](const auto& a, const auto& b) { return a.second < b.second; });
    std::string what = top->first;
    for (const Alternative a : kAllAlternatives)
      if (AlternativeId(a) == top->first) what = AlternativeName(a);
    d.verdict_text = what + " in " +
                     Format("%.0f",
                            100.0 * static_cast<double>(top->second) /
                                static_cast<double>(d.failed)) +
                     " % of failing samples (" + std::to_string(d.failed) +
                     " of " + std::to_string(d.checked) + " fail)";
  } else if (d.passed > 0) {
    d.verdict = Verdict::kPass;
    const bool predicted =
        std::any_of(rows.begin(), rows.end(), [](const SampleValidation* s) {
          return !s->predicted_by.empty();
        });
    d.verdict_text =
        std::string(predicted ? "the predicted flow" : "ground truth") +
        " clearly beats the alternatives (" + std::to_string(d.passed) +
        " of " + std::to_string(d.checked) + " pass)";
  } else {
    d.verdict = Verdict::kUndecided;
    d.verdict_text = "no sample could decide (small flow or few pixels)";
  }
}

// The keys of the `n` worst samples: unreadable first, then by the smallest
// ratio (undecided ones last), ties in their order.
std::vector<std::string> WorstKeys(
    const std::vector<const SampleValidation*>& rows, int n) {
  std::vector<const SampleValidation*> sorted = rows;
  std::stable_sort(sorted.begin(),
                   sorted.end(),
                   [](const SampleValidation* a, const SampleValidation* b) {
                     const auto rank = [](const SampleValidation* s) {
                       if (!s->error.empty()) return -1.0;
                       return std::isnan(s->min_ratio)
                                  ? std::numeric_limits<double>::infinity()
                                  : s->min_ratio;
                     };
                     return rank(a) < rank(b);
                   });
  std::vector<std::string> keys;
  for (size_t i = 0; i < sorted.size() && i < static_cast<size_t>(n); ++i)
    keys.push_back(sorted[i]->key);
  return keys;
}

DatasetValidation Aggregate(const std::string& name,
                            uint64_t in_shards,
                            const std::vector<const SampleValidation*>& rows,
                            const ValidationOptions& options) {
  DatasetValidation d;
  d.name = name;
  d.samples = in_shards;
  d.checked = rows.size();
  CountVerdicts(rows, d);
  DecideVerdict(rows, options, d);
  d.worst_keys = WorstKeys(rows, options.panels_per_dataset);
  return d;
}

nlohmann::json SampleJson(const SampleValidation& s) {
  nlohmann::json j = {
      {"key", s.key},
      {"dataset", s.dataset},
      {"verdict", VerdictName(s.check.verdict)},
      {"reason", s.check.reason},
      {"gt_error", NumberOrNull(s.check.gt_error)},
      {"median_flow_px", NumberOrNull(s.check.median_flow_px)},
      {"tested_pixels", s.check.tested_pixels},
      {"valid_pixels", s.check.valid_pixels},
  };
  if (!s.error.empty()) j["error"] = s.error;
  if (s.check.most_likely)
    j["most_likely"] = AlternativeId(*s.check.most_likely);
  nlohmann::json alternatives = nlohmann::json::object();
  for (const AlternativeResult& r : s.check.alternatives) {
    nlohmann::json a = {{"verdict", VerdictName(r.verdict)},
                        {"tested", r.tested},
                        {"ratio", NumberOrNull(r.ratio)},
                        {"pixels", r.pixels}};
    if (!r.reason.empty()) a["reason"] = r.reason;
    alternatives[std::string(AlternativeId(r.alternative))] = a;
  }
  j["alternatives"] = alternatives;
  if (s.fb_consistent_fraction) {
    j["reverse_key"] = s.reverse_key;
    j["fb_consistent_fraction"] = *s.fb_consistent_fraction;
    j["fb_pixels"] = s.fb_pixels;
  }
  return j;
}

std::string HtmlEscape(const std::string& text) {
  std::string out;
  for (const char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

}  // namespace

// ---------------------------------------------------------------------------
// ShardSamples.

ShardSamples::ShardSamples(const fs::path& path)
    : target_(ResolveShardTarget(path)), shards_(OpenShards(target_)) {
  for (const auto& shard : shards_) {
    for (const std::string& key : shard->keys()) {
      if (!reader_of_key_.emplace(key, shard.get()).second) {
        throw FileError(
            shard->path(),
            "sample '" + key + "' also appears in an earlier shard");
      }
      keys_.push_back(key);
    }
  }
}

bool ShardSamples::Contains(const std::string& key) const {
  return reader_of_key_.count(key) > 0;
}

Sample ShardSamples::GetSample(const std::string& key) const {
  const auto it = reader_of_key_.find(key);
  if (it == reader_of_key_.end()) {
    std::string reason = "no sample with key '" + key + "'";
    const std::vector<std::string> near = NearestStrings(keys_, key, 5);
    for (size_t i = 0; i < near.size(); ++i) {
      reason += (i == 0 ? "; nearest keys: " : ", ") + near[i];
    }
    if (near.empty()) {
      reason += " (none is near; `panconvert inspect " + target_.path.string() +
                " --keys` lists all " + std::to_string(keys_.size()) + ")";
    }
    throw FileError(target_.path, reason);
  }
  return it->second->GetSample(key);
}

nlohmann::json ShardSamples::GetMeta(const std::string& key) const {
  const auto it = reader_of_key_.find(key);
  if (it == reader_of_key_.end()) return GetSample(key).meta;  // throws
  if (const auto* tar = dynamic_cast<const TarShardReader*>(it->second)) {
    for (const TarEntry& entry : tar->Members(key)) {
      std::string member_key, ext;
      if (SplitMemberName(entry.name, &member_key, &ext) && ext == "json") {
        const Bytes bytes = tar->ReadMember(entry);
        try {
          return nlohmann::json::parse(bytes.begin(), bytes.end());
        } catch (const nlohmann::json::exception& e) {
          throw FileError(tar->path(),
                          key + ".json does not parse: " + e.what());
        }
      }
    }
  }
  return it->second->GetSample(key).meta;
}

DecodedPair DecodeSampleImages(const Sample& sample) {
  DecodedPair pair;
  const fs::path name0 = sample.key + ".img0." + sample.image0_ext;
  const fs::path name1 = sample.key + ".img1." + sample.image1_ext;
  pair.image0 = DecodeImage(sample.image0, name0, cv::IMREAD_COLOR);
  pair.image1 = DecodeImage(sample.image1, name1, cv::IMREAD_COLOR);
  if (pair.image0.empty()) throw FileError(name0, "image does not decode");
  if (pair.image1.empty()) throw FileError(name1, "image does not decode");
  if (pair.image0.size() != sample.flow.flow.size()) {
    throw FileError(name0, "image size differs from the flow's");
  }
  return pair;
}

// ---------------------------------------------------------------------------
// Validation.

std::string ValidationOptions::Check() const {
  if (const std::string p = CheckConventionOptions(check); !p.empty()) return p;
  if (threads < 0) return "threads must be >= 0";
  if (!(max_fail_fraction >= 0.0 && max_fail_fraction < 1.0))
    return "max_fail_fraction must be in [0, 1)";
  if (!(fb_absolute_px >= 0.0) || !(fb_relative >= 0.0))
    return "forward-backward tolerances must be >= 0";
  if (panels_per_dataset < 0) return "panels_per_dataset must be >= 0";
  return "";
}

std::string PredictingMatcher(const nlohmann::json& meta) {
  if (!meta.is_object() || !meta.contains("prediction") ||
      !meta["prediction"].is_object())
    return "";
  return StringField(meta["prediction"], "matcher", "unknown");
}

std::vector<std::string> ValidationReport::PredictionMatchers() const {
  std::vector<std::string> names;
  for (const SampleValidation& s : samples)
    if (!s.predicted_by.empty()) names.push_back(s.predicted_by);
  std::sort(names.begin(), names.end());
  names.erase(std::unique(names.begin(), names.end()), names.end());
  return names;
}

uint64_t ValidationReport::predicted_samples() const {
  uint64_t n = 0;
  for (const SampleValidation& s : samples) n += s.predicted_by.empty() ? 0 : 1;
  return n;
}

std::string ValidationReport::FlowSource() const {
  const uint64_t predicted = predicted_samples();
  if (predicted == 0) return "ground truth";
  return predicted == samples.size() ? "predicted" : "mixed";
}

bool ValidationReport::any_failed() const {
  for (const DatasetValidation& d : datasets)
    if (d.verdict == Verdict::kFail) return true;
  return false;
}

ValidationReport ValidateShards(const fs::path& path,
                                const ValidationOptions& options) {
  if (const std::string problem = options.Check(); !problem.empty())
    throw std::invalid_argument("validate: " + problem);
  const auto start = std::chrono::steady_clock::now();
  const ShardSamples store(path);
  const std::vector<std::string>& keys = store.keys();
  tbb::task_arena arena(options.threads > 0 ? options.threads
                                            : tbb::task_arena::automatic);

  // Dataset of every key, from KEY.json alone.
  std::vector<std::string> dataset_of(keys.size());
  arena.execute([&] {
    tbb::parallel_for(size_t{0}, keys.size(), [&](size_t i) {
      dataset_of[i] = StringField(store.GetMeta(keys[i]), "dataset", "unknown");
    });
  });
  std::map<std::string, std::vector<size_t>> by_dataset;
  for (size_t i = 0; i < keys.size(); ++i)
    by_dataset[dataset_of[i]].push_back(i);

  std::vector<size_t> chosen;
  for (auto& [name, indices] : by_dataset) {
    std::vector<size_t> pick = indices;
    if (options.samples_per_dataset > 0 &&
        pick.size() > options.samples_per_dataset) {
      std::stable_sort(pick.begin(), pick.end(), [&](size_t a, size_t b) {
        return SampleHash(options.seed, keys[a]) <
               SampleHash(options.seed, keys[b]);
      });
      pick.resize(options.samples_per_dataset);
      std::sort(pick.begin(), pick.end());
    }
    chosen.insert(chosen.end(), pick.begin(), pick.end());
  }
  std::sort(chosen.begin(), chosen.end());

  ValidationReport report;
  report.path = path;
  report.target_kind = store.target().kind;
  report.options = options;
  report.samples.resize(chosen.size());
  ProgressCounter progress(options.progress, chosen.size());
  arena.execute([&] {
    tbb::parallel_for(size_t{0}, chosen.size(), [&](size_t i) {
      if (progress.Stopped()) return;
      report.samples[i] = ValidateOne(store, keys[chosen[i]], options);
      if (report.samples[i].dataset.empty())
        report.samples[i].dataset = dataset_of[chosen[i]];
      progress.Advance(1, report.samples[i].error.empty() ? 0 : 1);
    });
  });
  progress.ThrowIfStopped();

  std::map<std::string, std::vector<const SampleValidation*>> rows;
  for (const SampleValidation& s : report.samples)
    rows[s.dataset].push_back(&s);
  for (const auto& [name, indices] : by_dataset) {
    report.datasets.push_back(
        Aggregate(name, indices.size(), rows[name], options));
  }
  report.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  return report;
}

nlohmann::json ValidationReport::ToJson() const {
  nlohmann::json datasets_json = nlohmann::json::array();
  for (const DatasetValidation& d : datasets) {
    nlohmann::json ratios = nlohmann::json::object();
    for (const auto& [id, value] : d.median_ratios)
      ratios[id] = NumberOrNull(value);
    nlohmann::json j = {
        {"name", d.name},
        {"samples", d.samples},
        {"checked", d.checked},
        {"pass", d.passed},
        {"fail", d.failed},
        {"undecided", d.undecided},
        {"errors", d.errors},
        {"median_ratios", ratios},
        {"named_failures", d.named_failures},
        {"verdict", VerdictName(d.verdict)},
        {"verdict_text", d.verdict_text},
        {"fb_pairs", d.fb_pairs},
        {"fb_consistent_fraction",
         d.fb_pairs > 0 ? nlohmann::json(d.fb_consistent_fraction)
                        : nlohmann::json()},
        {"worst_keys", d.worst_keys},
    };
    datasets_json.push_back(j);
  }
  nlohmann::json samples_json = nlohmann::json::array();
  for (const SampleValidation& s : samples)
    samples_json.push_back(SampleJson(s));
  const ConventionCheckOptions& c = options.check;
  return {
      {"path", path.string()},
      {"flow", FlowSource()},
      {"prediction_matchers", PredictionMatchers()},
      {"ok", !any_failed()},
      {"seconds", seconds},
      {"samples_per_second",
       seconds > 0 ? static_cast<double>(samples.size()) / seconds : 0.0},
      {"measure",
       {{"name", "soft census distance"},
        {"radius", c.census.radius},
        {"soft_threshold", c.census.soft_threshold}}},
      {"margins",
       {{"margin", c.margin},
        {"half_pixel_margin", c.half_pixel_margin},
        {"mask_margin", c.mask_margin},
        {"min_flow_px", c.min_flow_px},
        {"min_difference_px", c.min_difference_px},
        {"min_pixels", c.min_pixels},
        {"max_fail_fraction", options.max_fail_fraction}}},
      {"datasets", datasets_json},
      {"samples", samples_json},
  };
}

std::string ValidationReport::Text() const {
  std::ostringstream out;
  if (const uint64_t predicted = predicted_samples(); predicted > 0) {
    std::string matchers;
    for (const std::string& name : PredictionMatchers())
      matchers += (matchers.empty() ? "" : ", ") + name;
    out << "checking predicted flow (matcher " << matchers << ", " << predicted
        << " of " << samples.size()
        << " samples): how well the prediction explains the images, not "
           "the ground truth\n";
  }
  for (const DatasetValidation& d : datasets) {
    out << d.name << ": " << VerdictName(d.verdict) << " - " << d.verdict_text
        << "\n  checked " << d.checked << " of " << d.samples << ": pass "
        << d.passed << ", fail " << d.failed << ", undecided " << d.undecided;
    if (d.errors > 0) out << " (" << d.errors << " unreadable)";
    out << "\n";
    for (const Alternative a : kAllAlternatives) {
      const auto it = d.median_ratios.find(std::string(AlternativeId(a)));
      out << "  " << std::string(AlternativeName(a)) << ":";
      out << std::string(36 - std::min<size_t>(35, AlternativeName(a).size()),
                         ' ');
      if (it == d.median_ratios.end()) {
        out << "untested\n";
      } else {
        out << Format("median ratio %.3f", it->second) << "\n";
      }
    }
    if (d.fb_pairs > 0) {
      out << "  forward-backward: " << d.fb_pairs << " samples with reverse, "
          << Format("%.1f", 100.0 * d.fb_consistent_fraction)
          << " % consistent pixels\n";
    }
    for (const SampleValidation& s : samples) {
      if (s.dataset == d.name && s.check.verdict == Verdict::kFail) {
        out << "  FAIL " << s.key << ": "
            << (s.error.empty() ? s.check.reason : s.error) << "\n";
      }
    }
  }
  out << CountOf(samples.size(), "sample") << " in " << Seconds(seconds) << " ("
      << Format("%.1f", seconds > 0 ? samples.size() / seconds : 0.0)
      << " samples/s); " << (any_failed() ? "a dataset FAILED" : "ok") << "\n";
  return out.str();
}

std::string ValidationReport::Summary() const {
  std::ostringstream out;
  for (const DatasetValidation& d : datasets) {
    out << d.name << ": " << VerdictName(d.verdict) << " - checked "
        << d.checked << " of " << d.samples << ": pass " << d.passed
        << ", fail " << d.failed << ", undecided " << d.undecided;
    if (d.errors > 0) out << " (" << d.errors << " unreadable)";
    if (!d.verdict_text.empty()) out << "; " << d.verdict_text;
    out << "\n";
  }
  out << datasets.size() << " datasets, " << samples.size() << " samples in "
      << Format("%.2f", seconds) << " s; "
      << (any_failed() ? "a dataset FAILED" : "ok") << "\n";
  return out.str();
}

// ---------------------------------------------------------------------------
// HTML report.

namespace {

// The page's head, style and the paragraph that says how to read it.
void WriteReportHead(const ValidationReport& report, std::ostringstream& html) {
  html << "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\">"
          "<title>panconvert validate</title><style>"
          "body{font-family:sans-serif;margin:1em 2em}"
          "table{border-collapse:collapse;margin:.5em 0}"
          "td,th{border:1px solid #bbb;padding:2px 8px;text-align:right}"
          "th{background:#eee}td.l{text-align:left}"
          ".pass{color:#070}.fail{color:#b00;font-weight:bold}"
          ".undecided{color:#850}img{max-width:100%;border:1px solid #999}"
          "</style></head><body>\n";
  html << "<h1>Validation by warping</h1>\n<p>"
       << HtmlEscape(report.path.string()) << ": "
       << CountOf(report.samples.size(), "sample") << " checked in "
       << Seconds(report.seconds)
       << ". Ratio = census error under the alternative / under the ground "
          "truth on the same pixels; the ground truth passes a test when the "
          "ratio reaches the margin (see docs/validation.md).</p>\n";
  if (report.predicted_samples() > 0) {
    html << "<p><b>Checking predicted flow</b> (" << report.predicted_samples()
         << " of " << report.samples.size()
         << " samples are a matcher's predictions): the ratios say how well "
            "the prediction explains the images, not the ground truth.</p>\n";
  }
}

// A dataset's heading, verdict, counts and per-alternative table.
void WriteDatasetTables(const DatasetValidation& d, std::ostringstream& html) {
  const std::string cls(VerdictName(d.verdict));
  html << "<h2>" << HtmlEscape(d.name) << ": <span class=\"" << cls << "\">"
       << cls << "</span></h2>\n<p>" << HtmlEscape(d.verdict_text) << "</p>\n";
  html << "<table><tr><th>samples</th><th>checked</th><th>pass</th><th>fail</"
          "th>"
          "<th>undecided</th><th>forward-backward pairs</th>"
          "<th>consistent pixels</th></tr><tr><td>"
       << d.samples << "</td><td>" << d.checked << "</td><td>" << d.passed
       << "</td><td>" << d.failed << "</td><td>" << d.undecided << "</td><td>"
       << d.fb_pairs << "</td><td>"
       << (d.fb_pairs > 0 ? Format("%.1f %%", 100.0 * d.fb_consistent_fraction)
                          : std::string("-"))
       << "</td></tr></table>\n";
  html << "<table><tr><th>alternative</th><th>median ratio</th>"
          "<th>failing samples naming it</th></tr>\n";
  for (const Alternative a : kAllAlternatives) {
    const std::string id(AlternativeId(a));
    const auto it = d.median_ratios.find(id);
    const auto named = d.named_failures.find(id);
    html << "<tr><td class=\"l\">"
         << HtmlEscape(std::string(AlternativeName(a))) << "</td><td>"
         << (it == d.median_ratios.end() ? std::string("untested")
                                         : Format("%.3f", it->second))
         << "</td><td>" << (named == d.named_failures.end() ? 0 : named->second)
         << "</td></tr>\n";
  }
  html << "</table>\n<h3>Worst samples</h3>\n";
}

// One of a dataset's worst samples: its verdict and, when it reads, its
// panel written to DIR/panels/KEY.png.
void WriteWorstSample(const ValidationReport& report,
                      const ShardSamples& samples,
                      const DatasetValidation& d,
                      const SampleValidation& s,
                      const fs::path& dir,
                      std::ostringstream& html) {
  const std::string& key = s.key;
  html << "<p><b>" << HtmlEscape(key) << "</b>: <span class=\""
       << VerdictName(s.check.verdict) << "\">" << VerdictName(s.check.verdict)
       << "</span> - " << HtmlEscape(s.error.empty() ? s.check.reason : s.error)
       << "</p>\n";
  if (!s.error.empty()) return;
  try {
    const Sample sample = samples.GetSample(key);
    const DecodedPair images = DecodeSampleImages(sample);
    const ConventionCheck check = CheckConventions(
        images.image0, images.image1, sample.flow, report.options.check);
    PanelOptions panel_options;
    panel_options.predicted_flow = !s.predicted_by.empty();
    const cv::Mat panel = MakeSamplePanel(images.image0,
                                          images.image1,
                                          sample.flow,
                                          check,
                                          key + "  (" + d.name + ")",
                                          panel_options);
    WriteFileBytes(dir / "panels" / (key + ".png"), EncodePng(panel));
    html << "<img src=\"panels/" << HtmlEscape(key) << ".png\" alt=\""
         << HtmlEscape(key) << "\">\n";
  } catch (const FileError& e) {
    html << "<p>panel not drawn: " << HtmlEscape(e.what()) << "</p>\n";
  }
}

}  // namespace

void WriteValidationReport(const ValidationReport& report,
                           const ShardSamples& samples,
                           const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir / "panels", ec);
  if (ec)
    throw IoError(dir / "panels", "cannot create folder: " + ec.message());
  std::ostringstream html;
  WriteReportHead(report, html);
  std::map<std::string, const SampleValidation*> by_key;
  for (const SampleValidation& s : report.samples) by_key[s.key] = &s;
  for (const DatasetValidation& d : report.datasets) {
    WriteDatasetTables(d, html);
    for (const std::string& key : d.worst_keys) {
      WriteWorstSample(report, samples, d, *by_key.at(key), dir, html);
    }
  }
  html << "</body></html>\n";
  const std::string text = html.str();
  WriteFileBytes(
      dir / "index.html",
      ByteSpan(reinterpret_cast<const uint8_t*>(text.data()), text.size()));
}

}  // namespace panconvert
