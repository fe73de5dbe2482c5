#include "formats/hdf5_shard.h"

#include "formats/file_error.h"
#include "formats/image.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <unistd.h>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

// A scratch path named after the process, so concurrent runs do not collide.
fs::path TempPath(const std::string& name) {
  return fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
}

Sample MakeSample(const std::string& key, int width, int height) {
  Sample s;
  s.key = key;
  cv::Mat image(height, width, CV_8UC3, cv::Scalar(1, 2, 3));
  s.image0 = EncodePng(image);
  s.image1 = EncodePng(image * 2);
  s.flow.flow.create(height, width, CV_32FC2);
  s.flow.valid.create(height, width, CV_8UC1);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const bool ok = y > 0;
      s.flow.valid.at<uint8_t>(y, x) = ok ? kValid : kInvalid;
      s.flow.flow.at<cv::Vec2f>(y, x) =
          ok ? cv::Vec2f(0.25f * x, -0.125f * y) : cv::Vec2f(0, 0);
    }
  }
  s.meta = {{"dataset", "test"}, {"task", "stereo"}, {"key", key}};
  return s;
}

TEST(Hdf5Shard, RoundtripMixedSizesAndDeterministic) {
  const fs::path dir = TempPath("panconvert_hdf5_shard_test");
  fs::remove_all(dir);
  fs::create_directories(dir);
  for (const char* name : {"a.h5", "b.h5"}) {
    Hdf5ShardWriter writer(dir / name);
    writer.Add(MakeSample("s_0", 7, 5));
    writer.Add(MakeSample("s_1", 9, 3));
    writer.Close();
    EXPECT_EQ(writer.num_samples(), 2u);
  }
  EXPECT_EQ(ReadFileBytes(dir / "a.h5"), ReadFileBytes(dir / "b.h5"));
  const auto reader = OpenShard(dir / "a.h5");
  EXPECT_EQ(reader->keys(), (std::vector<std::string>{"s_0", "s_1"}));
  for (const auto& [key, w, h] :
       {std::tuple{"s_0", 7, 5}, std::tuple{"s_1", 9, 3}}) {
    const Sample expected = MakeSample(key, w, h);
    const Sample s = reader->GetSample(key);
    EXPECT_EQ(s.image0, expected.image0);
    EXPECT_EQ(s.image1, expected.image1);
    EXPECT_EQ(s.image0_ext, "png");
    EXPECT_EQ(s.meta, expected.meta);
    EXPECT_EQ(cv::norm(s.flow.flow, expected.flow.flow, cv::NORM_INF), 0.0);
    EXPECT_EQ(cv::norm(s.flow.valid, expected.flow.valid, cv::NORM_INF), 0.0);
  }
  EXPECT_THROW(reader->GetSample("nope"), FileError);
  WriteFileBytes(dir / "bad.h5", Bytes(100, 0));
  EXPECT_THROW(OpenShard(dir / "bad.h5"), FileError);
  EXPECT_FALSE(Hdf5LibraryVersion().empty());
  fs::remove_all(dir);
}

TEST(Hdf5Shard, RejectsBadSamples) {
  const fs::path path = TempPath("panconvert_hdf5_shard_bad") += ".h5";
  Hdf5ShardWriter writer(path);
  Sample s = MakeSample("bad.key", 4, 4);
  EXPECT_THROW(writer.Add(s), SampleError);
  writer.Close();
  fs::remove(path);
}

}  // namespace
}  // namespace panconvert
