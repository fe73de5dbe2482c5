// panconvert.datasets() and the Reader behind panconvert.open(): a reader's
// SampleSource, each sample converted by source.Convert(i) and checked as
// the shard writer checks it (pipeline/shard_writer.cc), so the arrays are
// those of the shard members the same sample would be written as.

#include "formats/file_error.h"
#include "formats/shard_sample.h"
#include "pipeline/task.h"
#include "readers/reader.h"
#include "readers/registry.h"

#include <tbb/task_arena.h>

#include "python/bindings.h"
#include "python/sample_arrays.h"
#include <memory>
#include <optional>
#include <pybind11/stl.h>
#include <string>
#include <unordered_map>
#include <vector>

namespace panconvert::python {

namespace {

py::list Strings(const std::vector<std::string_view>& values) {
  py::list list;
  for (std::string_view value : values) list.append(std::string(value));
  return list;
}

std::string_view OptionKindName(ReaderOptionSpec::Kind kind) {
  switch (kind) {
    case ReaderOptionSpec::Kind::kNumber:
      return "number";
    case ReaderOptionSpec::Kind::kInteger:
      return "integer";
    case ReaderOptionSpec::Kind::kPath:
      return "path";
  }
  return "number";
}

py::dict SpecDict(const ReaderSpec& spec) {
  py::dict dict;
  dict["name"] = std::string(spec.name);
  dict["display_name"] = std::string(spec.display_name);
  dict["role"] = std::string(DatasetRoleName(spec.role));
  py::list tasks;
  for (TaskKind task : spec.tasks)
    tasks.append(std::string(TaskKindName(task)));
  dict["tasks"] = tasks;
  dict["splits"] = Strings(spec.splits);
  dict["passes"] = Strings(spec.passes);
  dict["cameras"] = Strings(spec.cameras);
  py::list options;
  for (const ReaderOptionSpec& option : spec.options) {
    py::dict o;
    o["name"] = std::string(option.name);
    o["kind"] = std::string(OptionKindName(option.kind));
    if (option.kind != ReaderOptionSpec::Kind::kPath) {
      o["default"] = option.default_value;
      o["min"] = option.min;
      o["max"] = option.max;
    }
    o["help"] = std::string(option.help);
    options.append(o);
  }
  dict["options"] = options;
  dict["layout"] = std::string(spec.layout);
  dict["docs"] = std::string(spec.docs);
  dict["synth"] = spec.synth != nullptr;
  return dict;
}

std::string PathText(const py::handle& value) {
  return py::module_::import("os").attr("fspath")(value).cast<std::string>();
}

std::set<TaskKind> TasksFrom(const py::handle& value) {
  if (py::isinstance<py::str>(value)) {
    return ParseTaskList(value.cast<std::string>());
  }
  std::string text;
  for (const py::handle item : value) {
    if (!text.empty()) text += ',';
    text += item.cast<std::string>();
  }
  return ParseTaskList(text);
}

// A declared option's value as the command line would give it.
nlohmann::json DeclaredValue(const ReaderOptionSpec& option,
                             const py::handle& value) {
  const std::string name(option.name);
  if (option.kind == ReaderOptionSpec::Kind::kPath) return PathText(value);
  if (py::isinstance<py::bool_>(value)) {
    throw std::invalid_argument(name + ": expected a number, got a bool");
  }
  if (option.kind == ReaderOptionSpec::Kind::kInteger) {
    if (!py::isinstance<py::int_>(value)) {
      throw std::invalid_argument(name + ": expected an integer");
    }
    return value.cast<int64_t>();
  }
  if (!py::isinstance<py::int_>(value) && !py::isinstance<py::float_>(value)) {
    throw std::invalid_argument(name + ": expected a number");
  }
  return value.cast<double>();
}

// ReaderOptions from open()'s keywords: the common ones by name ("pass" for
// --pass), every other one a declared option of the reader.
ReaderOptions OptionsFrom(const ReaderSpec& spec,
                          const std::string& root,
                          const py::dict& options) {
  ReaderOptions o;
  o.root = root;
  for (const auto& [key, value] : options) {
    const std::string name = key.cast<std::string>();
    if (value.is_none()) continue;
    if (name == "tasks") {
      o.tasks = TasksFrom(value);
    } else if (name == "split") {
      o.split = value.cast<std::string>();
    } else if (name == "pass") {
      o.pass = value.cast<std::string>();
    } else if (name == "camera") {
      o.camera = value.cast<std::string>();
    } else if (name == "limit") {
      o.limit = value.cast<uint64_t>();
    } else if (name == "seed") {
      o.seed = value.cast<uint64_t>();
    } else if (name == "exclusion_file") {
      o.exclusion_file = PathText(value);
    } else if (name == "split_file") {
      o.split_file = PathText(value);
    } else if (name == "follow_symlinks") {
      o.follow_symlinks = value.cast<bool>();
    } else if (const ReaderOptionSpec* option = spec.FindOption(name)) {
      o.declared[name] = DeclaredValue(*option, value);
    } else {
      std::string known;
      for (const ReaderOptionSpec& declared : spec.options) {
        known += ", " + std::string(declared.name);
      }
      throw std::invalid_argument(
          "unknown option '" + name + "' for " + std::string(spec.name) +
          " (options: tasks, split, pass, camera, limit, seed, "
          "exclusion_file, split_file, follow_symlinks" +
          known + ")");
    }
  }
  return o;
}

// One opened dataset: the plan (enumeration, pair selection) made once here,
// samples converted on request.
class OpenedDataset {
 public:
  OpenedDataset(const std::string& name,
                const std::string& root,
                const py::dict& options,
                const std::string& on_error,
                int threads)
      : reader_(GetReader(name)),
        options_(OptionsFrom(reader_.spec(), root, options)),
        on_error_(ParseOnError(on_error)),
        arena_(threads > 0 ? threads : tbb::task_arena::automatic) {
    {
      py::gil_scoped_release release;
      arena_.execute([&] { source_ = reader_.Open(options_); });
    }
    keys_.reserve(source_->NumSamples());
    for (size_t i = 0; i < source_->NumSamples(); ++i) {
      keys_.push_back(source_->Describe(i).key);
      index_of_key_.emplace(keys_.back(), i);
    }
  }

