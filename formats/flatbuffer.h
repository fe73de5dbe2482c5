#pragma once

// Flatbuffers (google/flatbuffers), read and written by hand: the Arrow IPC
// metadata that pyarrow's legacy serialisation writes is flatbuffers, and the
// library is not a dependency. Every read is bounds-checked against the
// buffer and throws FlatBufferError with the offset and the reason.

#include "formats/binary_io.h"

#include <cstdint>
#include <cstring>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace panconvert {

class FlatBufferError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

[[noreturn]] void ThrowFlatBufferError(const std::string& reason);

// A flatbuffer being read: tables, their scalar / table / vector / string
// fields by index, each access checked to lie inside the buffer.
class FlatBuffer {
 public:
  struct Table {
    size_t pos = 0;
    size_t vtable = 0;
    uint16_t vtable_size = 0;
    uint16_t table_size = 0;
  };
  struct Vector {
    size_t first = 0;  // position of element 0
    uint32_t count = 0;
  };

  explicit FlatBuffer(ByteSpan bytes) : bytes_(bytes) {}

  template <typename T>
  T Read(size_t pos) const {
    if (pos > bytes_.size() || bytes_.size() - pos < sizeof(T)) {
      ThrowFlatBufferError("flatbuffer read of " + std::to_string(sizeof(T)) +
                           " bytes at offset " + std::to_string(pos) +
                           " beyond its " + std::to_string(bytes_.size()) +
                           " bytes");
    }
    T value;
    std::memcpy(&value, bytes_.data() + pos, sizeof(T));
    return value;
  }

  Table Root() const { return TableAt(Target(0)); }

  Table TableAt(size_t pos) const {
    Table table;
    table.pos = pos;
    const int64_t vtable = static_cast<int64_t>(pos) - Read<int32_t>(pos);
    if (vtable < 0 || static_cast<uint64_t>(vtable) >= bytes_.size()) {
      ThrowFlatBufferError("flatbuffer table at " + std::to_string(pos) +
                           " points to a vtable outside the buffer");
    }
    table.vtable = static_cast<size_t>(vtable);
    table.vtable_size = Read<uint16_t>(table.vtable);
    table.table_size = Read<uint16_t>(table.vtable + 2);
    if (table.vtable_size < 4 || table.vtable_size % 2 != 0 ||
        table.vtable + table.vtable_size > bytes_.size() ||
        table.table_size < 4 || pos + table.table_size > bytes_.size()) {
      ThrowFlatBufferError("flatbuffer vtable at " +
                           std::to_string(table.vtable) + " is malformed");
    }
    return table;
  }

  // Position of field `index` inside `table`, or 0 when absent.
  size_t FieldPos(const Table& table, int index, size_t width) const {
    const size_t slot = 4 + 2 * static_cast<size_t>(index);
    if (slot + 2 > table.vtable_size) return 0;
    const uint16_t offset = Read<uint16_t>(table.vtable + slot);
    if (offset == 0) return 0;
    if (offset < 4 || offset + width > table.table_size) {
      ThrowFlatBufferError("flatbuffer field " + std::to_string(index) +
                           " of the table at " + std::to_string(table.pos) +
                           " lies outside the table");
    }
    return table.pos + offset;
  }

  template <typename T>
  T Scalar(const Table& table, int index, T fallback) const {
    const size_t pos = FieldPos(table, index, sizeof(T));
    return pos == 0 ? fallback : Read<T>(pos);
  }

  // The object a uoffset at `pos` points to.
  size_t Target(size_t pos) const {
    const uint64_t target = uint64_t{pos} + Read<uint32_t>(pos);
    if (target >= bytes_.size()) {
      ThrowFlatBufferError("flatbuffer offset at " + std::to_string(pos) +
                           " points outside the buffer");
    }
    return static_cast<size_t>(target);
  }

