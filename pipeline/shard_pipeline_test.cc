#include "pipeline/shard_pipeline.h"

#include "core/sha256.h"
#include "formats/atomic_file.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "pipeline/output_folder.h"

#include <gtest/gtest.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <map>
#include <unistd.h>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

// A scratch path named after the process, so concurrent runs do not collide.
fs::path TempPath(const std::string& name) {
  return fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
}

// Samples k_000 ... with two sizes; every `reject_every`-th one fails.
class TinySource : public SampleSource {
 public:
  TinySource(size_t n, size_t reject_every)
      : n_(n), reject_every_(reject_every) {}
  size_t NumSamples() const override { return n_; }
  PlannedSample Describe(size_t i) const override {
    PlannedSample p;
    char key[32];
    std::snprintf(key, sizeof(key), "tiny_%03zu", i);
    p.key = key;
    p.dataset = i % 3 == 0 ? "alpha" : "beta";
    p.task = i % 2 == 0 ? TaskKind::kFlow : TaskKind::kStereo;
    p.source_paths = {"scene/" + std::to_string(i) + ".png"};
    p.estimated_bytes = 1000;
    return p;
  }
  Sample Convert(size_t i) const override {
    if (reject_every_ && i % reject_every_ == reject_every_ - 1) {
      throw FileError("scene/" + std::to_string(i) + ".png",
                      "synthetic corrupt file");
    }
    const int w = 8 + static_cast<int>(i % 2) * 4, h = 6;
    Sample s;
    s.key = Describe(i).key;
    cv::Mat image(h, w, CV_8UC3, cv::Scalar(static_cast<double>(i), 3, 4));
    s.image0 = EncodePng(image);
    s.image1 = EncodePng(image + cv::Scalar(5, 5, 5));
    s.flow.flow.create(h, w, CV_32FC2);
    s.flow.valid.create(h, w, CV_8UC1);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const bool ok = (x + y + static_cast<int>(i)) % 4 != 0;
        s.flow.valid.at<uint8_t>(y, x) = ok ? kValid : kInvalid;
        s.flow.flow.at<cv::Vec2f>(y, x) =
            ok ? cv::Vec2f(0.5f * x + static_cast<float>(i), -0.25f * y)
               : cv::Vec2f(0, 0);
      }
    }
    const PlannedSample p = Describe(i);
    s.meta = {{"key", s.key},
              {"dataset", p.dataset},
              {"task", TaskKindName(p.task)},
              {"flow_bound_invalidated", i}};
    return s;
  }
  nlohmann::json ByteOptions() const override { return {{"n", n_}}; }

 private:
  size_t n_;
  size_t reject_every_;
};

fs::path TestDir(const std::string& name) {
  const fs::path dir = TempPath("panconvert_pipeline_" + name);
  fs::remove_all(dir);
  return dir;
}

std::map<std::string, std::string> HashFolder(const fs::path& dir) {
  std::map<std::string, std::string> out;
  for (const auto& entry : fs::directory_iterator(dir)) {
    const Bytes bytes = ReadFileBytes(entry.path());
    out[entry.path().filename().string()] = Sha256Hex(std::string_view(
        reinterpret_cast<const char*>(bytes.data()), bytes.size()));
  }
  return out;
}

PipelineOptions Options(const fs::path& dir, int threads) {
  PipelineOptions options;
  options.out_dir = dir;
  options.prefix = "tiny";
  options.shard_samples = 4;
  options.threads = threads;
  return options;
}

TEST(PlanShards, CountBytesAndGroups) {
  TinySource source(10, 0);
  PipelineOptions options = Options("unused", 1);
  ShardPlan plan = PlanShards(source, options);
  ASSERT_EQ(plan.shards.size(), 3u);
  EXPECT_EQ(plan.shards[0].url, "tiny-000000.tar");
  EXPECT_EQ(plan.shards[2].first, 8u);
  EXPECT_EQ(plan.shards[2].count, 2u);
  options.shard_bytes = 2500;  // 2 samples of 1000 estimated bytes
  plan = PlanShards(source, options);
  EXPECT_EQ(plan.shards.size(), 5u);
  EXPECT_EQ(PlanShards(source, options).text, plan.text);
  options.format = ShardFormat::kHdf5;
  EXPECT_EQ(PlanShards(source, options).shards[0].url, "tiny-000000.h5");
  options.flow_codec = FlowCodec::kKitti16;
  EXPECT_THROW(PlanShards(source, options), std::invalid_argument);
}