  size_t size() const { return keys_.size(); }
  const std::vector<std::string>& keys() const { return keys_; }

  size_t IndexOf(const std::string& key) const {
    const auto it = index_of_key_.find(key);
    if (it == index_of_key_.end()) {
      throw py::key_error("no sample '" + key + "' in " +
                          std::string(reader_.name()));
    }
    return it->second;
  }

  // The sample dict, or with on_error "skip" the reject dict of a bad one.
  py::dict Get(size_t i) const {
    if (i >= size()) throw py::index_error("sample index out of range");
    const PlannedSample planned = source_->Describe(i);
    std::optional<DecodedSample> decoded;
    std::optional<FileError> error;
    {
      py::gil_scoped_release release;
      arena_.execute([&] {
        try {
          decoded = DecodeSample(Convert(i, planned), options_.root);
        } catch (const FileError& e) {
          error = e;
        } catch (const SampleError& e) {
          error = SampleFileError(planned, options_.root, e.what());
        }
      });
    }
    if (!error) return SampleDict(std::move(*decoded));
    if (on_error_ == OnError::kFail) throw *error;
    py::dict reject;
    reject["key"] = planned.key;
    reject["reject"] = RejectDict(planned, error->what());
    return reject;
  }

  py::dict Describe(size_t i) const {
    if (i >= size()) throw py::index_error("sample index out of range");
    const PlannedSample planned = source_->Describe(i);
    py::dict dict = RejectDict(planned, "");
    dict.attr("pop")("reason");
    dict["group"] = planned.group;
    return dict;
  }

  py::object ByteOptions() const {
    return JsonToPython(source_->ByteOptions());
  }

 private:
  // What the shard writer does with a sample before encoding it.
  Sample Convert(size_t i, const PlannedSample& planned) const {
    Sample sample = source_->Convert(i);
    if (sample.key != planned.key) {
      throw SampleError("converted sample has key '" + sample.key +
                        "', planned '" + planned.key + "'");
    }
    CheckSampleForShard(sample);
    return sample;
  }

  const Reader& reader_;
  ReaderOptions options_;
  OnError on_error_;
  // Conversions run in this arena: with threads = 1 (the default) no TBB
  // worker thread is ever started, so a DataLoader may fork the process.
  mutable tbb::task_arena arena_;
  std::unique_ptr<SampleSource> source_;
  std::vector<std::string> keys_;
  std::unordered_map<std::string, size_t> index_of_key_;
};

}  // namespace

void BindReaders(py::module_& m) {
  m.def(
      "datasets",
      [] {
        py::list list;
        for (const Reader* reader : Readers())
          list.append(SpecDict(reader->spec()));
        return list;
      },
      "Every reader of the registry: name, tasks, splits, passes, cameras, "
      "options (name, kind, default, min, max, help), layout, docs.");
  py::class_<OpenedDataset>(m, "Reader")
      .def(py::init<const std::string&,
                    const std::string&,
                    const py::dict&,
                    const std::string&,
                    int>(),
           py::arg("name"),
           py::arg("root"),
           py::arg("options"),
           py::arg("on_error") = "fail",
           py::arg("threads") = 1)
      .def("__len__", &OpenedDataset::size)
      .def("keys", &OpenedDataset::keys)
      .def("index", &OpenedDataset::IndexOf, py::arg("key"))
      .def("get", &OpenedDataset::Get, py::arg("index"))
      .def("describe", &OpenedDataset::Describe, py::arg("index"))
      .def("byte_options", &OpenedDataset::ByteOptions);
}

}  // namespace panconvert::python
