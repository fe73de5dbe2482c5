#include "readers/reader.h"

#include "core/disparity.h"
#include "core/disparity_levels.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/test_util.h"
#include "readers/dynamic_replica.h"
#include "readers/flyingchairs.h"
#include "readers/reader_test_util.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <set>
#include <string>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

TEST(DatasetReader, ParsesTaskLists) {
  EXPECT_EQ(ParseTaskList("flow"), std::set<TaskKind>{TaskKind::kFlow});
  EXPECT_EQ(ParseTaskList("stereo,posed,flow"),
            (std::set<TaskKind>{
                TaskKind::kFlow, TaskKind::kStereo, TaskKind::kPosed}));
  EXPECT_THROW(ParseTaskList("flow,depth"), std::invalid_argument);
  EXPECT_THROW(ParseTaskList(""), std::invalid_argument);
  EXPECT_THROW(ParseTaskList("flow,"), std::invalid_argument);
}

TEST(DatasetReader, ChecksChoicesAndNamesTheAcceptedOnes) {
  EXPECT_NO_THROW(CheckChoice("tartanair", "split", "", {"Easy", "Hard"}));
  EXPECT_NO_THROW(CheckChoice("tartanair", "split", "Hard", {"Easy", "Hard"}));
  try {
    CheckChoice("tartanair", "split", "Medium", {"Easy", "Hard"});
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("Easy, Hard"), std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("Medium"), std::string::npos);
  }
}

TEST(DatasetReader, KeepsPngAndPpmBytesAndEncodesPgmToPng) {
  const fs::path dir = testing::TestDir();
  cv::Mat image(5, 7, CV_8UC3);
  cv::randu(image, 0, 255);
  const Bytes png = EncodePng(image);
  WriteFileBytes(dir / "a.png", png);
  const Bytes ppm = EncodePnm(image);
  WriteFileBytes(dir / "a.ppm", ppm);
  cv::Mat gray;
  cv::extractChannel(image, gray, 0);
  WriteFileBytes(dir / "a.pgm", EncodePnm(gray));

  const SampleImage kept = ReadSampleImage(dir / "a.png");
  EXPECT_EQ(kept.bytes, png);
  EXPECT_EQ(kept.ext, "png");
  EXPECT_EQ(kept.size, cv::Size(7, 5));
  EXPECT_FALSE(kept.reencoded);

  const SampleImage kept_ppm = ReadSampleImage(dir / "a.ppm");
  EXPECT_EQ(kept_ppm.bytes, ppm);
  EXPECT_EQ(kept_ppm.ext, "ppm");
  EXPECT_EQ(kept_ppm.size, cv::Size(7, 5));
  EXPECT_FALSE(kept_ppm.reencoded);

  const SampleImage converted = ReadSampleImage(dir / "a.pgm");
  EXPECT_EQ(converted.ext, "png");
  EXPECT_TRUE(converted.reencoded);
  const cv::Mat decoded = DecodeImage(converted.bytes, "a.png");
  EXPECT_EQ(cv::norm(decoded, gray, cv::NORM_INF), 0.0);

  WriteFileBytes(dir / "bad.png", Bytes(png.begin(), png.begin() + 20));
  EXPECT_THROW(ReadSampleImage(dir / "bad.png"), FileError);
  EXPECT_THROW(ReadSampleImage(dir / "missing.png"), FileError);
  // A PPM stored as it is holds nothing but the pixels after its header.
  Bytes trailing = ppm;
  trailing.push_back(0);
  WriteFileBytes(dir / "trailing.ppm", trailing);
  testing::ExpectFileError([&] { ReadSampleImage(dir / "trailing.ppm"); },
                           "trailing.ppm",
                           "1 bytes after the 105-byte PPM payload");
  fs::remove_all(dir);
}

TEST(DatasetReader, RelativePathsStayInsideTheRoot) {
  EXPECT_EQ(RelativeToRoot("/data/x", "/data/x/a/b.png"), "a/b.png");
  EXPECT_EQ(RelativeToRoot("/data/x/", "/data/x/./a/../c.png"), "c.png");
  EXPECT_THROW(RelativeToRoot("/data/x", "/data/y/a.png"), FileError);
  EXPECT_THROW(RelativeToRoot("/data/x", "/data/x"), FileError);
}

