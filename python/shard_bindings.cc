// Shards for Python (panconvert.ShardDataset, python/panconvert/_shards.py):
// one shard file's samples through formats/shard_reader.h, decoded by the
// decoders every shard command uses, and the shard target and index
// resolution of the CLI (`panconvert verify` / `inspect` take the same
// paths).

#include "formats/shard_reader.h"

#include "python/bindings.h"
#include "python/sample_arrays.h"
#include <memory>
#include <optional>
#include <pybind11/stl.h>
#include <string>

namespace panconvert::python {

namespace {

class Shard {
 public:
  explicit Shard(const std::string& path) {
    py::gil_scoped_release release;
    reader_ = OpenShard(path);
  }

  size_t size() const { return reader_->size(); }
  const std::vector<std::string>& keys() const { return reader_->keys(); }
  std::string path() const { return reader_->path().string(); }

  py::dict Get(const std::string& key) const {
    std::optional<DecodedSample> decoded;
    {
      py::gil_scoped_release release;
      decoded = DecodeSample(reader_->GetSample(key), reader_->path());
    }
    return SampleDict(std::move(*decoded));
  }

 private:
  std::unique_ptr<ShardReader> reader_;
};

std::string_view TargetKindName(ShardTargetKind kind) {
  switch (kind) {
    case ShardTargetKind::kShardFile:
      return "shard";
    case ShardTargetKind::kDataset:
      return "dataset";
    case ShardTargetKind::kCorpus:
      return "corpus";
  }
  return "dataset";
}

}  // namespace

void BindShards(py::module_& m) {
  py::class_<Shard>(m, "Shard")
      .def(py::init<const std::string&>(), py::arg("path"))
      .def("__len__", &Shard::size)
      .def("keys", &Shard::keys)
      .def_property_readonly("path", &Shard::path)
      .def("get", &Shard::Get, py::arg("key"));
  m.def(
      "resolve_shards",
      [](const std::string& path) {
        const ShardTarget target = ResolveShardTarget(path);
        py::dict dict;
        dict["kind"] = std::string(TargetKindName(target.kind));
        dict["path"] = target.path.string();
        py::list datasets;
        for (const auto& dataset : target.datasets) {
          datasets.append(dataset.string());
        }
        dict["datasets"] = datasets;
        return dict;
      },
      py::arg("path"),
      "What a path names (a shard file, a dataset folder or its index.json, "
      "a corpus folder or corpus.json), as the shard commands resolve it.");
  m.def(
      "shard_index",
      [](const std::string& path) {
        const ShardIndex index = ReadShardIndex(path);
        py::dict dict;
        dict["dir"] = index.dir.string();
        py::list shards;
        for (const ShardIndexEntry& entry : index.shards) {
          py::dict shard;
          shard["path"] = (index.dir / entry.url).string();
          shard["nsamples"] = entry.nsamples;
          shards.append(shard);
        }
        dict["shards"] = shards;
        dict["num_samples"] = index.num_samples;
        dict["json"] = JsonToPython(index.json);
        return dict;
      },
      py::arg("path"),
      "A dataset's index.json: its shards and samples.");
}

}  // namespace panconvert::python
