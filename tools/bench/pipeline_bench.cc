#include "tools/bench/pipeline_bench.h"

#include "core/sha256.h"
#include "formats/atomic_file.h"
#include "formats/binary_io.h"
#include "formats/flo.h"
#include "formats/hdf5_dataset.h"
#include "formats/image.h"
#include "formats/npy.h"
#include "formats/pfm.h"
#include "formats/shard_reader.h"
#include "readers/registry.h"
#include "tools/bench/subprocess.h"

#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <exception>
#include <limits>
#include <map>
#include <set>
#include <stdexcept>
#include <thread>
#include <unistd.h>

namespace panconvert::bench {
namespace fs = std::filesystem;
namespace {

using Clock = std::chrono::steady_clock;

double Since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// Runs `panconvert args...`; throws with its stderr unless it exits 0.
ProcessResult RunTool(const PipelineBenchOptions& options,
                      const std::vector<std::string>& args,
                      const fs::path& scratch) {
  std::vector<std::string> argv = {options.panconvert.string()};
  argv.insert(argv.end(), args.begin(), args.end());
  ProcessResult r = RunProcess(argv, scratch);
  if (r.exit_code != 0) {
    std::string command;
    for (const std::string& a : argv) command += " " + a;
    throw std::runtime_error("bench: `" + command.substr(1) +
                             "` failed (exit " + std::to_string(r.exit_code) +
                             "): " + r.err);
  }
  return r;
}

void Synth(const PipelineBenchOptions& options,
           const std::string& dataset,
           int sequences,
           int frames,
           const fs::path& root) {
  if (fs::exists(root / ".bench-complete")) return;  // reuse across runs
  fs::remove_all(root);
  // The inputs only: a sanitizer test run may render them with an
  // uninstrumented build (PANCONVERT_SYNTH_TOOL, as the e2e test scripts
  // do); every timed command is this binary.
  PipelineBenchOptions synth_options = options;
  if (const char* tool = std::getenv("PANCONVERT_SYNTH_TOOL");
      tool != nullptr && *tool != '\0') {
    synth_options.panconvert = tool;
  }
  RunTool(synth_options,
          {"synth",
           dataset,
           "--out",
           root.string(),
           "--sequences",
           std::to_string(sequences),
           "--frames",
           std::to_string(frames)},
          root.parent_path() / (root.filename().string() + "-synth-log"));
  WriteFileBytes(root / ".bench-complete", Bytes{});
}

// A copy of the synthetic tree at `root` packed as `dataset`'s official
// archives by synth --archive's own packing (PackOfficialArchives): hard
// links of its files (the packing removes the links it archives, never the
// files of `root`), written once and reused; empty when the dataset has no
// archived form.
fs::path PackedCopy(const std::string& dataset,
                    const fs::path& root,
                    const fs::path& target) {
  const ReaderSpec& spec = GetReader(dataset).spec();
  if (spec.official_archives == nullptr) return {};
  if (fs::exists(target / ".bench-complete")) return target;
  fs::remove_all(target);
  fs::create_directories(target);
  for (const auto& entry : fs::recursive_directory_iterator(root)) {
    const fs::path rel = fs::relative(entry.path(), root);
    if (rel.filename().string().front() == '.') continue;  // the marker
    if (entry.is_directory()) {
      fs::create_directories(target / rel);
    } else if (entry.is_regular_file()) {
      fs::create_hard_link(entry.path(), target / rel);
    }
  }
  PackOfficialArchives(target, spec.official_archives(target));
  WriteFileBytes(target / ".bench-complete", Bytes{});
  return target;
}

// Flushes the file systems before a timed run. Removing the previous run's
// ~500 MB of output leaves the disk busy (journal, freed extents) for about
// a second, and the next run, conversion or floor, paid for it: the second
// of two back-to-back runs was 5-20 % slower, whichever came second.
void QuietDisk() { ::sync(); }

ProcessResult Convert(const PipelineBenchOptions& options,
                      const EndToEndCase& c,
                      const fs::path& root,
                      const fs::path& out,
                      int threads) {
  fs::remove_all(out);
  QuietDisk();
  std::vector<std::string> args = {c.dataset,
                                   "--root",
                                   root.string(),
                                   "--out",
                                   out.string(),
                                   "--threads",
                                   std::to_string(threads),
                                   "--progress",
                                   "none",
                                   "--json"};
  args.insert(args.end(), c.convert_args.begin(), c.convert_args.end());
  ProcessResult r = RunTool(
      options, args, out.parent_path() / (out.filename().string() + "-log"));
  // The conversion's own peak (VmHWM): wait4's ru_maxrss of a child started
  // by posix_spawn also counts this process's peak (the floor holds the
  // whole output in memory), which would hide the conversion's behind it.
  try {
    const nlohmann::json summary = nlohmann::json::parse(r.out);
    if (summary.contains("peak_rss_mib")) {
      r.max_rss_kib =
          std::lround(1024.0 * summary.at("peak_rss_mib").get<double>());
    }
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(
        "the conversion's --json summary does not parse: " +
        std::string(e.what()));
  }
  return r;
}

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char ch) {
    return static_cast<char>(std::tolower(ch));
  });
  return s;
}