TEST(RunShardPipeline, WritesIndexRejectsAndIsThreadIndependent) {
  TinySource source(11, 5);
  const fs::path one = TestDir("one"), two = TestDir("two");
  const PipelineSummary s1 = RunShardPipeline(source, Options(one, 1));
  const PipelineSummary s2 = RunShardPipeline(source, Options(two, 2));
  EXPECT_EQ(s1.shards, 3u);
  EXPECT_EQ(s1.written_samples, 9u);
  EXPECT_EQ(s1.kept_samples, 0u);
  EXPECT_EQ(s1.rejected_samples, 2u);
  EXPECT_EQ(HashFolder(one), HashFolder(two));
  // A resumed run writes nothing: its samples are kept, not written.
  const PipelineSummary resumed = RunShardPipeline(source, Options(one, 1));
  EXPECT_EQ(resumed.written_samples, 0u);
  EXPECT_EQ(resumed.kept_samples, 9u);
  EXPECT_EQ(HashFolder(one), HashFolder(two));

  const ShardIndex index = ReadShardIndex(one);
  EXPECT_EQ(index.json["wids_version"], 1);
  EXPECT_EQ(index.json["__kind__"], "wids-shard-index-v1");
  EXPECT_EQ(index.shards.size(), 3u);
  EXPECT_EQ(index.num_samples, 9u);
  EXPECT_EQ(index.json["datasets"]["alpha"]["samples"],
            3);  // 0, 3, 6 (9 rejected)
  EXPECT_EQ(index.json["datasets"]["alpha"]["rejects"], 1);
  EXPECT_FALSE(index.json["options"].contains("threads"));
  EXPECT_TRUE(VerifyShards(one).ok());
  // The recorded SHA-256 (computed by the pipeline's hash stage while the
  // write stage went on with later samples) is that of the file on disk,
  // hashed here anew.
  const std::map<std::string, std::string> files = HashFolder(one);
  for (const nlohmann::json& shard : index.json["shardlist"]) {
    EXPECT_EQ(shard["sha256"].get<std::string>(),
              files.at(shard["url"].get<std::string>()));
  }
  ShardDataset dataset(one);
  EXPECT_EQ(dataset.size(), 9u);
  EXPECT_FALSE(dataset.Contains("tiny_004"));
  const Sample back = dataset.GetSample("tiny_007");
  const Sample expected = source.Convert(7);
  EXPECT_EQ(cv::norm(back.flow.flow, expected.flow.flow, cv::NORM_INF), 0.0);

  std::ifstream rejects(one / "rejects.jsonl");
  std::string line;
  std::vector<nlohmann::json> lines;
  while (std::getline(rejects, line))
    lines.push_back(nlohmann::json::parse(line));
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_EQ(lines[0]["key"], "tiny_004");
  EXPECT_EQ(lines[1]["key"], "tiny_009");
  EXPECT_NE(lines[0]["reason"].get<std::string>().find("synthetic corrupt"),
            std::string::npos);
  EXPECT_EQ(lines[0]["source_paths"][0], "scene/4.png");
  fs::remove_all(one);
  fs::remove_all(two);
}