TEST(DatasetReader, ListsFoldersSortedAndChecksRoots) {
  const fs::path dir = testing::TestDir();
  for (const char* name : {"b.txt", "a.txt", "c.png"}) {
    std::ofstream(dir / name) << "x";
  }
  const auto all = ListDirectory(dir);
  ASSERT_EQ(all.size(), 3u);
  EXPECT_EQ(all[0].filename(), "a.txt");
  EXPECT_EQ(all[2].filename(), "c.png");
  const auto txt = ListDirectory(
      dir, [](const std::string& name) { return name.ends_with(".txt"); });
  EXPECT_EQ(txt.size(), 2u);
  EXPECT_THROW(ListDirectory(dir / "nope"), FileError);
  EXPECT_THROW(CheckDatasetRoot(dir / "nope", "x"), FileError);
  EXPECT_THROW(CheckDatasetRoot(dir / "a.txt", "x"), FileError);
  EXPECT_THROW(CheckDatasetRoot("", "x"), std::invalid_argument);
  EXPECT_NO_THROW(CheckDatasetRoot(dir, "x"));
  fs::remove_all(dir);
}

// The root rule (--follow-symlinks): a dataset tree with a link to
// a file and a link to a folder outside it, and harmless links inside it.
struct LinkedTree {
  fs::path root, outside;
  explicit LinkedTree(const fs::path& base)
      : root(base / "root"), outside(base / "outside") {
    fs::create_directories(root / "sub");
    fs::create_directories(outside / "dir");
    std::ofstream(root / "inside.txt") << "x";
    std::ofstream(outside / "secret.txt") << "secret";
    std::ofstream(outside / "dir" / "f.txt") << "secret";
    fs::create_symlink(outside / "secret.txt", root / "link_file");
    fs::create_symlink(outside / "dir", root / "link_dir");
    fs::create_symlink("../inside.txt", root / "sub" / "link_inside");
    fs::create_directory_symlink("sub", root / "link_sub");
  }
};

std::string InsideRootError(const fs::path& root, const fs::path& path) {
  try {
    CheckInsideRoot(root, path);
  } catch (const FileError& e) {
    return e.what();
  }
  return "";
}

TEST(DatasetReader, RootRuleRefusesLinksThatLeaveTheRoot) {
  const fs::path base = testing::TestDir();
  const LinkedTree tree(base);
  // The directory walk lists names only: links are listed like any entry.
  const auto entries = ListDirectory(tree.root);
  ASSERT_EQ(entries.size(), 5u);
  EXPECT_EQ(entries[1].filename(), "link_dir");

  for (const fs::path& ok : {tree.root / "inside.txt",
                             tree.root / "sub" / "link_inside",
                             tree.root / "link_sub" / "link_inside",
                             tree.root / "not_there.png",
                             tree.root / "sub" / ".." / "inside.txt"}) {
    EXPECT_EQ(InsideRootError(tree.root, ok), "") << ok;
  }
  for (const fs::path& bad : {tree.root / "link_file",
                              tree.root / "link_dir" / "f.txt",
                              tree.root / "link_dir" / "missing.txt",
                              tree.root / ".." / "outside" / "secret.txt",
                              fs::path("/etc/passwd")}) {
    const std::string error = InsideRootError(tree.root, bad);
    EXPECT_NE(error.find(bad.string()), std::string::npos) << error;
    EXPECT_NE(error.find("outside the dataset root " +
                         fs::canonical(tree.root).string()),
              std::string::npos)
        << error;
    EXPECT_NE(error.find("--follow-symlinks"), std::string::npos) << error;
  }
  // A linked root is resolved first: its own files are inside it.
  fs::create_directory_symlink(tree.root, base / "root_link");
  EXPECT_EQ(
      InsideRootError(base / "root_link", base / "root_link" / "inside.txt"),
      "");
  EXPECT_NE(
      InsideRootError(base / "root_link", base / "root_link" / "link_file"),
      "");
  fs::remove_all(base);
}

// Samples whose source files are given; Convert returns an empty sample.
class ListedSource : public SampleSource {
 public:
  explicit ListedSource(std::vector<std::string> files)
      : files_(std::move(files)) {}
  size_t NumSamples() const override { return files_.size(); }
  PlannedSample Describe(size_t i) const override {
    PlannedSample planned;
    planned.key = "s" + std::to_string(i);
    planned.source_paths = {files_.at(i)};
    return planned;
  }
  Sample Convert(size_t i) const override {
    Sample sample;
    sample.key = Describe(i).key;
    return sample;
  }

