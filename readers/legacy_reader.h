#pragma once

// A reader not yet written as an EntryReader: its open and synth functions
// and choices, adapted to the Reader interface by the registry.

#include "readers/reader.h"

namespace panconvert {

struct DatasetReader {
  std::unique_ptr<SampleSource> (*open)(const ReaderOptions& options) = nullptr;
  void (*synth)(const SynthOptions& options) = nullptr;
  std::vector<std::string_view> splits;
  std::vector<std::string_view> passes;
  std::vector<std::string_view> cameras;
  std::string_view docs;
  std::vector<TaskKind> tasks;
  bool exclusion_file = false;
  bool split_file = false;
};

class LegacyReader : public Reader {
 public:
  LegacyReader(ReaderSpec spec, const DatasetReader& reader)
      : Reader(std::move(spec)), reader_(reader) {}

 protected:
  std::unique_ptr<SampleSource> Plan(
      const ReaderOptions& options) const override {
    return reader_.open(options);
  }

 private:
  const DatasetReader& reader_;
};

}  // namespace panconvert