// Decodes a source file the way its content must be decoded at least once
// to convert it; returns false for content that is only read (text, images
// stored as they are).
bool IsHdf5(const fs::path& path) {
  const std::string ext = Lower(path.extension().string());
  return ext == ".hdf5" || ext == ".h5" || ext == ".flo5" || ext == ".dsp5";
}

// A source to decode; for HDF5 the dataset names, listed when planning.
struct DecodeItem {
  fs::path path;
  std::vector<std::string> hdf5_datasets;
};

// Text / JSON / CSV metadata is only read; the parsers throw on what they
// cannot decode.
void DecodeSource(const Bytes& bytes, const DecodeItem& item) {
  const fs::path& path = item.path;
  const std::string ext = Lower(path.extension().string());
  if (IsHdf5(path)) {
    // Every dataset of the file, in its stored type.
    for (const std::string& name : item.hdf5_datasets) {
      ReadHdf5Dataset(bytes, path, name);
    }
  } else if (ext == ".pfm") {
    ReadPfm(bytes, path);
  } else if (ext == ".flo") {
    ReadFlo(bytes, path);
  } else if (ext == ".npy") {
    ReadNpy(bytes, path);
  } else if (ext == ".png" || ext == ".jpg" || ext == ".jpeg" ||
             ext == ".ppm" || ext == ".pgm" || ext == ".tif" ||
             ext == ".tiff" || ext == ".exr") {
    // The conversion's own decoder (formats/image.h: the container check,
    // then the direct PNG decoder or OpenCV): the floor must not decode
    // slower than a conversion can.
    (void)DecodeImage(bytes, path, cv::IMREAD_UNCHANGED);
  }
}

// One converted sample's sources, and which of them pass through unchanged.
struct FloorSample {
  std::vector<fs::path> read_only;  // stored as is (images)
  std::vector<DecodeItem> decode;   // ground truth and binary metadata
};

// Plans the floor from the conversion's output (not timed). Each distinct
// source file is read (and decoded) once, for the first sample that names it:
// the least any conversion of these samples must do (a posed pair's two
// directions, and neighbouring pairs, share depth files).
std::vector<FloorSample> PlanFloor(const fs::path& root,
                                   const fs::path& out,
                                   uint64_t* input_bytes) {
  const ShardIndex index = ReadShardIndex(out / "index.json");
  std::vector<FloorSample> samples;
  std::set<fs::path> planned;
  *input_bytes = 0;
  for (const ShardIndexEntry& entry : index.shards) {
    const TarShardReader shard(out / entry.url);
    for (const std::string& key : shard.keys()) {
      const std::map<std::string, Bytes> members = shard.ReadMembers(key);
      const nlohmann::json meta = nlohmann::json::parse(members.at("json"));
      std::vector<const Bytes*> images;
      for (const auto& [name, bytes] : members) {
        if (name.rfind("img", 0) == 0) images.push_back(&bytes);
      }
      FloorSample s;
      for (const auto& source : meta.at("sources")) {
        const fs::path path = root / source.get<std::string>();
        if (!planned.insert(path).second) continue;
        const Bytes bytes = ReadFileBytes(path);
        *input_bytes += bytes.size();
        const bool stored_as_is =
            std::any_of(images.begin(), images.end(), [&](const Bytes* img) {
              return *img == bytes;
            });
        if (stored_as_is) {
          s.read_only.push_back(path);
        } else {
          s.decode.push_back({path,
                              IsHdf5(path) ? ListHdf5Datasets(path)
                                           : std::vector<std::string>{}});
        }
      }
      samples.push_back(std::move(s));
    }
  }
  return samples;
}

