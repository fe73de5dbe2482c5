#include "tools/bench/peer_bench.h"

#include "formats/binary_io.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <stdexcept>
#include <string>
#include <unistd.h>

namespace panconvert::bench {
namespace {
namespace fs = std::filesystem;

// RunPeer with /bin/sh as the interpreter and a script that stands in for
// peer_torchvision.py: what the bench makes of each kind of answer.
class PeerBench : public ::testing::Test {
 protected:
  PeerBench()
      : dir_(fs::temp_directory_path() /
             ("peer_bench_test_" + std::to_string(::getpid()))) {
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    ours_.c.kind = "flow";
    ours_.root = dir_ / "tree";
    ours_.samples = 3;
    ours_.convert_cpu_seconds = 0.5;
  }
  ~PeerBench() override { fs::remove_all(dir_); }

  PeerResult Run(const std::string& script_text,
                 const std::string& python = "/bin/sh") {
    const fs::path script = dir_ / "peer.sh";
    WriteFileBytes(script, Bytes(script_text.begin(), script_text.end()));
    return RunPeer({python, script, dir_ / "work"}, ours_);
  }

  fs::path dir_;
  EndToEndResult ours_;
};

TEST_F(PeerBench, ReportsThePeersRatePerCpuSecondBesideOurs) {
  // Some CPU time to measure, then the peer's report.
  const PeerResult peer =
      Run("i=0; while [ $i -lt 30000 ]; do i=$((i+1)); done\n"
          "echo '{\"peer\": \"fake 1.0\", \"samples\": 3, \"bytes\": 10, "
          "\"sha256\": \"00\"}'\n");
  ASSERT_TRUE(peer.ran);
  EXPECT_EQ(peer.samples, 3u);
  EXPECT_EQ(peer.output_bytes, 10u);
  ASSERT_GT(peer.cpu_seconds, 0.0);
  const nlohmann::json j = PeerJson(peer, ours_);
  EXPECT_EQ(j.at("peer"), "fake 1.0");
  EXPECT_DOUBLE_EQ(j.at("ours_samples_per_cpu_s").get<double>(), 6.0);
  EXPECT_DOUBLE_EQ(j.at("peer_samples_per_cpu_s").get<double>(),
                   3.0 / peer.cpu_seconds);
  EXPECT_DOUBLE_EQ(j.at("ratio_ours_over_peer_per_cpu_s").get<double>(),
                   6.0 / (3.0 / peer.cpu_seconds));
  EXPECT_FALSE(j.contains("peer_skipped"));
}

TEST_F(PeerBench, AModuleThatDoesNotImportIsASkipWithItsReason) {
  const PeerResult peer =
      Run("echo '{\"skipped\": \"torchvision not importable: No module named "
          "torchvision\"}'\n");
  EXPECT_FALSE(peer.ran);
  EXPECT_EQ(PeerJson(peer, ours_),
            nlohmann::json({{"peer_skipped",
                             "torchvision not importable: No module named "
                             "torchvision"}}));
}

TEST_F(PeerBench, AnInterpreterThatCannotStartIsASkip) {
  const PeerResult peer = Run("", (dir_ / "no-such-python").string());
  EXPECT_FALSE(peer.ran);
  EXPECT_NE(peer.skipped.find("no-such-python"), std::string::npos)
      << peer.skipped;
}

TEST_F(PeerBench, AFailingPeerThrowsWithItsStderr) {
  try {
    Run("echo 'peer broke' >&2; exit 2\n");
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("exit 2"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("peer broke"), std::string::npos);
  }
}

}  // namespace
}  // namespace panconvert::bench