 private:
  std::vector<std::string> files_;
};

TEST(DatasetReader, ConfineToRootRejectsSamplesThatReadOutside) {
  const fs::path base = testing::TestDir();
  const LinkedTree tree(base);
  ReaderOptions options;
  options.root = tree.root;
  const auto source = ConfineToRoot(
      std::make_unique<ListedSource>(std::vector<std::string>{
          "inside.txt", "link_file", "link_dir/f.txt", "sub/link_inside"}),
      options);
  ASSERT_EQ(source->NumSamples(), 4u);
  EXPECT_EQ(source->Describe(1).key, "s1");  // enumeration is unaffected
  EXPECT_EQ(source->Convert(0).key, "s0");
  EXPECT_EQ(source->Convert(3).key, "s3");
  for (const size_t i : {size_t{1}, size_t{2}}) {
    try {
      (void)source->Convert(i);
      ADD_FAILURE() << "sample " << i << " read outside the root";
    } catch (const FileError& e) {
      EXPECT_EQ(e.path(), tree.root / source->Describe(i).source_paths[0]);
    }
  }
  // --follow-symlinks: the reader's own source, unchanged.
  options.follow_symlinks = true;
  auto raw =
      std::make_unique<ListedSource>(std::vector<std::string>{"link_file"});
  const SampleSource* raw_pointer = raw.get();
  const auto followed = ConfineToRoot(std::move(raw), options);
  EXPECT_EQ(followed.get(), raw_pointer);
  EXPECT_EQ(followed->Convert(0).key, "s0");
  fs::remove_all(base);
}

// Files in plain folders are checked without resolving their paths, and a
// folder known to be plain does not vouch for the files in it: a link in a
// folder checked before is still resolved, and refused when it leaves.
TEST(DatasetReader, ConfineToRootChecksEachFileOfAKnownFolder) {
  const fs::path base = testing::TestDir();
  const LinkedTree tree(base);
  fs::create_directories(tree.root / "sub" / "deeper");
  std::ofstream(tree.root / "sub" / "plain.txt") << "x";
  std::ofstream(tree.root / "sub" / "deeper" / "plain.txt") << "x";
  fs::create_symlink(tree.outside / "secret.txt", tree.root / "sub" / "out");
  fs::create_symlink(tree.outside / "dir", tree.root / "sub" / "out_dir");
  ReaderOptions options;
  options.root = tree.root;
  const std::vector<std::string> files = {"sub/plain.txt",
                                          "sub/deeper/plain.txt",
                                          "sub/out",
                                          "sub/out_dir/f.txt",
                                          "link_sub/plain.txt",
                                          "sub/../link_file",
                                          "sub/not_there.png",
                                          "sub/deeper/../plain.txt"};
  const auto source =
      ConfineToRoot(std::make_unique<ListedSource>(files), options);
  const std::set<size_t> outside = {2, 3, 5};
  for (size_t i = 0; i < files.size(); ++i) {
    if (outside.count(i) == 0) {
      EXPECT_NO_THROW((void)source->Convert(i)) << files[i];
      continue;
    }
    try {
      (void)source->Convert(i);
      ADD_FAILURE() << files[i] << " was read";
    } catch (const FileError& e) {
      EXPECT_EQ(e.path(), tree.root / files[i]);
      EXPECT_NE(std::string(e.what()).find("outside the dataset root"),
                std::string::npos)
          << e.what();
    }
  }
  fs::remove_all(base);
}