struct FloorTiming {
  double read = 0.0;
  double decode = 0.0;
  double write = 0.0;  // hashing and writing, overlapped
  double total = 0.0;  // wall time: sources, hashing and writing overlapped
  double cpu = 0.0;    // user + system time of this process meanwhile
  uint64_t output_bytes = 0;
};

// The conversion's output files in `out`, loaded (before the clock starts)
// under their names in `floor_dir`, which is emptied.
std::vector<std::pair<fs::path, Bytes>> LoadOutputs(const fs::path& out,
                                                    const fs::path& floor_dir) {
  std::vector<std::pair<fs::path, Bytes>> outputs;
  for (const auto& entry : fs::directory_iterator(out)) {
    if (!entry.is_regular_file()) continue;
    outputs.emplace_back(floor_dir / entry.path().filename(),
                         ReadFileBytes(entry.path()));
  }
  std::sort(outputs.begin(), outputs.end());
  fs::remove_all(floor_dir);
  fs::create_directories(floor_dir);
  return outputs;
}

// Reads every source of `samples` and decodes those a conversion decodes,
// adding the times to timing->read and timing->decode.
void ReadAndDecodeSources(const std::vector<FloorSample>& samples,
                          FloorTiming* timing) {
  for (const FloorSample& s : samples) {
    auto begin = Clock::now();
    std::vector<Bytes> decode_bytes;
    for (const fs::path& p : s.read_only) {
      const Bytes b = ReadFileBytes(p);
      if (b.empty()) throw std::runtime_error("empty source " + p.string());
    }
    for (const DecodeItem& d : s.decode) {
      decode_bytes.push_back(ReadFileBytes(d.path));
    }
    timing->read += Since(begin);
    begin = Clock::now();
    for (size_t i = 0; i < s.decode.size(); ++i) {
      DecodeSource(decode_bytes[i], s.decode[i]);
    }
    timing->decode += Since(begin);
  }
}

FloorTiming RunFloor(const std::vector<FloorSample>& samples,
                     const fs::path& out,
                     const fs::path& floor_dir) {
  const std::vector<std::pair<fs::path, Bytes>> outputs =
      LoadOutputs(out, floor_dir);
  QuietDisk();

  // Three streams at once, as a pipelined conversion can run them: one
  // thread reads and decodes the sources, one hashes the outputs and this
  // one writes them (fsynced). The floor is the wall time of all three, so
  // about the longest of them rather than their sum: the least a conversion
  // can spend. (Run one after the other, a conversion that overlaps its
  // writes with its decoding came out faster than the floor.)
  FloorTiming t;
  // Nothing else of this process runs meanwhile: its CPU time is the floor's.
  const double cpu_start = ProcessCpuSeconds();
  const auto start = Clock::now();
  std::exception_ptr sourcing_error;
  std::thread sourcing([&] {
    try {
      ReadAndDecodeSources(samples, &t);
    } catch (...) {
      sourcing_error = std::current_exception();
    }
  });
  std::thread hashing([&outputs] {
    for (const auto& output : outputs) {
      Sha256 hasher;
      hasher.Update(output.second.data(), output.second.size());
      hasher.Finish();
    }
  });
  constexpr size_t kChunk = 1 << 20;
  try {
    for (const auto& [path, bytes] : outputs) {
      AtomicFileWriter writer(path);
      for (size_t offset = 0; offset < bytes.size(); offset += kChunk) {
        const size_t n = std::min(kChunk, bytes.size() - offset);
        writer.Write(ByteSpan(bytes.data() + offset, n));
      }
      writer.Publish();
      t.output_bytes += bytes.size();
    }
  } catch (...) {
    hashing.join();
    sourcing.join();
    throw;
  }
  hashing.join();
  t.write = Since(start);
  sourcing.join();
  t.total = Since(start);
  t.cpu = ProcessCpuSeconds() - cpu_start;
  if (sourcing_error) std::rethrow_exception(sourcing_error);
  return t;
}

uint64_t CountSamples(const fs::path& out) {
  return ReadShardIndex(out / "index.json").num_samples;
}

}  // namespace

