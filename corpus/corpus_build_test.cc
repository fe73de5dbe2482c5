#include "corpus/corpus_build.h"

#include "core/sha256.h"
#include "evaluate/validation.h"
#include "formats/file_error.h"
#include "formats/shard_reader.h"
#include "formats/tar.h"
#include "pipeline/output_folder.h"
#include "readers/crestereo.h"
#include "readers/flyingchairs.h"
#include "readers/hypersim.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <unistd.h>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

// Two small synthetic datasets (flow and stereo) shared by the tests.
class CorpusBuildTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    data_ = new fs::path(fs::temp_directory_path() /
                         ("panconvert_corpus_" + std::to_string(::getpid())));
    fs::remove_all(*data_);
    SynthOptions synth;
    synth.seed = 5;
    synth.out = *data_ / "flyingchairs";
    synth.sequences = 5;
    FlyingChairsReader().Synth(synth);
    synth.out = *data_ / "crestereo";
    synth.sequences = 2;
    CreStereoReader().Synth(synth);
  }
  static void TearDownTestSuite() {
    fs::remove_all(*data_);
    delete data_;
  }

  static Recipe MakeRecipe() {
    const json doc = {
        {"recipe_version", 1},
        {"name", "test"},
        {"seed", 9},
        {"shard_samples", 2},
        {"stages", {"stage2", "stage3"}},
        {"augmentation",
         {{"stereo", {{"crop", {96, 128}}, {"dy_min", -8}, {"dy_max", 8}}}}},
        {"datasets",
         {{{"name", "flyingchairs"},
           {"root", "${DATA}/flyingchairs"},
           {"target_samples", 10},
           {"stages", {"stage2"}}},
          {{"name", "crestereo"},
           {"root", "${DATA}/crestereo"},
           {"augmentation", "stereo"},
           {"weight", 3.0},
           {"target_samples", 8},
           {"stages", {"stage2", "stage3"}}}}}};
    const std::string data = data_->string();
    return ParseRecipe(doc, "test", [data](const std::string& name) {
      return name == "DATA" ? std::optional<std::string>(data) : std::nullopt;
    });
  }

  static std::map<std::string, std::string> HashTree(const fs::path& dir) {
    std::map<std::string, std::string> out;
    for (const auto& entry : fs::recursive_directory_iterator(dir)) {
      if (!entry.is_regular_file()) continue;
      const Bytes bytes = ReadFileBytes(entry.path());
      out[fs::relative(entry.path(), dir).string()] =
          Sha256Hex(std::string_view(
              reinterpret_cast<const char*>(bytes.data()), bytes.size()));
    }
    return out;
  }

  static fs::path Out(const std::string& name) {
    const fs::path dir = *data_ / ("out_" + name);
    fs::remove_all(dir);
    return dir;
  }

  static fs::path* data_;
};
fs::path* CorpusBuildTest::data_ = nullptr;

