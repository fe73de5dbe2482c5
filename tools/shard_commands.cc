// panconvert verify / inspect: checksums and contents of shards: a shard
// file, a dataset folder or a corpus (formats/shard_reader.h, docs/shards.md).

#include "core/text.h"
#include "formats/shard_reader.h"
#include "tools/commands.h"
#include "tools/progress.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <iostream>
#include <memory>
#include <string>

namespace panconvert::tools {
namespace {

// `inspect --keys`: reads only the shards' headers.
void PrintKeys(const ShardTarget& target, bool json) {
  nlohmann::json all = nlohmann::json::array();
  for (const auto& shard : OpenShards(target)) {
    for (const std::string& key : shard->keys()) {
      if (json) {
        all.push_back(key);
      } else {
        std::cout << key << "\n";
      }
    }
  }
  if (json) std::cout << all.dump(2) << "\n";
}

// The SHARDS argument of verify and inspect: what ResolveShardTarget takes.
void AddShardsArgument(CLI::App* cmd, std::string* dir) {
  cmd->add_option("SHARDS",
                  *dir,
                  "Shard folder (or its index.json), corpus folder or one "
                  "shard file")
      ->required();
}

}  // namespace

CLI::App* AddVerifyCommand(CLI::App& app, int* exit_code) {
  CLI::App* cmd =
      app.add_subcommand("verify",
                         "Check every shard listed in SHARDS/index.json: size, "
                         "sha256 and structure "
                         "(exit 4 names the bad shards)");
  AddExamples(cmd,
              "Examples:\n  panconvert verify /tmp/sintel-shards\n  panconvert "
              "verify /data/corpus --checksums-only --json");
  auto dir = std::make_shared<std::string>();
  auto json = std::make_shared<bool>(false);
  auto quick = std::make_shared<bool>(false);
  auto progress_mode = std::make_shared<std::string>("auto");
  AddShardsArgument(cmd, dir.get());
  cmd->add_flag("--json", *json, "Print one JSON document");
  cmd->add_flag("--checksums-only",
                *quick,
                "Skip the structural check (sha256 and size only)");
  AddProgressOption(cmd, progress_mode.get());
  cmd->callback([dir, json, quick, progress_mode, exit_code] {
    // A path that names no shards is an input error (exit 2), as in every
    // command; a shard that fails its check is exit 4.
    const ShardTarget target = ResolveShardTarget(*dir);
    const CommandProgress progress(
        *progress_mode, "verify", "shard", "verified");
    const VerifyReport report = progress.Run(
        [&] { return VerifyShards(target, !*quick, progress.Callback()); });
    if (*json) {
      std::cout << report.ToJson().dump(2) << "\n";
    } else {
      if (!report.index_error.empty())
        std::cout << "BAD index: " << report.index_error << "\n";
      uint64_t bad = 0;
      for (const ShardCheck& check : report.shards) {
        if (check.ok) {
          std::cout << "ok   " << check.url << "\n";
        } else {
          ++bad;
          std::cout << "BAD  " << check.url << ": " << check.reason << "\n";
        }
      }
      std::cout << report.shards.size() - bad << " of "
                << CountOf(report.shards.size(), "shard") << " verified"
                << (report.ok() ? "" : "; verification FAILED") << "\n";
    }
    *exit_code = !report.index_error.empty() ? kExitDataError
                 : report.ok()               ? kExitOk
                                             : kExitCheckFailed;
  });
  return cmd;
}

CLI::App* AddInspectCommand(CLI::App& app, int* exit_code) {
  CLI::App* cmd = app.add_subcommand("inspect",
                                     "What a shard folder holds: samples per "
                                     "dataset and task, image sizes, flow "
                                     "magnitude percentiles, valid fraction");
  AddExamples(
      cmd,
      "Examples:\n  panconvert inspect /tmp/sintel-shards\n  panconvert "
      "inspect /data/corpus --limit 1000 --json");
  auto dir = std::make_shared<std::string>();
  auto json = std::make_shared<bool>(false);
  auto limit = std::make_shared<uint64_t>(0);
  auto keys = std::make_shared<bool>(false);
  auto progress_mode = std::make_shared<std::string>("auto");
  AddShardsArgument(cmd, dir.get());
  cmd->add_flag("--json", *json, "Print one JSON document");
  cmd->add_option("--limit", *limit, "Decode at most N samples (0 = all)")
      ->check(NonNegative());
  cmd->add_flag("--keys",
                *keys,
                "List every sample key instead, in shard order (one per "
                "line; with --json an array); nothing is decoded");
  AddProgressOption(cmd, progress_mode.get());
  cmd->callback([dir, json, limit, keys, progress_mode, exit_code] {
    const ShardTarget target = ResolveShardTarget(*dir);
    if (*keys) {
      PrintKeys(target, *json);
      *exit_code = kExitOk;
      return;
    }
    const CommandProgress progress(
        *progress_mode, "inspect", "sample", "decoded");
    const InspectReport report = progress.Run(
        [&] { return InspectShards(target, *limit, progress.Callback()); });
    if (*json) {
      std::cout << report.ToJson().dump(2) << "\n";
    } else {
      std::cout << report.Report();
    }
    *exit_code = kExitOk;
  });
  return cmd;
}

}  // namespace panconvert::tools