std::vector<EndToEndCase> DefaultEndToEndCases(bool quick) {
  // flow: FlyingThings3D's PFM flow (960x540), the largest flow set;
  // stereo: CREStereo's 16-bit PNG disparity (1920x1080 native; the synth
  // writes 640x360); posed: Hypersim's float16 HDF5 depth at 1024x768, the
  // main use case (pair selection included: it is part of the command);
  // flow-chairs: FlyingChairs' 512x384 PPM pairs (stored as they are) and
  // .flo, the dataset where the peer's plain copy of the images is hardest
  // to beat.
  return {
      {"flow",
       "flyingthings3d",
       {"--tasks", "flow"},
       quick ? 1 : 3,
       quick ? 3 : 8},
      {"flow-chairs", "flyingchairs", {}, 1, quick ? 3 : 100},
      {"stereo", "crestereo", {}, quick ? 2 : 36, 3},
      {"posed", "hypersim", {}, quick ? 1 : 3, quick ? 3 : 10},
  };
}

double MaxNetCpuRatio(const std::string& kind) {
  // Flow and stereo read and write about what the floor does and add their
  // checks and encodings; posed also computes its flow from depth and pose
  // and selects its pairs, work the floor has no counterpart for.
  if (kind == "flow" || kind == "flow-chairs" || kind == "stereo") return 1.5;
  if (kind == "posed") return 2.0;
  throw std::invalid_argument("no end-to-end bar for kind '" + kind + "'");
}

double EndToEndResult::Ratio() const {
  return floor_seconds > 0.0 ? convert_seconds / floor_seconds : -1.0;
}

double EndToEndResult::NetRatio() const {
  return floor_seconds > 0.0
             ? std::max(0.0, convert_seconds - startup_seconds) / floor_seconds
             : -1.0;
}

double EndToEndResult::NetCpuRatio() const {
  return floor_cpu_seconds > 0.0
             ? std::max(0.0, convert_cpu_seconds - startup_cpu_seconds) /
                   floor_cpu_seconds
             : -1.0;
}

double EndToEndResult::ArchivedNetCpuRatio() const {
  const double extracted = convert_cpu_seconds - startup_cpu_seconds;
  return !archived_root.empty() && extracted > 0.0
             ? std::max(0.0,
                        archived_convert_cpu_seconds - startup_cpu_seconds) /
                   extracted
             : -1.0;
}

double EndToEndResult::ArchivedNetRatio() const {
  const double extracted = convert_seconds - startup_seconds;
  return !archived_root.empty() && extracted > 0.0
             ? std::max(0.0, archived_convert_seconds - startup_seconds) /
                   extracted
             : -1.0;
}

double EndToEndResult::RedecodeShare() const {
  const double net_cpu = convert_cpu_seconds - startup_cpu_seconds;
  return net_cpu > 0.0 && floor_cpu_seconds > 0.0
             ? floor_decode_seconds / net_cpu
             : -1.0;
}

nlohmann::json EndToEndResult::ToJson() const {
  const double mb = 1e-6;
  const bool archived = !archived_root.empty();
  return {
      {"kind", c.kind},
      {"dataset", c.dataset},
      {"threads", threads},
      {"samples", samples},
      {"input_mb", input_bytes * mb},
      {"output_mb", output_bytes * mb},
      {"convert_s", convert_seconds},
      {"convert_cpu_s", convert_cpu_seconds},
      {"convert_max_rss_mib", convert_max_rss_kib / 1024.0},
      {"convert_samples_per_s", samples / convert_seconds},
      {"convert_mb_per_s", (input_bytes + output_bytes) * mb / convert_seconds},
      {"floor_s", floor_seconds},
      {"floor_cpu_s", floor_cpu_seconds},
      {"floor_read_s", floor_read_seconds},
      {"floor_decode_s", floor_decode_seconds},
      {"floor_write_sha256_s", floor_write_seconds},
      {"floor_samples_per_s", samples / floor_seconds},
      {"startup_s", startup_seconds},
      {"startup_cpu_s", startup_cpu_seconds},
      {"ratio_convert_over_floor", Ratio()},
      {"net_ratio_convert_over_floor", NetRatio()},
      {"net_cpu_ratio_convert_over_floor", NetCpuRatio()},
      {"redecode_share_of_convert_cpu",
       c.kind == "posed" ? nlohmann::json(RedecodeShare()) : nullptr},
      {"archived_convert_s",
       archived ? nlohmann::json(archived_convert_seconds) : nullptr},
      {"archived_convert_cpu_s",
       archived ? nlohmann::json(archived_convert_cpu_seconds) : nullptr},
      {"archived_net_cpu_ratio_over_extracted",
       archived ? nlohmann::json(ArchivedNetCpuRatio()) : nullptr},
      {"archived_net_ratio_over_extracted",
       archived ? nlohmann::json(ArchivedNetRatio()) : nullptr}};
}