TEST_F(CorpusBuildTest, OneProcessEqualsThreeWorkersPlusIndex) {
  const Recipe recipe = MakeRecipe();
  CorpusBuildOptions options;
  options.out_dir = Out("single");
  options.threads = 2;
  const json single = BuildCorpus(recipe, options);
  ASSERT_TRUE(fs::exists(options.out_dir / "corpus.json"));

  CorpusBuildOptions worker;
  worker.out_dir = Out("split");
  worker.step = CorpusBuildOptions::Step::kWorker;
  worker.num_workers = 3;
  worker.threads = 1;
  for (uint64_t i : {2, 0}) {
    worker.worker_index = i;
    BuildCorpus(recipe, worker);
  }
  CorpusBuildOptions index;
  index.out_dir = worker.out_dir;
  index.step = CorpusBuildOptions::Step::kIndex;
  EXPECT_THROW(BuildCorpus(recipe, index), IoError);  // worker 1 missing
  EXPECT_FALSE(fs::exists(worker.out_dir / "corpus.json"));
  worker.worker_index = 1;
  BuildCorpus(recipe, worker);
  BuildCorpus(recipe, index);
  EXPECT_EQ(HashTree(options.out_dir), HashTree(worker.out_dir));

  // Resume: a rerun keeps everything.
  const json again = BuildCorpus(recipe, options);
  for (const json& d : again["datasets"]) EXPECT_EQ(d["shards_written"], 0);

  std::ifstream in(options.out_dir / "corpus.json");
  const json corpus = json::parse(in);
  ASSERT_EQ(corpus["datasets"].size(), 2u);
  const json& chairs = corpus["datasets"][0];
  const json& cre = corpus["datasets"][1];
  EXPECT_EQ(chairs["name"], "flyingchairs");
  EXPECT_EQ(chairs["target_samples"], 10);
  EXPECT_GT(chairs["num_samples"].get<uint64_t>(), 0u);
  EXPECT_EQ(chairs["shardlist"][0]["url"],
            "flyingchairs/flyingchairs-000000.tar");
  EXPECT_EQ(corpus["stages"]["stage3"]["datasets"], json({"crestereo"}));
  const double n_chairs = chairs["num_samples"].get<double>();
  const double n_cre = cre["num_samples"].get<double>();
  EXPECT_NEAR(
      corpus["stages"]["stage2"]["probability"]["crestereo"].get<double>(),
      3 * n_cre / (3 * n_cre + n_chairs),
      1e-12);
  EXPECT_EQ(corpus["num_samples"].get<double>(), n_chairs + n_cre);
}

TEST_F(CorpusBuildTest, StereoSamplesAreAugmentedAndValidate) {
  const Recipe recipe = MakeRecipe();
  CorpusBuildOptions options;
  options.out_dir = Out("augmented");
  BuildCorpus(recipe, options);
  ShardDataset shards(options.out_dir / "crestereo");
  ASSERT_GT(shards.size(), 0u);
  int shifted = 0;
  for (size_t i = 0; i < shards.size(); ++i) {
    const Sample s = shards.GetSample(shards.keys()[i]);
    ASSERT_TRUE(s.meta.contains("augmentation")) << s.key;
    const json& rec = s.meta["augmentation"];
    const int k = rec["k"].get<int>();
    EXPECT_EQ(s.flow.flow.cols, k % 2 ? 96 : 128) << s.key;
    EXPECT_EQ(s.image0_ext, "png");
    shifted += rec["dy"].get<int>() != 0;
  }
  EXPECT_GT(shifted, 0);
  ShardDataset chairs(options.out_dir / "flyingchairs");
  EXPECT_FALSE(
      chairs.GetSample(chairs.keys()[0]).meta.contains("augmentation"));

  ValidationOptions validation;
  validation.threads = 2;
  const ValidationReport report =
      ValidateShards(options.out_dir / "crestereo", validation);
  EXPECT_FALSE(report.any_failed()) << report.Text();
  ASSERT_EQ(report.datasets.size(), 1u);
  EXPECT_GT(report.datasets[0].passed, 0u) << report.Text();
}

TEST_F(CorpusBuildTest, BadOptions) {
  const Recipe recipe = MakeRecipe();
  CorpusBuildOptions options;
  options.out_dir = Out("bad");
  options.step = CorpusBuildOptions::Step::kWorker;
  options.num_workers = 2;
  options.worker_index = 2;
  EXPECT_THROW(BuildCorpus(recipe, options), std::invalid_argument);
  options.step = CorpusBuildOptions::Step::kAll;
  options.worker_index = 0;
  EXPECT_THROW(BuildCorpus(recipe, options), std::invalid_argument);
}