// Two real readers on their synthetic layouts: FlyingChairs (a flat data/
// folder and its split list) with data/ linked in from elsewhere, and Dynamic
// Replica (image paths listed in frame_annotations_<split>.jgz) with one
// listed image linked to a file outside.
TEST(DatasetReader, ReadersRejectSamplesLinkedFromOutsideTheRoot) {
  const fs::path base = testing::TestDir();
  {
    const fs::path root = base / "chairs" / "FlyingChairs_release";
    SynthOptions synth;
    synth.out = root;
    synth.frames = 2;
    FlyingChairsReader().Synth(synth);
    fs::create_directories(base / "elsewhere");
    fs::rename(root / "data", base / "elsewhere" / "data");
    fs::create_directory_symlink(base / "elsewhere" / "data", root / "data");
    ReaderOptions options;
    options.root = base / "chairs";
    const auto source = FlyingChairsReader().Open(options);
    ASSERT_GT(source->NumSamples(), 0u);
    for (size_t i = 0; i < source->NumSamples(); ++i) {
      try {
        (void)source->Convert(i);
        ADD_FAILURE() << "flyingchairs sample " << i << " was read";
      } catch (const FileError& e) {
        EXPECT_NE(std::string(e.what()).find("outside the dataset root"),
                  std::string::npos)
            << e.what();
        EXPECT_NE(e.path().string().find("FlyingChairs_release/data/"),
                  std::string::npos)
            << e.path();
      }
    }
    options.follow_symlinks = true;
    const auto followed = FlyingChairsReader().Open(options);
    EXPECT_NO_THROW((void)followed->Convert(0));
  }
  {
    const fs::path root = base / "dynamic_replica";
    SynthOptions synth;
    synth.out = root;
    synth.frames = 2;
    DynamicReplicaReader().Synth(synth);
    ReaderOptions options;
    options.root = root;
    auto source = DynamicReplicaReader().Open(options);
    ASSERT_GT(source->NumSamples(), 1u);
    const std::string linked = source->Describe(0).source_paths.at(0);
    fs::create_directories(base / "elsewhere_dr");
    const fs::path target = base / "elsewhere_dr" / "image.png";
    fs::rename(root / linked, target);
    fs::create_symlink(target, root / linked);
    source = ConfineToRoot(std::move(source), options);
    size_t refused = 0;
    for (size_t i = 0; i < source->NumSamples(); ++i) {
      const auto& paths = source->Describe(i).source_paths;
      if (std::find(paths.begin(), paths.end(), linked) == paths.end()) {
        continue;
      }
      try {
        (void)source->Convert(i);
        ADD_FAILURE() << "dynamic_replica sample " << i << " was read";
      } catch (const FileError& e) {
        EXPECT_EQ(e.path(), root / linked);
        EXPECT_NE(std::string(e.what()).find(target.string()),
                  std::string::npos)
            << e.what();
        ++refused;
      }
    }
    EXPECT_GE(refused, 1u);
  }
  fs::remove_all(base);
}

// Every reader option that selects samples is in the identity a plan
// records, files by the hash of their content (not where they lie).
TEST(DatasetReader, DamagedArchiveUnderTheRootIsOnePlannedReject) {
  const fs::path root = testing::TestDir() / "chairs_damaged";
  SynthOptions synth;
  synth.out = root;
  synth.frames = 2;
  FlyingChairsReader().Synth(synth);
  ReaderOptions options;
  options.root = root;
  const size_t good = FlyingChairsReader().Open(options)->NumSamples();
  ASSERT_GT(good, 0u);
  WriteFileBytes(root / "Extra.zip", Bytes{'P', 'K', 3, 4, 0});
  const auto source = FlyingChairsReader().Open(options);
  ASSERT_EQ(source->NumSamples(), good + 1);
  EXPECT_NO_THROW((void)source->Convert(0));
  const PlannedSample reject = source->Describe(good);
  EXPECT_EQ(reject.key, "extra_zip_unreadable");
  EXPECT_EQ(reject.dataset, "flyingchairs");
  EXPECT_EQ(reject.source_paths, std::vector<std::string>{"Extra.zip"});
  EXPECT_EQ(reject.group, source->Describe(good - 1).group);
  ASSERT_NE(reject.planning_error, nullptr);
  testing::ExpectFileError([&] { (void)source->Convert(good); },
                           "Extra.zip",
                           "this one reject stands for them");
}