nlohmann::json MemoryResult::ToJson() const {
  return {{"dataset", dataset},
          {"small_samples", small_samples},
          {"large_samples", large_samples},
          {"small_max_rss_mib", small_max_rss_kib / 1024.0},
          {"large_max_rss_mib", large_max_rss_kib / 1024.0},
          {"large_convert_s", large_seconds},
          {"rss_growth",
           large_max_rss_kib /
               static_cast<double>(std::max(1L, small_max_rss_kib))},
          // What each further sample costs, and where that line puts a
          // conversion of a million samples (CREStereo's 200k pairs in both
          // directions are 400k): the ratio alone hides a slope behind the
          // libraries' fixed ~70 MiB.
          {"rss_bytes_per_sample", BytesPerSample()},
          {"projected_peak_rss_mib_1m_samples",
           (small_max_rss_kib * 1024.0 +
            BytesPerSample() * (1e6 - static_cast<double>(small_samples))) /
               (1024.0 * 1024.0)}};
}

double MemoryResult::BytesPerSample() const {
  return large_samples > small_samples
             ? 1024.0 *
                   static_cast<double>(large_max_rss_kib - small_max_rss_kib) /
                   static_cast<double>(large_samples - small_samples)
             : 0.0;
}

namespace {

constexpr double kUnmeasured = std::numeric_limits<double>::infinity();

struct StartupTiming {
  double seconds = kUnmeasured;      // the fastest run's
  double cpu_seconds = kUnmeasured;  // the least of any run
};

// 5 runs of `panconvert --version`: the fastest and the least CPU time (the
// smallest amounts to subtract, as the conversions' are kept).
StartupTiming MeasureStartup(const PipelineBenchOptions& options) {
  StartupTiming startup;
  for (int i = 0; i < 5; ++i) {
    const ProcessResult run =
        RunTool(options, {"--version"}, options.work_dir / "startup-log");
    startup.seconds = std::min(startup.seconds, run.seconds);
    startup.cpu_seconds = std::min(startup.cpu_seconds, run.cpu_seconds);
  }
  return startup;
}

struct BestFloor {
  FloorTiming timing;  // of the fastest run
  double seconds = kUnmeasured;
  double cpu_seconds = kUnmeasured;  // the least of any run
};

// Each repeat runs the floor and every conversion once, in an order
// that rotates: the virtual disk is slower right after a burst of
// writes, and a fixed order would hand that to the same side each time.
// The floor needs the conversion's output files, so it runs first only
// once they exist (the warm-up left them). It runs twice per repeat: it
// is a burst of writes with nothing else to do, and this virtual disk
// sometimes takes twice as long for one (0.41 - 0.91 s for the same 474
// MB of flow shards within a day), so the fastest of more runs is a
// truer floor (and the bar a stricter one). A floor run costs about a
// second. The floor writes to floor_dir (removed after each run). The
// conversions of the archived tree (when the results have one) join the
// rotation, writing to archived_out. Keeps in *by_threads, per thread
// count and tree, the fastest wall time and the least CPU time of its
// conversions (from their own runs: the bars judge CPU, and the fastest run
// need not be the one that spent least); returns the floor's fastest run and
// its least CPU time.
BestFloor TimeConversionsAndFloor(const PipelineBenchOptions& options,
                                  const EndToEndCase& c,
                                  const fs::path& root,
                                  const fs::path& out,
                                  const fs::path& archived_out,
                                  const std::vector<FloorSample>& plan,
                                  const fs::path& floor_dir,
                                  std::vector<EndToEndResult>* by_threads) {
  BestFloor best;
  constexpr size_t kFloorRunsPerRepeat = 2;
  const size_t conversions = by_threads->size();
  const size_t archived =
      by_threads->front().archived_root.empty() ? 0 : conversions;
  const size_t runs = conversions + archived + kFloorRunsPerRepeat;
  for (int rep = 0; rep < options.e2e_repeats; ++rep) {
    for (size_t k = 0; k < runs; ++k) {
      const size_t which = (k + static_cast<size_t>(rep)) % runs;
      if (which < conversions) {
        EndToEndResult& r = (*by_threads)[which];
        const ProcessResult run = Convert(options, c, root, out, r.threads);
        if (run.seconds < r.convert_seconds) {
          r.convert_seconds = run.seconds;
          r.convert_max_rss_kib = run.max_rss_kib;
        }
        r.convert_cpu_seconds =
            std::min(r.convert_cpu_seconds, run.cpu_seconds);
        continue;
      }
      if (which < conversions + archived) {
        EndToEndResult& r = (*by_threads)[which - conversions];
        const ProcessResult run =
            Convert(options, c, r.archived_root, archived_out, r.threads);
        r.archived_convert_seconds =
            std::min(r.archived_convert_seconds, run.seconds);
        r.archived_convert_cpu_seconds =
            std::min(r.archived_convert_cpu_seconds, run.cpu_seconds);
        continue;
      }
      const FloorTiming floor = RunFloor(plan, out, floor_dir);
      const double floor_seconds = floor.total;
      if (floor_seconds < best.seconds) {
        best.seconds = floor_seconds;
        best.timing = floor;
      }
      best.cpu_seconds = std::min(best.cpu_seconds, floor.cpu);
      fs::remove_all(floor_dir);
    }
  }
  return best;
}

// One case: its synthetic tree, a warm-up conversion, then the timed runs;
// one result per thread count, all against the same floor runs.
std::vector<EndToEndResult> MeasureCase(const PipelineBenchOptions& options,
                                        const EndToEndCase& c,
                                        const StartupTiming& startup) {
  const fs::path dir = options.work_dir / ("e2e-" + c.kind);
  fs::create_directories(dir);
  const fs::path root = dir / ("synth-" + std::to_string(c.sequences) + "x" +
                               std::to_string(c.frames));
  Synth(options, c.dataset, c.sequences, c.frames, root);
  const fs::path out = dir / "converted";
  // A warm-up conversion puts the inputs in the page cache (the floor
  // reads them warm too) and is discarded.
  Convert(options, c, root, out, options.e2e_threads.front());
  EndToEndResult first;
  first.c = c;
  first.root = root;
  first.converted = out;
  first.samples = CountSamples(out);
  first.startup_seconds = startup.seconds;
  first.startup_cpu_seconds = startup.cpu_seconds;
  first.convert_seconds = kUnmeasured;
  first.convert_cpu_seconds = kUnmeasured;
  first.archived_root = PackedCopy(
      c.dataset, root, dir / (root.filename().string() + "-archived"));
  const fs::path archived_out = dir / "converted-archived";
  if (!first.archived_root.empty()) {
    Convert(options,
            c,
            first.archived_root,
            archived_out,
            options.e2e_threads.front());  // its warm-up
    if (CountSamples(archived_out) != first.samples) {
      throw std::runtime_error("bench: the archived tree " +
                               first.archived_root.string() +
                               " converts to a different number of samples");
    }
    first.archived_convert_seconds = kUnmeasured;
    first.archived_convert_cpu_seconds = kUnmeasured;
  }
  const std::vector<FloorSample> plan =
      PlanFloor(root, out, &first.input_bytes);
  std::vector<EndToEndResult> by_threads;
  for (const int threads : options.e2e_threads) {
    by_threads.push_back(first);
    by_threads.back().threads = threads;
  }
  const BestFloor best = TimeConversionsAndFloor(
      options, c, root, out, archived_out, plan, dir / "floor", &by_threads);
  for (EndToEndResult& r : by_threads) {
    r.output_bytes = best.timing.output_bytes;
    r.floor_read_seconds = best.timing.read;
    r.floor_decode_seconds = best.timing.decode;
    r.floor_write_seconds = best.timing.write;
    r.floor_seconds = best.seconds;
    r.floor_cpu_seconds = best.cpu_seconds;
  }
  return by_threads;
}

}  // namespace

