#include "pipeline/shard_writer.h"

#include "core/sha256.h"
#include "formats/atomic_file.h"
#include "formats/file_error.h"
#include "formats/hdf5_shard.h"
#include "formats/shard_sample.h"
#include "formats/tar.h"
#include "pipeline/folder_files.h"

#include <tbb/parallel_pipeline.h>
#include <tbb/task_arena.h>

#include <atomic>
#include <cstdio>
#include <exception>
#include <future>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>

namespace panconvert {
namespace fs = std::filesystem;

namespace {

// A line of rejects.jsonl, as the shard's record keeps it.
nlohmann::json RejectJson(const PlannedSample& planned,
                          const std::string& reason) {
  return {{"key", planned.key},
          {"dataset", planned.dataset},
          {"task", TaskKindName(planned.task)},
          {"source_paths", planned.source_paths},
          {"reason", reason}};
}

class ShardInProgress;

// One sample's pieces of a tar stream, in order, and the memory they point
// into: written by the write stage, then hashed and released by the hash
// stage.
struct HashJob {
  std::vector<ByteSpan> spans;
  std::vector<Bytes> copies;
  std::vector<ShardMember> members;
};

// A shard whose last sample the write stage has handled: the hash stage
// publishes it once it has hashed everything before.
struct CompletedShard {
  std::unique_ptr<ShardInProgress> file;
  const PlannedShard* shard = nullptr;
  uint64_t nsamples = 0;
  std::map<std::string, std::map<std::string, uint64_t>> counts;
  nlohmann::json rejects;
  uint64_t flow_bound_invalidated = 0;
};

// What the conversion filter hands to the write stage, and the write stage
// to the hash stage.
struct Item {
  uint64_t shard = 0;   // position in ShardPlan::shards
  uint64_t sample = 0;  // sample index
  std::optional<Sample> sample_data;
  std::vector<ShardMember> members;     // tar only
  std::string error;                    // non-empty: rejected
  uint64_t flow_bound_invalidated = 0;  // the sample's JSON count
  std::exception_ptr data_error;        // the original data error (kFail)
  // Set by the write stage: the tar bytes it wrote for this item and the
  // shard whose hash takes them (null when it wrote none: HDF5, or a
  // rejected sample), and the shard this item completed, if any.
  ShardInProgress* hashed_into = nullptr;
  HashJob hash;
  std::optional<CompletedShard> completed;
};

// The shard being written by the serial output stage.
class ShardInProgress {
 public:
  ShardInProgress(const fs::path& dir,
                  const PlannedShard& shard,
                  const PipelineOptions& options)
      : dir_(dir),
        shard_(shard),
        format_(options.format),
        path_(dir / shard.url) {
    if (format_ == ShardFormat::kTar) {
      file_ = std::make_unique<AtomicFileWriter>(path_);
      // The tar writer's pieces are collected and written (TakeWritten),
      // then hashed by the hash stage. Member data is referenced (the
      // item's hash job owns it); headers, padding and the end marker are
      // small and copied.
      tar_ = std::make_unique<TarWriter>([this](ByteSpan bytes) {
        if (bytes.size() <= kCopyBelow) {
          copies_.emplace_back(bytes.begin(), bytes.end());
          pending_.emplace_back(copies_.back().data(), copies_.back().size());
        } else {
          pending_.push_back(bytes);
        }
      });
    } else {
      temp_ = TempPathFor(path_);
      hdf5_ = std::make_unique<Hdf5ShardWriter>(temp_);
    }
  }

  ~ShardInProgress() {
    if (!published_ && !temp_.empty()) {
      hdf5_.reset();
      std::error_code ignored;
      fs::remove(temp_, ignored);
    }
  }

  // Appends one converted sample (the write stage). Tar: its members move
  // to item.hash with the bytes written, for Hash. SampleError when the
  // HDF5 writer refuses it.
  void Add(Item& item) {
    if (tar_) {
      for (const ShardMember& m : item.members) {
        const ByteSpan pieces[] = {m.data, m.tail_bytes()};
        tar_->AddMember(m.name, pieces);
      }
      item.hash = TakeWritten(std::move(item.members));
      item.hashed_into = this;
    } else {
      hdf5_->Add(*item.sample_data);
    }
  }