TEST_F(CorpusBuildTest, FolderIsLockedOwnedAndCancellable) {
  const Recipe recipe = MakeRecipe();
  CorpusBuildOptions options;
  options.out_dir = Out("owned");
  {
    const OutputFolderLock other_run(options.out_dir,
                                     OutputFolderLock::Mode::kExclusive);
    EXPECT_THROW(BuildCorpus(recipe, options), FolderLocked);
  }
  {
    // Workers share the folder, but each index has one process.
    const OutputFolderLock worker(options.out_dir,
                                  OutputFolderLock::Mode::kShared);
    OutputFolderLock slot(options.out_dir, OutputFolderLock::Mode::kShared);
    slot.LockWorkerSlot(1);
    CorpusBuildOptions second = options;
    second.step = CorpusBuildOptions::Step::kWorker;
    second.num_workers = 2;
    second.worker_index = 1;
    EXPECT_THROW(BuildCorpus(recipe, second), FolderLocked);
    EXPECT_THROW(BuildCorpus(recipe, options), FolderLocked);
  }
  // A corpus.json panconvert did not write is never replaced.
  const std::string mine = "my corpus";
  std::ofstream(options.out_dir / "corpus.json") << mine;
  EXPECT_THROW(BuildCorpus(recipe, options), FolderConflict);
  std::ifstream in(options.out_dir / "corpus.json");
  std::string text((std::istreambuf_iterator<char>(in)),
                   std::istreambuf_iterator<char>());
  EXPECT_EQ(text, mine);
  fs::remove(options.out_dir / "corpus.json");
  // Cancelled while planning: nothing written.
  options.cancelled = [] { return true; };
  try {
    BuildCorpus(recipe, options);
    ADD_FAILURE() << "not cancelled";
  } catch (const PipelineCancelled& e) {
    EXPECT_NE(std::string(e.what()).find("0 of 2 datasets planned"),
              std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(fs::exists(options.out_dir / "build_plan.json"));
}

// A recipe's declared reader options reach the reader: Hypersim's "window"
// changes the pairs the corpus plans (a window of 1 keeps consecutive
// frames only), where the defaults alone would give the same plan for both.
TEST_F(CorpusBuildTest, RecipeOptionsReachTheReader) {
  SynthOptions synth;
  synth.seed = 5;
  synth.out = *data_ / "hypersim";
  synth.sequences = 1;
  synth.frames = 4;
  HypersimReader().Synth(synth);
  const auto recipe_with = [&](const json& options) {
    json dataset = {{"name", "hypersim"},
                    {"root", synth.out.string()},
                    {"target_samples", 4},
                    {"stages", {"stage2"}}};
    if (!options.is_null()) dataset["options"] = options;
    const json doc = {{"recipe_version", 1},
                      {"name", "hypersim_options"},
                      {"seed", 9},
                      {"shard_samples", 2},
                      {"stages", {"stage2"}},
                      {"datasets", {dataset}}};
    return ParseRecipe(doc, "hypersim_options", [](const std::string&) {
      return std::optional<std::string>();
    });
  };
  const Recipe defaults = recipe_with(json());
  const Recipe window1 = recipe_with({{"window", 1}});
  const auto by_default = OpenRecipeDataset(defaults, defaults.datasets.at(0));
  const auto narrow = OpenRecipeDataset(window1, window1.datasets.at(0));
  EXPECT_EQ(by_default->ByteOptions()["pairs"]["window"], 10);
  EXPECT_EQ(narrow->ByteOptions()["pairs"]["window"], 1);
  // 4 frames: pairs (i, i + 1) only, both directions, with window 1.
  EXPECT_LE(narrow->NumSamples(), 6u);
  EXPECT_LT(narrow->NumSamples(), by_default->NumSamples());
  std::printf("hypersim recipe: %zu samples with window 1, %zu by default\n",
              narrow->NumSamples(),
              by_default->NumSamples());
  for (size_t i = 0; i < narrow->NumSamples(); ++i) {
    const std::string key = narrow->Describe(i).key;
    const int frame0 = std::stoi(key.substr(key.size() - 9, 4));
    const int frame1 = std::stoi(key.substr(key.size() - 4));
    EXPECT_EQ(std::abs(frame0 - frame1), 1) << key;
  }
  // A name the reader does not declare is an error, not silently dropped.
  EXPECT_THROW(
      {
        const Recipe misspelt = recipe_with({{"windw", 1}});
        OpenRecipeDataset(misspelt, misspelt.datasets.at(0));
      },
      std::invalid_argument);
}

}  // namespace
}  // namespace panconvert