  std::optional<Table> SubTable(const Table& table, int index) const {
    const size_t pos = FieldPos(table, index, 4);
    if (pos == 0) return std::nullopt;
    return TableAt(Target(pos));
  }

  std::optional<Vector> GetVector(const Table& table,
                                  int index,
                                  size_t element_size) const {
    const size_t pos = FieldPos(table, index, 4);
    if (pos == 0) return std::nullopt;
    const size_t start = Target(pos);
    Vector vector;
    vector.count = Read<uint32_t>(start);
    vector.first = start + 4;
    if (vector.first > bytes_.size() ||
        (bytes_.size() - vector.first) / element_size < vector.count) {
      ThrowFlatBufferError("flatbuffer vector at " + std::to_string(start) +
                           " of " + std::to_string(vector.count) +
                           " elements overruns the buffer");
    }
    return vector;
  }

  // Element i of a vector of tables.
  Table TableElement(const Vector& vector, uint32_t i) const {
    return TableAt(Target(vector.first + 4 * size_t{i}));
  }

  std::string String(const Table& table, int index) const {
    const size_t pos = FieldPos(table, index, 4);
    if (pos == 0) return {};
    const size_t start = Target(pos);
    const uint32_t length = Read<uint32_t>(start);
    if (bytes_.size() - (start + 4) < length) {
      ThrowFlatBufferError("flatbuffer string at " + std::to_string(start) +
                           " overruns the buffer");
    }
    return std::string(reinterpret_cast<const char*>(bytes_.data() + start + 4),
                       length);
  }

 private:
  ByteSpan bytes_;
};

// Flatbuffers, written (for the synth dataset): a tree of tables, vectors
// and strings laid out front to back, parents before children, every uoffset
// pointing forward as the format requires. The reference builder lays
// objects out back to front; both are valid flatbuffers.
struct FbObject;
using FbObjectPtr = std::shared_ptr<FbObject>;

struct FbField {
  int index = 0;
  Bytes inline_bytes;  // scalar or struct, when child is null
  size_t align = 1;
  FbObjectPtr child;  // table / vector / string, referenced by uoffset
};

struct FbObject {
  enum class Kind { kTable, kTableVector, kInlineVector, kString };
  Kind kind = Kind::kTable;
  std::vector<FbField> fields;      // kTable
  std::vector<FbObjectPtr> tables;  // kTableVector
  Bytes elements;                   // kInlineVector (count * element size)
  uint32_t count = 0;               // kInlineVector
  size_t element_align = 1;         // kInlineVector
  std::string text;                 // kString
};

template <typename T>
FbField FbScalar(int index, T value) {
  FbField field;
  field.index = index;
  field.inline_bytes.resize(sizeof(T));
  std::memcpy(field.inline_bytes.data(), &value, sizeof(T));
  field.align = sizeof(T);
  return field;
}

FbField FbChild(int index, FbObjectPtr child);
FbObjectPtr FbTable(std::vector<FbField> fields);
FbObjectPtr FbTables(std::vector<FbObjectPtr> tables);
FbObjectPtr FbString(const std::string& text);

// `values_per_element` > 1 for a vector of structs given as their fields.
template <typename T>
FbObjectPtr FbInlineVector(const std::vector<T>& values,
                           size_t align,
                           size_t values_per_element = 1) {
  auto object = std::make_shared<FbObject>();
  object->kind = FbObject::Kind::kInlineVector;
  object->count = static_cast<uint32_t>(values.size() / values_per_element);
  object->element_align = align;
  object->elements.resize(values.size() * sizeof(T));
  if (!values.empty()) {
    std::memcpy(
        object->elements.data(), values.data(), object->elements.size());
  }
  return object;
}

// Appends zero bytes to `out` up to a multiple of `align`.
void PadTo(Bytes& out, size_t align);

// The flatbuffer whose root table is `root`.
Bytes FinishFlatBuffer(const FbObject& root);

}  // namespace panconvert