  // Ends the tar stream (the write stage, after the shard's last sample):
  // the end marker's bytes go to `item` for Hash like a sample's.
  void FinishWriting(Item& item) {
    if (!tar_) return;
    tar_->Finish();
    HashJob end = TakeWritten();
    item.hash.spans.insert(
        item.hash.spans.end(), end.spans.begin(), end.spans.end());
    for (Bytes& copy : end.copies) item.hash.copies.push_back(std::move(copy));
    item.hashed_into = this;
  }

  // Hashes what the write stage wrote (the hash stage: serial, in order,
  // alone in touching the hasher while the write stage goes on with the
  // file).
  void Hash(const HashJob& job) {
    for (const ByteSpan& span : job.spans) {
      hasher_.Update(span.data(), span.size());
    }
  }

  // Publishes the shard once written and hashed; returns (sha256, bytes).
  std::pair<std::string, uint64_t> Publish() {
    if (tar_) {
      const uint64_t bytes = tar_->bytes_written();
      file_->Publish();
      published_ = true;
      return {Sha256DigestHex(hasher_.Finish()), bytes};
    }
    hdf5_->Close();
    hdf5_.reset();
    uint64_t bytes = 0;
    const std::string sha = FileSha256(temp_, &bytes);
    FsyncFile(temp_);
    if (std::rename(temp_.c_str(), path_.c_str()) != 0) {
      throw IoError(path_,
                    "rename from " + temp_.filename().string() + " failed");
    }
    published_ = true;
    FsyncDirectory(dir_);
    return {sha, bytes};
  }

 private:
  // Writes the collected pieces and returns them with their owners
  // (`members`, copies_) for the hash stage.
  HashJob TakeWritten(std::vector<ShardMember> members = {}) {
    for (const ByteSpan& bytes : pending_) file_->Write(bytes);
    return {std::exchange(pending_, {}),
            std::exchange(copies_, {}),
            std::move(members)};
  }

  // Pieces up to this size are copied rather than referenced (tar headers
  // and padding are 512 bytes, the end marker 1024).
  static constexpr size_t kCopyBelow = 4096;

  fs::path dir_;
  PlannedShard shard_;
  ShardFormat format_;
  fs::path path_;
  Sha256 hasher_;                  // the hash stage's alone
  std::vector<ByteSpan> pending_;  // pieces of the tar stream, in order
  std::vector<Bytes> copies_;      // owners of the copied pieces
  std::unique_ptr<AtomicFileWriter> file_;
  std::unique_ptr<TarWriter> tar_;
  fs::path temp_;
  std::unique_ptr<Hdf5ShardWriter> hdf5_;
  bool published_ = false;
};

// Publishes a shard that is written and hashed, then its record (so a record
// never exists before its shard is durable).
void PublishShard(const fs::path& dir,
                  const ShardPlan& plan,
                  const CompletedShard& completed) {
  const PlannedShard& shard = *completed.shard;
  const auto [sha, bytes] = completed.file->Publish();
  const nlohmann::json record = {
      {"record_version", kRecordVersion},
      {"plan_sha256", plan.sha256},
      {"shard", shard.index},
      {"url", shard.url},
      {"first", shard.first},
      {"count", shard.count},
      {"bytes", bytes},
      {"sha256", sha},
      {"nsamples", completed.nsamples},
      {"samples", completed.counts},
      {"rejects", completed.rejects},
      {"flow_bound_invalidated", completed.flow_bound_invalidated}};
  WriteTextAtomically(RecordPath(dir, shard.url), record.dump(1) + "\n");
}

// Converts and writes the shards to write, in plan order, converting in
// parallel: a TBB pipeline of four stages (feed, convert, write, hash and
// publish), each stage one method.
class ShardWriter {
 public:
  ShardWriter(PipelineRun& run, const std::vector<size_t>& to_write)
      : run_(run), options_(run.options), plan_(run.plan) {
    for (size_t s : to_write) {
      for (uint64_t i = 0; i < plan_.shards[s].count; ++i) {
        work_.emplace_back(s, plan_.shards[s].first + i);
      }
    }
    for (size_t s = 0; s < plan_.shards.size(); ++s) {
      if (!run.owns(s) && !run.keep[s]) continue;
      total_ += plan_.shards[s].count;
      if (run.keep[s]) done_ += plan_.shards[s].count;
    }
    items_.resize(work_.size());
  }