TEST(RunShardPipeline, ResumeKeepsVerifiedShardsAndRewritesTheRest) {
  TinySource source(10, 0);
  const fs::path dir = TestDir("resume");
  RunShardPipeline(source, Options(dir, 2));
  const auto reference = HashFolder(dir);
  PipelineSummary again = RunShardPipeline(source, Options(dir, 1));
  EXPECT_EQ(again.shards_kept, 3u);
  EXPECT_EQ(again.shards_written, 0u);
  EXPECT_EQ(HashFolder(dir), reference);
  // The samples' flow_bound_invalidated (i), summed from the records of kept
  // shards too.
  EXPECT_EQ(again.flow_bound_invalidated, 45u);
  EXPECT_EQ(again.ToJson()["flow_bound_invalidated"], 45u);
  // Corrupt one shard, drop another's record, leave a stale temp file and a
  // shard outside the plan.
  {
    std::fstream f(dir / "tiny-000001.tar",
                   std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(600);
    f.put('X');
  }
  fs::remove(dir / "tiny-000002.tar.record.json");
  WriteFileBytes(dir / ".tiny-000000.tar.tmp-999", Bytes(10, 1));
  // A file named like a shard that no record lists is not ours: left alone.
  WriteFileBytes(dir / "tiny-000009.tar", Bytes(10, 1));
  again = RunShardPipeline(source, Options(dir, 2));
  EXPECT_EQ(again.shards_kept, 1u);
  EXPECT_EQ(again.shards_written, 2u);
  EXPECT_EQ(ReadFileBytes(dir / "tiny-000009.tar"), Bytes(10, 1));
  fs::remove(dir / "tiny-000009.tar");
  EXPECT_EQ(HashFolder(dir), reference);
  // Other options that select samples: a new plan, everything rewritten.
  PipelineOptions selected = Options(dir, 2);
  selected.selection_options = {{"follow_symlinks", true}};
  again = RunShardPipeline(source, selected);
  EXPECT_EQ(again.shards_kept, 0u);
  EXPECT_EQ(again.shards_written, 3u);
  // Another shard size is another conversion: refused naming both, unless
  // taken over; then the earlier plan's shards that the new one does not
  // list are removed.
  PipelineOptions other = Options(dir, 2);
  other.shard_samples = 5;
  const auto before = HashFolder(dir);
  try {
    RunShardPipeline(source, other);
    ADD_FAILURE() << "another shard size was accepted";
  } catch (const FolderConflict& e) {
    EXPECT_NE(std::string(e.what()).find("shard_samples 4 (asked: 5)"),
              std::string::npos)
        << e.what();
  }
  EXPECT_EQ(HashFolder(dir), before);
  other.take_over = true;
  again = RunShardPipeline(source, other);
  EXPECT_EQ(again.shards_kept, 0u);
  EXPECT_EQ(again.shards, 2u);
  EXPECT_FALSE(fs::exists(dir / "tiny-000002.tar"));
  EXPECT_FALSE(fs::exists(dir / "tiny-000002.tar.record.json"));
  EXPECT_TRUE(VerifyShards(dir).ok());
  fs::remove_all(dir);
}

TEST(RunShardPipeline, FilesItDidNotWriteAreNeverReplaced) {
  TinySource source(10, 0);
  const fs::path dir = TestDir("foreign");
  fs::create_directories(dir);
  WriteFileBytes(dir / "tiny-000001.tar", Bytes(7, 2));
  PipelineOptions options = Options(dir, 1);
  options.force = true;
  options.take_over = true;
  try {
    RunShardPipeline(source, options);
    ADD_FAILURE() << "a foreign file in the way was accepted";
  } catch (const FolderConflict& e) {
    EXPECT_NE(std::string(e.what()).find((dir / "tiny-000001.tar").string() +
                                         " is in the way"),
              std::string::npos)
        << e.what();
  }
  EXPECT_EQ(ReadFileBytes(dir / "tiny-000001.tar"), Bytes(7, 2));
  EXPECT_FALSE(fs::exists(dir / "plan.json"));
  fs::remove(dir / "tiny-000001.tar");
  // A plan.json or index.json that panconvert did not write, likewise.
  const Bytes mine(5, 'x');
  for (const char* name : {"plan.json", "index.json"}) {
    WriteFileBytes(dir / name, mine);
    EXPECT_THROW(RunShardPipeline(source, options), FolderConflict) << name;
    EXPECT_EQ(ReadFileBytes(dir / name), mine);
    fs::remove(dir / name);
  }
  fs::remove_all(dir);
}

TEST(RunShardPipeline, AnotherPrefixIsAnotherConversion) {
  TinySource source(6, 0);
  const fs::path dir = TestDir("prefix");
  RunShardPipeline(source, Options(dir, 1));
  PipelineOptions other = Options(dir, 1);
  other.prefix = "other";
  try {
    RunShardPipeline(source, other);
    ADD_FAILURE();
  } catch (const FolderConflict& e) {
    EXPECT_NE(std::string(e.what()).find("prefix tiny (asked: other)"),
              std::string::npos)
        << e.what();
  }
  EXPECT_TRUE(VerifyShards(dir).ok());  // the folder's index is untouched
  other.take_over = true;
  RunShardPipeline(source, other);
  EXPECT_FALSE(fs::exists(dir / "tiny-000000.tar"));
  EXPECT_TRUE(fs::exists(dir / "other-000000.tar"));
  fs::remove_all(dir);
}

TEST(RunShardPipeline, LockedFolderIsRefusedAtOnce) {
  TinySource source(2, 0);
  const fs::path dir = TestDir("locked");
  const OutputFolderLock other_run(dir, OutputFolderLock::Mode::kExclusive);
  EXPECT_THROW(RunShardPipeline(source, Options(dir, 1)), FolderLocked);
  EXPECT_FALSE(fs::exists(dir / "plan.json"));
  fs::remove_all(dir);
}

TEST(RunShardPipeline, CancelledKeepsPublishedShardsAndResumesIdentically) {
  TinySource source(19, 4);
  const fs::path reference = TestDir("cancel_reference");
  RunShardPipeline(source, Options(reference, 2));
  const fs::path dir = TestDir("cancelled");
  PipelineOptions options = Options(dir, 2);
  std::atomic<int> polls{0};
  options.cancelled = [&] { return ++polls > 10; };
  try {
    RunShardPipeline(source, options);
    ADD_FAILURE() << "not cancelled";
  } catch (const PipelineCancelled& e) {
    EXPECT_EQ(e.shards_total(), 5u);
    uint64_t records = 0;
    for (const auto& entry : fs::directory_iterator(dir)) {
      const std::string name = entry.path().filename().string();
      EXPECT_FALSE(IsTempFileName(name)) << name;
      records += name.ends_with(".record.json");
    }
    EXPECT_EQ(e.shards_complete(), records);
    EXPECT_LT(records, 5u);
    EXPECT_EQ(std::string(e.what()),
              std::to_string(records) +
                  " of 5 shards complete; run the same command again to "
                  "resume");
  }
  EXPECT_FALSE(fs::exists(dir / "index.json"));
  options.cancelled = nullptr;
  RunShardPipeline(source, options);
  EXPECT_EQ(HashFolder(dir), HashFolder(reference));
  fs::remove_all(dir);
  fs::remove_all(reference);
}

TEST(RunShardPipeline, FailModeStopsAtFirstBadSampleAndCleansUp) {
  TinySource source(10, 3);
  const fs::path dir = TestDir("fail");
  PipelineOptions options = Options(dir, 2);
  options.on_error = OnError::kFail;
  try {
    RunShardPipeline(source, options);
    FAIL();
  } catch (const FileError& e) {
    EXPECT_NE(std::string(e.what()).find("scene/2.png"), std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(fs::exists(dir / "index.json"));
  for (const auto& entry : fs::directory_iterator(dir)) {
    EXPECT_FALSE(IsTempFileName(entry.path().filename().string()))
        << entry.path();
  }
  fs::remove_all(dir);
}

TEST(RunShardPipeline, CancelViaProgress) {
  TinySource source(10, 0);
  const fs::path dir = TestDir("cancel");
  PipelineOptions options = Options(dir, 2);
  options.progress = [](const PipelineProgress& p) { return p.done < 5; };
  EXPECT_THROW(RunShardPipeline(source, options), PipelineCancelled);
  EXPECT_FALSE(fs::exists(dir / "index.json"));
  options.progress = nullptr;
  const PipelineSummary s = RunShardPipeline(source, options);
  EXPECT_EQ(s.shards_kept, 1u);
  fs::remove_all(dir);
}

TEST(RunShardPipeline, Hdf5FormatThreadIndependent) {
  TinySource source(9, 4);
  const fs::path one = TestDir("h5one"), two = TestDir("h5two");
  PipelineOptions options = Options(one, 1);
  options.format = ShardFormat::kHdf5;
  RunShardPipeline(source, options);
  options.out_dir = two;
  options.threads = 2;
  RunShardPipeline(source, options);
  EXPECT_EQ(HashFolder(one), HashFolder(two));
  EXPECT_TRUE(VerifyShards(one).ok()) << VerifyShards(one).ToJson().dump();
  ShardDataset dataset(one);
  EXPECT_EQ(dataset.size(), 7u);
  EXPECT_EQ(dataset.GetSample("tiny_008").meta["dataset"], "beta");
  fs::remove_all(one);
  fs::remove_all(two);
}

// Sample 1 comes back with the wrong key (a converter bug): a SampleError.
class WrongKeySource : public TinySource {
 public:
  WrongKeySource() : TinySource(3, 0) {}
  Sample Convert(size_t i) const override {
    Sample s = TinySource::Convert(i);
    if (i == 1) s.key = "other_key";
    return s;
  }
};

TEST(RunShardPipeline, SampleErrorsAreRejectsOrFileErrors) {
  WrongKeySource source;
  const fs::path dir = TestDir("wrongkey");
  PipelineSummary summary = RunShardPipeline(source, Options(dir, 2));
  EXPECT_EQ(summary.rejected_samples, 1u);
  PipelineOptions options = Options(dir, 2);
  options.on_error = OnError::kFail;
  options.force = true;
  try {
    RunShardPipeline(source, options);
    FAIL();
  } catch (const FileError& e) {
    EXPECT_EQ(e.path(), "scene/1.png");
    EXPECT_NE(std::string(e.what()).find("tiny_001"), std::string::npos)
        << e.what();
  }
  fs::remove_all(dir);
}

TEST(RunShardPipeline, EmptySourceGivesEmptyIndex) {
  TinySource source(0, 0);
  const fs::path dir = TestDir("empty");
  const PipelineSummary summary = RunShardPipeline(source, Options(dir, 2));
  EXPECT_EQ(summary.shards, 0u);
  const ShardIndex index = ReadShardIndex(dir);
  EXPECT_TRUE(index.shards.empty());
  EXPECT_TRUE(VerifyShards(dir).ok());
  fs::remove_all(dir);
}

TEST(RunShardPipeline, IoErrorNamesPath) {
  TinySource source(2, 0);
  const fs::path file = TestDir("ioerror");
  WriteFileBytes(file, Bytes(1, 0));  // a file where the folder should be
  EXPECT_THROW(RunShardPipeline(source, Options(file / "sub", 1)), IoError);
  fs::remove(file);
}

}  // namespace
}  // namespace panconvert

namespace panconvert {
namespace {

// Three workers, each converting every third shard, then the index step:
// byte-identical to one process; the index step refuses a missing worker.
TEST(RunShardPipeline, WorkerSplitThenIndexStepMatchesOneProcess) {
  TinySource source(23, 5);
  const fs::path single = TestDir("single"), split = TestDir("split");
  RunShardPipeline(source, Options(single, 2));

  using IndexStep = PipelineOptions::IndexStep;
  const auto worker = [&](uint64_t index, uint64_t count) {
    PipelineOptions options = Options(split, 1);
    options.owns_shard = [=](uint64_t s) { return s % count == index; };
    options.index_step = IndexStep::kSkip;
    return RunShardPipeline(source, options);
  };
  PipelineOptions index_only = Options(split, 1);
  index_only.index_step = IndexStep::kOnly;

  const PipelineSummary w0 = worker(0, 3);
  EXPECT_EQ(w0.shards_written, 2u);  // shards 0 and 3 of 6
  EXPECT_FALSE(fs::exists(split / "index.json"));
  worker(2, 3);
  try {
    RunShardPipeline(source, index_only);
    ADD_FAILURE() << "index step ran with worker 1 missing";
  } catch (const IoError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("2 of 6 planned shards"), std::string::npos) << what;
    EXPECT_NE(what.find("tiny-000001.tar"), std::string::npos) << what;
    EXPECT_NE(what.find("tiny-000004.tar"), std::string::npos) << what;
  }
  // A temp file of worker 1's shard (as if worker 1 were writing it now)
  // survives worker 0's rerun, which keeps its verified shards.
  const fs::path busy = split / ".tiny-000001.tar.tmp-999999";
  std::ofstream(busy) << "partial";
  const PipelineSummary again = worker(0, 3);
  EXPECT_EQ(again.shards_written, 0u);
  EXPECT_EQ(again.shards_kept, 2u);
  EXPECT_TRUE(fs::exists(busy));
  worker(1, 3);
  const PipelineSummary indexed = RunShardPipeline(source, index_only);
  EXPECT_EQ(indexed.shards_written, 0u);
  EXPECT_EQ(indexed.written_samples, 0u);  // every shard was a worker's
  EXPECT_EQ(indexed.kept_samples, 19u);
  EXPECT_FALSE(fs::exists(busy));  // stale once every worker is done
  EXPECT_EQ(HashFolder(single), HashFolder(split));
  fs::remove_all(single);
  fs::remove_all(split);
}

}  // namespace
}  // namespace panconvert
