#include "formats/shard_reader.h"

#include "core/sha256.h"
#include "formats/atomic_file.h"
#include "formats/file_error.h"
#include "formats/image.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <unistd.h>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

// A scratch path named after the process, so concurrent runs do not collide.
fs::path TempPath(const std::string& name) {
  return fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
}

Sample MakeSample(const std::string& key, int width, int height, float scale) {
  Sample s;
  s.key = key;
  cv::Mat image(height, width, CV_8UC3, cv::Scalar(10, 20, 30));
  s.image0 = EncodePng(image);
  s.image1 = EncodePng(image + cv::Scalar(1, 1, 1));
  s.flow.flow.create(height, width, CV_32FC2);
  s.flow.valid.create(height, width, CV_8UC1);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const bool ok = x > 0;
      s.flow.valid.at<uint8_t>(y, x) = ok ? kValid : kInvalid;
      s.flow.flow.at<cv::Vec2f>(y, x) =
          ok ? cv::Vec2f(scale * x, 0.5f) : cv::Vec2f(0, 0);
    }
  }
  s.meta = {{"dataset", "test"}, {"task", "flow"}, {"key", key}};
  return s;
}

class ShardFolder : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = TempPath(
        "panconvert_shard_reader_" +
        std::string(
            ::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    nlohmann::json shardlist = nlohmann::json::array();
    for (int shard = 0; shard < 2; ++shard) {
      std::vector<std::pair<std::string, Bytes>> members;
      for (int i = 0; i < 3; ++i) {
        const Sample s =
            MakeSample("k" + std::to_string(shard) + "_" + std::to_string(i),
                       6 + i,
                       4,
                       1.0f + shard);
        for (ShardMember& m : EncodeSampleMembers(
                 s, shard == 0 ? FlowCodec::kNpy : FlowCodec::kKitti16)) {
          members.emplace_back(m.name, m.Contents());
        }
      }
      const Bytes tar = MakeTar(members);
      const std::string url = "t-00000" + std::to_string(shard) + ".tar";
      WriteFileAtomically(dir_ / url, tar);
      shardlist.push_back(
          {{"url", url},
           {"nsamples", 3},
           {"bytes", tar.size()},
           {"sha256",
            Sha256Hex(std::string_view(
                reinterpret_cast<const char*>(tar.data()), tar.size()))}});
    }
    const std::string index =
        nlohmann::json{{"wids_version", 1}, {"shardlist", shardlist}}.dump();
    WriteFileAtomically(dir_ / "index.json", AsBytes(index));
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path dir_;
};

TEST_F(ShardFolder, RandomAccessByKey) {
  TarShardReader reader(dir_ / "t-000000.tar");
  EXPECT_EQ(reader.keys(), (std::vector<std::string>{"k0_0", "k0_1", "k0_2"}));
  const Sample s = reader.GetSample("k0_2");
  EXPECT_EQ(s.flow.width(), 8);
  EXPECT_EQ(s.flow.flow.at<cv::Vec2f>(1, 3), cv::Vec2f(3.0f, 0.5f));
  EXPECT_EQ(s.meta["key"], "k0_2");
  EXPECT_TRUE(reader.Contains("k0_1"));
  EXPECT_THROW(reader.GetSample("nope"), FileError);
  EXPECT_EQ(reader.Members("k0_0").size(), 5u);

  ShardDataset dataset(dir_);
  EXPECT_EQ(dataset.size(), 6u);
  const Sample k = dataset.GetSample("k1_1");  // kitti16 shard
  EXPECT_NEAR(k.flow.flow.at<cv::Vec2f>(2, 5)[0], 10.0f, 1.0 / 64);
  EXPECT_EQ(k.flow.valid.at<uint8_t>(2, 0), kInvalid);
}

TEST_F(ShardFolder, VerifyPassesAndNamesCorruptShards) {
  EXPECT_TRUE(VerifyShards(dir_).ok()) << VerifyShards(dir_).ToJson().dump();
  // Flip one byte of the second shard.
  {
    std::fstream f(dir_ / "t-000001.tar",
                   std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(700);
    char c = 0;
    f.read(&c, 1);
    f.seekp(700);
    c ^= 0x10;
    f.write(&c, 1);
  }
  VerifyReport report = VerifyShards(dir_);
  EXPECT_FALSE(report.ok());
  ASSERT_EQ(report.shards.size(), 2u);
  EXPECT_TRUE(report.shards[0].ok);
  EXPECT_FALSE(report.shards[1].ok);
  EXPECT_NE(report.shards[1].reason.find("t-000001.tar"), std::string::npos);
  EXPECT_NE(report.shards[1].reason.find("sha256"), std::string::npos);
  // Truncate the first.
  fs::resize_file(dir_ / "t-000000.tar", 1024);
  report = VerifyShards(dir_);
  EXPECT_FALSE(report.shards[0].ok);
  EXPECT_NE(report.shards[0].reason.find("truncated"), std::string::npos)
      << report.shards[0].reason;
  EXPECT_EQ(report.ToJson()["bad"], 2);
  fs::remove(dir_ / "index.json");
  EXPECT_FALSE(VerifyShards(dir_).index_error.empty());
}

TEST_F(ShardFolder, Inspect) {
  const InspectReport report = InspectShards(dir_);
  EXPECT_EQ(report.num_samples, 6u);
  EXPECT_EQ(report.num_shards, 2u);
  EXPECT_EQ(report.samples.at("test").at("flow"), 6u);
  EXPECT_EQ(report.image_sizes.at("7x4"), 2u);
  EXPECT_EQ(report.flow_codecs.at("kitti16"), 3u);
  // x = 0 is invalid: 3 of 24, 28, 32 pixels... per sample 4 invalid of 4 W.
  EXPECT_EQ(report.total_pixels, 2u * 4 * (6 + 7 + 8));
  EXPECT_EQ(report.valid_pixels, 2u * 4 * (5 + 6 + 7));
  EXPECT_GT(report.magnitude_percentiles.at("100"), 13.9);
  const nlohmann::json json = report.ToJson();
  EXPECT_TRUE(json.contains("valid_fraction"));
}

TEST_F(ShardFolder, CorpusFolderOfDatasets) {
  const fs::path corpus = dir_ / "corpus";
  for (const char* name : {"alpha", "beta"}) {
    fs::create_directories(corpus / name);
    for (const char* file : {"index.json", "t-000000.tar", "t-000001.tar"}) {
      fs::copy_file(dir_ / file, corpus / name / file);
    }
  }
  VerifyReport report = VerifyShards(corpus);
  EXPECT_TRUE(report.ok());
  ASSERT_EQ(report.shards.size(), 4u);
  EXPECT_EQ(report.shards[2].url, "beta/t-000000.tar");
  EXPECT_EQ(InspectShards(corpus).num_samples, 12u);
  fs::resize_file(corpus / "beta" / "t-000001.tar", 512);
  report = VerifyShards(corpus);
  EXPECT_FALSE(report.ok());
  EXPECT_FALSE(report.shards[3].ok);
  EXPECT_NE(report.shards[3].reason.find("beta"), std::string::npos);
}

TEST_F(ShardFolder, ResolvesWhatThePathNames) {
  EXPECT_EQ(ResolveShardTarget(dir_).kind, ShardTargetKind::kDataset);
  const ShardTarget index = ResolveShardTarget(dir_ / "index.json");
  EXPECT_EQ(index.kind, ShardTargetKind::kDataset);
  EXPECT_EQ(index.datasets, std::vector<fs::path>{dir_});
  EXPECT_EQ(ResolveShardTarget(dir_ / "t-000001.tar").kind,
            ShardTargetKind::kShardFile);
  // Missing paths and files that are no shards are input errors naming them.
  for (const fs::path& bad :
       {dir_ / "absent", dir_ / "absent.tar", dir_ / "notes.txt"}) {
    if (bad.extension() == ".txt") WriteFileAtomically(bad, AsBytes("x"));
    try {
      (void)ResolveShardTarget(bad);
      ADD_FAILURE() << bad;
    } catch (const FileError& e) {
      EXPECT_EQ(e.path(), bad);
    }
  }
  fs::create_directories(dir_ / "plain");
  EXPECT_THROW((void)ResolveShardTarget(dir_ / "plain"), FileError);
  EXPECT_FALSE(VerifyShards(dir_ / "absent").index_error.empty());
}

TEST_F(ShardFolder, ShardFileVerifiesAgainstItsIndexAndInspects) {
  const fs::path shard = dir_ / "t-000001.tar";
  VerifyReport report = VerifyShards(shard);
  EXPECT_TRUE(report.ok()) << report.ToJson().dump();
  ASSERT_EQ(report.shards.size(), 1u);
  EXPECT_EQ(report.shards[0].url, "t-000001.tar");
  const InspectReport inspect = InspectShards(shard);
  EXPECT_EQ(inspect.num_samples, 3u);
  EXPECT_EQ(inspect.num_shards, 1u);
  EXPECT_EQ(inspect.flow_codecs.at("kitti16"), 3u);
  // The index's sha256 catches a changed shard file; without an index the
  // file is checked for its structure alone.
  const fs::path copy = dir_ / "alone" / "t-000001.tar";
  fs::create_directories(copy.parent_path());
  fs::copy_file(shard, copy);
  EXPECT_TRUE(VerifyShards(copy).ok());
  fs::resize_file(copy, 700);
  report = VerifyShards(copy);
  EXPECT_FALSE(report.ok());
  EXPECT_TRUE(report.index_error.empty());
  fs::resize_file(shard, 1024);
  EXPECT_NE(VerifyShards(shard).shards.at(0).reason.find("truncated"),
            std::string::npos);
}

TEST_F(ShardFolder, CorpusJsonListsTheDatasetsInItsOrder) {
  const fs::path corpus = dir_ / "corpus";
  for (const char* name : {"alpha", "beta"}) {
    fs::create_directories(corpus / name);
    for (const char* file : {"index.json", "t-000000.tar", "t-000001.tar"}) {
      fs::copy_file(dir_ / file, corpus / name / file);
    }
  }
  // Without corpus.json: the sorted subfolders with an index.
  EXPECT_EQ(ResolveShardTarget(corpus).datasets,
            (std::vector<fs::path>{corpus / "alpha", corpus / "beta"}));
  WriteFileAtomically(
      corpus / "corpus.json",
      AsBytes(
          nlohmann::json{{"datasets",
                          {{{"name", "beta"}, {"index", "beta/index.json"}},
                           {{"name", "alpha"}, {"index", "alpha/index.json"}}}}}
              .dump()));
  for (const fs::path& path : {corpus, corpus / "corpus.json"}) {
    const ShardTarget target = ResolveShardTarget(path);
    EXPECT_EQ(target.kind, ShardTargetKind::kCorpus);
    EXPECT_EQ(target.datasets,
              (std::vector<fs::path>{corpus / "beta", corpus / "alpha"}));
  }
  EXPECT_EQ(OpenShards(ResolveShardTarget(corpus)).size(), 4u);
  // A corpus whose dataset index is unusable: named, an index error.
  fs::remove(corpus / "alpha" / "index.json");
  const VerifyReport report = VerifyShards(corpus);
  EXPECT_NE(report.index_error.find("alpha/index.json"), std::string::npos)
      << report.index_error;
  WriteFileAtomically(
      corpus / "corpus.json",
      AsBytes(nlohmann::json{{"datasets", {{{"index", "../x/index.json"}}}}}
                  .dump()));
  EXPECT_THROW((void)ResolveShardTarget(corpus), FileError);
}

TEST_F(ShardFolder, VerifyAndInspectReportProgressAndStopWhenAsked) {
  std::vector<ProgressUpdate> seen;
  const auto record = [&seen](const ProgressUpdate& u) {
    seen.push_back(u);
    return true;
  };
  const auto stop_after_one = [](const ProgressUpdate& u) {
    return u.done < 1;
  };
  InspectShards(dir_, 4, record);
  ASSERT_EQ(seen.size(), 5u);  // 0 of 4, then each sample
  EXPECT_EQ(seen.back().done, 4u);
  EXPECT_EQ(seen.back().total, 4u);  // --limit 4 of 6
  EXPECT_THROW(InspectShards(dir_, 0, stop_after_one), ProgressCancelled);

  seen.clear();
  fs::resize_file(dir_ / "t-000001.tar", 512);  // a bad shard is a reject
  VerifyShards(dir_, true, record);
  ASSERT_EQ(seen.size(), 3u);  // 0 of 2, then each shard
  EXPECT_EQ(seen.back().done, 2u);
  EXPECT_EQ(seen.back().total, 2u);
  EXPECT_EQ(seen.back().rejected, 1u);
  EXPECT_THROW(VerifyShards(dir_, true, stop_after_one), ProgressCancelled);
}

// Writes `members` as a tar shard at a scratch path; returns the path.
fs::path WriteShard(const std::string& name,
                    const std::vector<std::pair<std::string, Bytes>>& members) {
  const fs::path dir = TempPath("panconvert_hostile_shard");
  fs::create_directories(dir);
  const fs::path path = dir / name;
  WriteFileAtomically(path, MakeTar(members));
  return path;
}

std::string OpenError(const fs::path& path) {
  try {
    TarShardReader reader(path);
  } catch (const FileError& e) {
    return e.what();
  }
  return "";
}

TEST(TarShardReader, RefusesAKeyThatChangesInsideASample) {
  std::vector<std::pair<std::string, Bytes>> members;
  for (ShardMember& m :
       EncodeSampleMembers(MakeSample("k0", 4, 3, 1.0f), FlowCodec::kNpy)) {
    members.emplace_back(m.name, m.Contents());
  }
  // k0's members with one of k1 in the middle: k0 would be split in two.
  std::vector<std::pair<std::string, Bytes>> split = members;
  split.insert(split.begin() + 2, std::make_pair("k1.json", Bytes{'{', '}'}));
  const fs::path path = WriteShard("split.tar", split);
  const std::string error = OpenError(path);
  EXPECT_NE(error.find(path.string()), std::string::npos) << error;
  EXPECT_NE(error.find("sample 'k0': members are not consecutive"),
            std::string::npos)
      << error;

  // k0's json renamed to k1's: both keys are incomplete samples, and reading
  // either names the shard, the key and the missing member.
  std::vector<std::pair<std::string, Bytes>> renamed = members;
  ASSERT_EQ(renamed.back().first, "k0.json");
  renamed.back().first = "k1.json";
  const fs::path renamed_path = WriteShard("renamed.tar", renamed);
  const TarShardReader reader(renamed_path);
  EXPECT_EQ(reader.keys(), (std::vector<std::string>{"k0", "k1"}));
  try {
    (void)reader.GetSample("k0");
    ADD_FAILURE() << "k0 without json was accepted";
  } catch (const FileError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(renamed_path.string()), std::string::npos) << what;
    EXPECT_NE(what.find("sample 'k0': no json member"), std::string::npos)
        << what;
  }
  EXPECT_THROW((void)reader.GetSample("k1"), FileError);
  fs::remove_all(path.parent_path());
}

TEST(TarShardReader, RefusesKeysAndExtensionsTheWriterCannotProduce) {
  const std::vector<std::string> names = {
      "a/b.json",                      // a folder
      "k.x/y.json",                    // a folder hidden in the extension
      "Up.json",                       // not [a-z0-9_]
      "k\xff\xfe.json",                // not UTF-8
      "k\x1b[2J.json",                 // a terminal escape
      std::string(91, 'k') + ".json",  // longer than 90
      "k.JSON",
      "k.json.",
      "k..json",
      ".json",
      "nodot",
  };
  for (const std::string& name : names) {
    const fs::path path =
        WriteShard("hostile.tar", {std::make_pair(name, Bytes{'{', '}'})});
    const std::string error = OpenError(path);
    EXPECT_NE(error.find(path.string()), std::string::npos) << name;
    EXPECT_NE(error.find("is not KEY.ext"), std::string::npos)
        << name << ": " << error;
    // The reason is plain ASCII, whatever the name held.
    for (const char c : error) {
      EXPECT_TRUE(c >= 0x20 && c < 0x7f) << name << ": " << error;
    }
    // verify reports it per shard; its JSON serialises.
    const Bytes tar = ReadFileBytes(path);
    const nlohmann::json shard = {
        {"url", "hostile.tar"},
        {"nsamples", 1},
        {"bytes", tar.size()},
        {"sha256",
         Sha256Hex(std::string_view(reinterpret_cast<const char*>(tar.data()),
                                    tar.size()))}};
    WriteFileAtomically(
        path.parent_path() / "index.json",
        AsBytes(nlohmann::json{{"wids_version", 1}, {"shardlist", {shard}}}
                    .dump()));
    const VerifyReport report = VerifyShards(path.parent_path());
    ASSERT_EQ(report.shards.size(), 1u);
    EXPECT_FALSE(report.ok());
    EXPECT_NE(report.shards[0].reason.find("is not KEY.ext"), std::string::npos)
        << report.shards[0].reason;
    EXPECT_NO_THROW((void)report.ToJson().dump()) << name;
    fs::remove_all(path.parent_path());
  }
}

TEST(ShardIndex, RefusesEscapingUrls) {
  const fs::path dir = TempPath("panconvert_shard_index_test");
  fs::create_directories(dir);
  WriteFileAtomically(
      dir / "index.json",
      AsBytes(std::string(
          R"({"wids_version":1,"shardlist":[{"url":"../x.tar","nsamples":1}]})")));
  EXPECT_THROW(ReadShardIndex(dir), FileError);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace panconvert