TEST(DatasetReader, IdentityRecordsEveryOptionAndFileContent) {
  const fs::path dir = testing::TestDir();
  fs::create_directories(dir / "a");
  fs::create_directories(dir / "b");
  std::ofstream(dir / "a" / "split.txt") << "1\n2\n";
  std::ofstream(dir / "b" / "split.txt") << "1\n2\n";
  ReaderOptions options;
  options.split_file = dir / "a" / "split.txt";
  const nlohmann::json base = ReaderIdentityJson(options);
  EXPECT_EQ(base["follow_symlinks"], false);
  EXPECT_EQ(base["split_file"]["file"], "split.txt");
  EXPECT_EQ(base["pairs_file"], "");
  options.split_file = dir / "b" / "split.txt";
  EXPECT_EQ(ReaderIdentityJson(options), base);  // same content elsewhere
  const auto differs = [&](auto change) {
    ReaderOptions changed = options;
    change(changed);
    return ReaderIdentityJson(changed) != base;
  };
  EXPECT_TRUE(differs([](ReaderOptions& o) { o.follow_symlinks = true; }));
  EXPECT_TRUE(differs([](ReaderOptions& o) { o.tasks = {TaskKind::kFlow}; }));
  EXPECT_TRUE(differs([](ReaderOptions& o) { o.split = "val"; }));
  EXPECT_TRUE(differs([](ReaderOptions& o) { o.pass = "final"; }));
  EXPECT_TRUE(differs([](ReaderOptions& o) { o.camera = "left"; }));
  EXPECT_TRUE(differs([](ReaderOptions& o) { o.limit = 3; }));
  EXPECT_TRUE(differs([](ReaderOptions& o) { o.seed = 1; }));
  EXPECT_TRUE(differs(
      [&](ReaderOptions& o) { o.exclusion_file = dir / "a" / "split.txt"; }));
  EXPECT_FALSE(differs([](ReaderOptions& o) { o.root = "/elsewhere"; }));
  ReaderOptions with_pairs = options;
  with_pairs.declared["pairs_file"] = (dir / "a" / "split.txt").string();
  EXPECT_NE(ReaderIdentityJson(with_pairs), base);
  ReaderOptions with_window = options;
  with_window.declared["window"] = 3;
  EXPECT_EQ(ReaderIdentityJson(with_window).at("options").at("window"), 3);
  std::ofstream(dir / "b" / "split.txt") << "1\n1\n";
  EXPECT_NE(ReaderIdentityJson(options), base);  // other content
  with_pairs.declared["pairs_file"] = (dir / "missing.jsonl").string();
  EXPECT_THROW(ReaderIdentityJson(with_pairs), FileError);
  fs::remove_all(dir);
}

// The bound of a 1x600 field is 1200 px: 1100 stays valid (RAFT's 1000
// would drop it), 1200 and beyond are invalid and counted; NaN and pixels
// invalid before are invalid but not the bound's.
TEST(DatasetReader, FinalizeMarksNonFiniteAndLargeFlowInvalid) {
  FlowField field;
  field.flow = cv::Mat(1, 600, CV_32FC2, cv::Scalar(0.5f, 0.5f));
  field.flow.at<cv::Vec2f>(0, 0) = {1.5f, -2.0f};
  field.flow.at<cv::Vec2f>(0, 1) = {NAN, 0.0f};
  field.flow.at<cv::Vec2f>(0, 2) = {1100.0f, -1199.0f};
  field.flow.at<cv::Vec2f>(0, 3) = {0.0f, -1200.0f};
  field.flow.at<cv::Vec2f>(0, 4) = {3.0f, 4.0f};
  field.flow.at<cv::Vec2f>(0, 5) = {5000.0f, 0.0f};
  field.flow.at<cv::Vec2f>(0, 6) = {INFINITY, 0.0f};
  field.flow.at<cv::Vec2f>(0, 7) = {3000.0f, 0.0f};
  field.valid = cv::Mat(1, 600, CV_8UC1, cv::Scalar(kValid));
  field.valid.at<uint8_t>(0, 4) = kInvalid;
  field.valid.at<uint8_t>(0, 7) = kInvalid;
  FinalizeFlowField(field);
  const uint8_t expected[] = {kValid,
                              kInvalid,
                              kValid,
                              kInvalid,
                              kInvalid,
                              kInvalid,
                              kInvalid,
                              kInvalid};
  for (int x = 0; x < 8; ++x) {
    EXPECT_EQ(field.valid.at<uint8_t>(0, x), expected[x]) << x;
    if (expected[x] == kInvalid) {
      EXPECT_EQ(field.flow.at<cv::Vec2f>(0, x), cv::Vec2f(0.0f, 0.0f)) << x;
    }
  }
  EXPECT_EQ(field.flow.at<cv::Vec2f>(0, 0), cv::Vec2f(1.5f, -2.0f));
  EXPECT_EQ(field.bound_invalidated, 2u);  // x = 3 and x = 5
  Sample sample;
  sample.flow = field;
  RecordFlowBound(sample);
  EXPECT_EQ(sample.meta["flow_bound_px"], 1200.0);
  EXPECT_EQ(sample.meta["flow_bound_invalidated"], 2);
}