std::vector<EndToEndResult> RunEndToEndBench(
    const PipelineBenchOptions& options) {
  if (options.e2e_repeats < 1) {
    throw std::invalid_argument("e2e_repeats must be >= 1");
  }
  if (options.e2e_threads.empty()) {
    throw std::invalid_argument("e2e_threads must not be empty");
  }
  const StartupTiming startup = MeasureStartup(options);
  std::vector<EndToEndResult> results;
  const std::vector<EndToEndCase> cases = DefaultEndToEndCases(options.quick);
  ProgressCounter progress(options.progress, cases.size());
  for (const EndToEndCase& c : cases) {
    progress.ThrowIfStopped();
    for (const EndToEndResult& r : MeasureCase(options, c, startup)) {
      results.push_back(r);
    }
    progress.Advance();
  }
  progress.ThrowIfStopped();
  return results;
}

namespace {

// Grows a synthetic CREStereo tree to `copies` times its samples with hard
// links under new stems (the reader sees distinct files; nothing is
// rendered again).
void Replicate(const fs::path& source, const fs::path& target, int copies) {
  if (fs::exists(target / ".bench-complete")) return;
  fs::remove_all(target);
  for (const auto& entry : fs::recursive_directory_iterator(source)) {
    if (!entry.is_regular_file()) continue;
    const fs::path rel = fs::relative(entry.path(), source);
    if (rel.filename().string().front() == '.') continue;
    const std::string name = rel.filename().string();
    const size_t cut = name.find('_');
    fs::create_directories(target / rel.parent_path());
    for (int k = 0; k < copies; ++k) {
      const std::string stem = cut == std::string::npos
                                   ? name
                                   : name.substr(0, cut) + "-" +
                                         std::to_string(k) + name.substr(cut);
      fs::create_hard_link(entry.path(), target / rel.parent_path() / stem);
    }
  }
  WriteFileBytes(target / ".bench-complete", Bytes{});
}

}  // namespace