  // Runs the pipeline; PipelineCancelled when asked to stop, after the
  // shards completed before are published.
  void Run() {
    if ((options_.progress && !options_.progress({done_, total_, 0})) ||
        run_.cancelled()) {
      throw PipelineCancelled(run_.summary.shards_kept, run_.shards_handled);
    }
    const int threads = options_.threads > 0
                            ? options_.threads
                            : tbb::this_task_arena::max_concurrency();
    tbb::task_arena arena(threads);
    arena.execute([&] {
      tbb::parallel_pipeline(
          static_cast<size_t>(2 * threads + 1),
          tbb::make_filter<void, Item*>(
              tbb::filter_mode::serial_in_order,
              [this](tbb::flow_control& control) { return Feed(control); }) &
              tbb::make_filter<Item*, Item*>(tbb::filter_mode::parallel,
                                             [this](Item* item) {
                                               Convert(*item);
                                               return item;
                                             }) &
              // The write stage puts the shard's bytes into its file in plan
              // order; the hash stage (serial too, so in order) hashes them.
              // The two run at once on different items, so a sample costs
              // the longer of the two, not their sum, and no thread beyond
              // --threads is kept busy hashing.
              tbb::make_filter<Item*, Item*>(tbb::filter_mode::serial_in_order,
                                             [this](Item* item) {
                                               Write(*item);
                                               return item;
                                             }) &
              tbb::make_filter<Item*, void>(
                  tbb::filter_mode::serial_in_order,
                  [this](Item* item) { HashAndPublish(*item); }));
    });
    if (publishing_.valid()) publishing_.get();
    if (stopping_) {
      open_.reset();  // the shard being written, and its temporary file
      throw PipelineCancelled(run_.summary.shards_kept + published_,
                              run_.shards_handled);
    }
  }

 private:
  // The input stage: the next item of the work, or stop.
  Item* Feed(tbb::flow_control& control) {
    if (!stopping_ && run_.cancelled()) stopping_ = true;
    if (next_ >= work_.size() || stopping_) {
      control.stop();
      return nullptr;
    }
    Item* item = &items_[next_];
    item->shard = work_[next_].first;
    item->sample = work_[next_].second;
    ++next_;
    return item;
  }

  // The parallel stage: converts and encodes one sample; a data error makes
  // it a reject (item.error).
  void Convert(Item& item) const {
    if (stopping_) return;
    try {
      Sample sample = run_.source.Convert(item.sample);
      const std::string expected = run_.source.Describe(item.sample).key;
      if (sample.key != expected) {
        throw SampleError("converted sample has key '" + sample.key +
                          "', planned '" + expected + "'");
      }
      item.flow_bound_invalidated =
          sample.meta.value("flow_bound_invalidated", uint64_t{0});
      if (options_.format == ShardFormat::kTar) {
        item.members =
            EncodeSampleMembers(std::move(sample), options_.flow_codec);
      } else {
        item.sample_data = std::move(sample);
      }
    } catch (const FileError& e) {
      item.error = e.what();
      item.data_error = std::current_exception();
    } catch (const SampleError& e) {
      item.error = e.what();
      item.data_error = std::current_exception();
    }
  }