// The stereo readers skip FinalizeFlowField after DisparityToFlow: on every
// kind of value, at every SIMD level, it must not change a bit.
TEST(DatasetReader, DisparityFlowIsAlreadyFinal) {
  // A 1 x 1000 map: the bound is 2000 px.
  const double below = std::nextafter(2000.0f, 0.0f);
  std::vector<double> values = {0.0,
                                -0.0,
                                std::numeric_limits<float>::denorm_min(),
                                -1.0,
                                NAN,
                                INFINITY,
                                -INFINITY,
                                below,
                                2000.0,
                                std::nextafter(2000.0f, 4000.0f),
                                1999.9999999,  // float32 rounds it to 2000
                                1e30,
                                1e300};  // beyond float32: inf
  uint32_t state = 12345;
  while (values.size() < 1000) {
    state = state * 1664525u + 1013904223u;
    values.push_back((state >> 8) * (4000.0 / (1 << 24)) - 100.0);
  }
  const cv::Mat as_double(
      1, static_cast<int>(values.size()), CV_64F, values.data());
  cv::Mat as_float;
  as_double.convertTo(as_float, CV_32F);
  for (int level : {0, 1}) {
    if (level > internal::WidestDisparityKernelLevel()) {
      std::printf("level %d not available on this processor or build\n", level);
      continue;
    }
    for (const cv::Mat& disparity : {as_double, as_float}) {
      for (StereoReference reference :
           {StereoReference::kLeft, StereoReference::kRight}) {
        for (bool zero_is_valid : {false, true}) {
          DisparityToFlowOptions options;
          options.zero_is_valid = zero_is_valid;
          const FlowField converted = internal::DisparityToFlowAtKernelLevel(
              level, disparity, reference, options);
          testing::ExpectFinalizeChangesNothing(
              converted,
              "level " + std::to_string(level) + ", " +
                  std::to_string(disparity.depth()));
          EXPECT_GT(converted.bound_invalidated, 0u);
        }
      }
    }
  }
}

// An entry made a planned reject converts by throwing the recorded error,
// with the consequence appended; the others convert and record the bound.
TEST(DatasetReader, PlanningRejectsThrowTheirRecordedError) {
  struct Entry {
    PlannedSample planned;
  };
  // A reader whose enumeration is a fixed list and whose samples are all
  // zero flow at 3x4.
  class ListReader final : public EntryReader<Entry> {
   public:
    explicit ListReader(std::vector<Entry> entries)
        : EntryReader(Spec()), entries_(std::move(entries)) {}

   protected:
    // A flow reader with no choices, options or generator.
    static ReaderSpec Spec() {
      ReaderSpec spec;
      spec.name = "list";
      spec.display_name = "List";
      spec.tasks = {TaskKind::kFlow};
      spec.layout = "a list";
      return spec;
    }
    std::vector<Entry> Enumerate(const ReaderOptions&) const override {
      return entries_;
    }
    SampleParts Convert(const Entry&) const override {
      SampleParts parts;
      parts.flow.flow = cv::Mat(4, 3, CV_32FC2, cv::Scalar(0.0f, 0.0f));
      parts.flow.valid = cv::Mat(4, 3, CV_8UC1, cv::Scalar(255));
      parts.image0.size = parts.image1.size = cv::Size(3, 4);
      return parts;
    }

   private:
    std::vector<Entry> entries_;
  };
  std::vector<Entry> entries(3);
  entries[0].planned.key = "a";
  entries[1].planned.key = "b";
  entries[2].planned.key = "c";
  RejectEntriesFrom(entries, 2, FileError("x/calib.txt", "bad"), "calib.txt");
  PlannedSample lost;
  lost.key = "d_unreadable";
  lost.source_paths = {"/elsewhere/pose.txt"};  // given outside the root
  AppendPlanningRejects(
      entries,
      {PlanningReject(lost, FileError("x/pose.txt", "truncated"), "lost")});
  const ListReader reader(std::move(entries));
  ReaderOptions options;
  options.root = fs::temp_directory_path();
  // Open confines to the root: that must not mask a planned reject's own
  // reason.
  const std::unique_ptr<SampleSource> source = reader.Open(options);
  const Sample a = source->Convert(0);
  EXPECT_EQ(a.meta["dataset"], "list");
  EXPECT_EQ(a.meta["flow_bound_px"], 8.0);
  EXPECT_EQ(a.meta["flow_bound_invalidated"], 0);
  EXPECT_NO_THROW(source->Convert(1));
  testing::ExpectFileError([&] { source->Convert(2); }, "x/calib.txt", "bad");
  EXPECT_EQ(source->Describe(2).key, "c");
  EXPECT_EQ(source->Describe(2).source_paths,
            std::vector<std::string>{"calib.txt"});
  testing::ExpectFileError(
      [&] { source->Convert(3); }, "x/pose.txt", "truncated; lost");
  // An enumeration that finds nothing is a FileError naming the root.
  testing::ExpectFileError([&] { ListReader({}).Open(options); },
                           options.root.string(),
                           "holds no List sample");
}