MemoryResult RunMemoryBench(const PipelineBenchOptions& options) {
  const fs::path dir = options.work_dir / "memory";
  fs::create_directories(dir);
  const EndToEndCase c{"stereo", "crestereo", {}, 1, 3};
  const int base_sequences = options.quick ? 2 : 4;
  const fs::path base = dir / ("synth-" + std::to_string(base_sequences));
  Synth(options, c.dataset, base_sequences, 3, base);
  // Copies of the base tree so that the trees hold about the asked numbers
  // of stereo pairs (each left image is one pair).
  int base_pairs = 0;
  for (const auto& entry : fs::recursive_directory_iterator(base)) {
    const std::string name = entry.path().filename().string();
    if (name.size() > 9 && name.ends_with("_left.jpg")) ++base_pairs;
  }
  base_pairs = std::max(base_pairs, 1);
  const int small_copies =
      std::max(1, options.memory_small_sequences / base_pairs);
  const int large_copies =
      std::max(1, options.memory_large_sequences / base_pairs);
  const fs::path small = dir / ("tree-x" + std::to_string(small_copies));
  const fs::path large = dir / ("tree-x" + std::to_string(large_copies));
  Replicate(base, small, small_copies);
  Replicate(base, large, large_copies);
  MemoryResult m;
  m.dataset = c.dataset;
  // The smaller peak of two runs each: a peak moves by whole 2 MiB huge
  // pages of the heap (tools/allocator.cc) from run to run, which is ~0.7 KB
  // per sample between the two trees.
  m.small_max_rss_kib = std::numeric_limits<long>::max();
  m.large_max_rss_kib = std::numeric_limits<long>::max();
  constexpr int kRuns = 2;
  ProgressCounter progress(options.progress, 2 * kRuns);
  for (int run = 0; run < kRuns; ++run) {
    progress.ThrowIfStopped();
    const ProcessResult s =
        Convert(options, c, small, dir / "out-small", options.threads);
    progress.Advance();
    progress.ThrowIfStopped();
    m.small_samples = CountSamples(dir / "out-small");
    m.small_max_rss_kib = std::min(m.small_max_rss_kib, s.max_rss_kib);
    const ProcessResult l =
        Convert(options, c, large, dir / "out-large", options.threads);
    m.large_samples = CountSamples(dir / "out-large");
    m.large_max_rss_kib = std::min(m.large_max_rss_kib, l.max_rss_kib);
    m.large_seconds = l.seconds;
    progress.Advance();
  }
  fs::remove_all(dir / "out-small");
  fs::remove_all(dir / "out-large");
  return m;
}

}  // namespace panconvert::bench