  // The write stage: appends the sample to its shard (opened by its first
  // sample), counts it or its reject, and hands a full shard on.
  void Write(Item& item) {
    if (stopping_) return;
    const PlannedShard& shard = plan_.shards[item.shard];
    if (!open_) {
      open_ = std::make_unique<ShardInProgress>(run_.dir, shard, options_);
      rejects_ = nlohmann::json::array();
      counts_.clear();
      written_in_shard_ = 0;
      bound_invalidated_in_shard_ = 0;
    }
    const PlannedSample planned = run_.source.Describe(item.sample);
    if (item.error.empty()) {
      try {
        open_->Add(item);
      } catch (const SampleError& e) {
        item.error = e.what();
        item.data_error = std::current_exception();
      }
    }
    Count(item, planned);
    // Release the sample's memory, except the bytes the hash stage still
    // reads.
    item.sample_data.reset();
    item.members.clear();
    item.error.clear();
    item.data_error = nullptr;
    if (options_.progress &&
        !options_.progress({++done_, total_, run_.summary.rejected_samples})) {
      stopping_ = true;
    }
    if (written_in_shard_ + rejects_.size() == shard.count) {
      open_->FinishWriting(item);
      item.completed = CompletedShard{std::move(open_),
                                      &shard,
                                      written_in_shard_,
                                      std::move(counts_),
                                      std::move(rejects_),
                                      bound_invalidated_in_shard_};
      open_.reset();
      ++run_.summary.shards_written;
    }
  }

  // Counts a written sample, or records its reject; with --on-error fail a
  // reject is a data error (exit code 2) that names the file, or the sample
  // when no file is to blame.
  void Count(const Item& item, const PlannedSample& planned) {
    if (item.error.empty()) {
      ++counts_[planned.dataset][std::string(TaskKindName(planned.task))];
      ++written_in_shard_;
      ++run_.summary.written_samples;
      bound_invalidated_in_shard_ += item.flow_bound_invalidated;
      return;
    }
    if (options_.on_error == OnError::kFail) {
      try {
        std::rethrow_exception(item.data_error);
      } catch (const SampleError& e) {
        throw FileError(
            planned.source_paths.empty() ? fs::path(planned.key)
                                         : fs::path(planned.source_paths[0]),
            std::string("sample '") + planned.key + "': " + e.what());
      }
    }
    rejects_.push_back(RejectJson(planned, item.error));
    ++run_.summary.rejected_samples;
  }

  // The hash stage: hashes what the write stage wrote; a completed shard is
  // then published on another thread while the next shard is written, one
  // at a time, so the pipeline does not wait for the disk once per shard.
  void HashAndPublish(Item& item) {
    if (item.hashed_into != nullptr) item.hashed_into->Hash(item.hash);
    item.hash = HashJob();
    item.hashed_into = nullptr;
    if (!item.completed) return;
    CompletedShard completed = std::move(*item.completed);
    item.completed.reset();
    if (publishing_.valid()) publishing_.get();
    publishing_ = std::async(std::launch::async,
                             [this, completed = std::move(completed)]() {
                               PublishShard(run_.dir, plan_, completed);
                               ++published_;
                             });
  }

  PipelineRun& run_;
  const PipelineOptions& options_;
  const ShardPlan& plan_;
  std::vector<std::pair<uint64_t, uint64_t>> work_;  // (shard position, sample)
  uint64_t done_ = 0;   // samples done of those this process handles
  uint64_t total_ = 0;  // samples this process handles
  // Set once the run is to stop: the input stage feeds nothing more, the
  // other stages pass the items in flight through untouched, and the shards
  // completed before are still published.
  std::atomic<bool> stopping_{false};
  std::atomic<uint64_t> published_{0};
  // Tokens are raw pointers into items_ (owned here, so nothing leaks when
  // the pipeline is cancelled by an exception).
  std::vector<Item> items_;
  // The shard being published, if any. Its destructor waits for the
  // publication when an exception unwinds the run (declared before open_,
  // so it waits after the shard being written is discarded, as the
  // members are destroyed in reverse order).
  std::future<void> publishing_;
  std::unique_ptr<ShardInProgress> open_;
  nlohmann::json rejects_ = nlohmann::json::array();
  std::map<std::string, std::map<std::string, uint64_t>> counts_;
  uint64_t written_in_shard_ = 0;
  uint64_t bound_invalidated_in_shard_ = 0;
  size_t next_ = 0;
};

}  // namespace

void WriteShards(PipelineRun& run, const std::vector<size_t>& to_write) {
  ShardWriter(run, to_write).Run();
}

}  // namespace panconvert