// A view whose load throws FileError takes no part in pair selection; its
// reject names the file and the frames it could have been paired with.
TEST(DatasetReader, PairSelectionDropsUnreadableViews) {
  PinholeCamera camera;
  camera.width = 32;
  camera.height = 24;
  camera.fx = camera.fy = 30.0;
  camera.cx = 15.5;
  camera.cy = 11.5;
  auto load = [&](int frame) {
    if (frame == 2) throw FileError("seq/depth_2.npy", "truncated");
    PosedView view;
    view.camera = camera;
    view.cam_from_world.translation = Vector3d(0.02 * frame, 0.0, 0.0);
    view.depth = cv::Mat(24, 32, CV_32FC1, cv::Scalar(2.0f));
    return view;
  };
  PairSelectionOptions options;
  options.window = 2;
  options.max_covisibility = 1.0;
  options.sample_stride = 4;
  const PosedPairSelection selection =
      SelectPosedPairsOfReadableViews(5, load, options);
  ASSERT_EQ(selection.dropped.size(), 1u);
  EXPECT_EQ(selection.dropped[0].frame, 2);
  EXPECT_FALSE(selection.pairs.empty());
  for (const ScoredPair& pair : selection.pairs) {
    EXPECT_NE(pair.frame0, 2);
    EXPECT_NE(pair.frame1, 2);
  }
  PlannedSample base;
  base.dataset = "tartanair";
  base.task = TaskKind::kPosed;
  const std::vector<PlannedSample> rejects = DroppedViewRejects(
      selection,
      base,
      "seq",
      "p_",
      5,
      [](int frame) { return "f" + std::to_string(frame); },
      options.window);
  ASSERT_EQ(rejects.size(), 1u);
  EXPECT_EQ(rejects[0].key, "p_f2_unreadable");
  EXPECT_EQ(rejects[0].source_paths, std::vector<std::string>{"depth_2.npy"});
  ASSERT_TRUE(rejects[0].planning_error);
  EXPECT_NE(std::string(rejects[0].planning_error->what())
                .find("truncated; pair selection dropped frame f2"),
            std::string::npos);
  EXPECT_NE(std::string(rejects[0].planning_error->what())
                .find("(candidate partners: f0, f1, f3, f4)"),
            std::string::npos);
}

TEST(DatasetReader, BaseMetadataHasTheDesignFields) {
  PlannedSample planned;
  planned.key = "x_0001_0002";
  planned.dataset = "flyingchairs";
  planned.task = TaskKind::kFlow;
  planned.source_paths = {"data/00001_img1.ppm"};
  const nlohmann::json meta = BaseSampleMeta(
      planned, "train", "", cv::Size(4, 3), cv::Size(4, 3), "dense");
  for (const char* field : {"dataset",
                            "split",
                            "task",
                            "key",
                            "sources",
                            "size0",
                            "size1",
                            "valid_rule",
                            "converter_version"}) {
    EXPECT_TRUE(meta.contains(field)) << field;
  }
  EXPECT_FALSE(meta.contains("reverse_key"));
  EXPECT_EQ(meta["size0"], nlohmann::json::array({4, 3}));
  EXPECT_EQ(meta["task"], "flow");
}

}  // namespace
}  // namespace panconvert
