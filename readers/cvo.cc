#include "readers/cvo.h"

#include "formats/file_error.h"
#include "formats/image.h"
#include "synth/ray_caster.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <lmdb.h>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

// ===========================================================================
// Flatbuffers, read by hand (the Arrow IPC metadata is flatbuffers; the
// library is not a dependency). Every read is bounds-checked.

// Nesting bound of the tables we follow (schema fields nest one level per
// Python list; pyarrow's own limit is 100).
constexpr int kMaxDepth = 100;

[[noreturn]] void Fail(const std::string& reason) {
  throw LegacyFormatError(reason);
}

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
      Fail("flatbuffer read of " + std::to_string(sizeof(T)) +
           " bytes at offset " + std::to_string(pos) + " beyond its " +
           std::to_string(bytes_.size()) + " bytes");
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
      Fail("flatbuffer table at " + std::to_string(pos) +
           " points to a vtable outside the buffer");
    }
    table.vtable = static_cast<size_t>(vtable);
    table.vtable_size = Read<uint16_t>(table.vtable);
    table.table_size = Read<uint16_t>(table.vtable + 2);
    if (table.vtable_size < 4 || table.vtable_size % 2 != 0 ||
        table.vtable + table.vtable_size > bytes_.size() ||
        table.table_size < 4 || pos + table.table_size > bytes_.size()) {
      Fail("flatbuffer vtable at " + std::to_string(table.vtable) +
           " is malformed");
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
      Fail("flatbuffer field " + std::to_string(index) + " of the table at " +
           std::to_string(table.pos) + " lies outside the table");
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
      Fail("flatbuffer offset at " + std::to_string(pos) +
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
      Fail("flatbuffer vector at " + std::to_string(start) + " of " +
           std::to_string(vector.count) + " elements overruns the buffer");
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
      Fail("flatbuffer string at " + std::to_string(start) +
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

FbField FbChild(int index, FbObjectPtr child) {
  FbField field;
  field.index = index;
  field.child = std::move(child);
  field.align = 4;
  return field;
}

FbObjectPtr FbTable(std::vector<FbField> fields) {
  auto object = std::make_shared<FbObject>();
  object->kind = FbObject::Kind::kTable;
  object->fields = std::move(fields);
  return object;
}

FbObjectPtr FbTables(std::vector<FbObjectPtr> tables) {
  auto object = std::make_shared<FbObject>();
  object->kind = FbObject::Kind::kTableVector;
  object->tables = std::move(tables);
  return object;
}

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

FbObjectPtr FbString(const std::string& text) {
  auto object = std::make_shared<FbObject>();
  object->kind = FbObject::Kind::kString;
  object->text = text;
  return object;
}

void PadTo(Bytes& out, size_t align) {
  while (out.size() % align != 0) out.push_back(0);
}

void Patch32(Bytes& out, size_t pos, uint32_t value) {
  std::memcpy(out.data() + pos, &value, 4);
}

size_t WriteFbObject(Bytes& out, const FbObject& object) {
  switch (object.kind) {
    case FbObject::Kind::kTable: {
      int slots = 0;
      for (const FbField& field : object.fields) {
        slots = std::max(slots, field.index + 1);
      }
      PadTo(out, 2);
      const size_t vtable = out.size();
      out.resize(out.size() + 4 + 2 * static_cast<size_t>(slots), 0);
      PadTo(out, 8);
      const size_t table = out.size();
      out.resize(out.size() + 4, 0);
      Patch32(out, table, static_cast<uint32_t>(table - vtable));
      std::vector<size_t> field_pos(object.fields.size());
      for (size_t i = 0; i < object.fields.size(); ++i) {
        const FbField& field = object.fields[i];
        PadTo(out, field.align);
        field_pos[i] = out.size();
        if (field.child) {
          out.resize(out.size() + 4, 0);
        } else {
          out.insert(
              out.end(), field.inline_bytes.begin(), field.inline_bytes.end());
        }
        const uint16_t offset = static_cast<uint16_t>(field_pos[i] - table);
        std::memcpy(out.data() + vtable + 4 + 2 * field.index, &offset, 2);
      }
      const uint16_t vtable_size = static_cast<uint16_t>(4 + 2 * slots);
      const uint16_t table_size = static_cast<uint16_t>(out.size() - table);
      std::memcpy(out.data() + vtable, &vtable_size, 2);
      std::memcpy(out.data() + vtable + 2, &table_size, 2);
      for (size_t i = 0; i < object.fields.size(); ++i) {
        if (!object.fields[i].child) continue;
        const size_t child = WriteFbObject(out, *object.fields[i].child);
        Patch32(out, field_pos[i], static_cast<uint32_t>(child - field_pos[i]));
      }
      return table;
    }
    case FbObject::Kind::kTableVector: {
      PadTo(out, 4);
      const size_t start = out.size();
      AppendU32LE(out, static_cast<uint32_t>(object.tables.size()));
      out.resize(out.size() + 4 * object.tables.size(), 0);
      for (size_t i = 0; i < object.tables.size(); ++i) {
        const size_t slot = start + 4 + 4 * i;
        const size_t child = WriteFbObject(out, *object.tables[i]);
        Patch32(out, slot, static_cast<uint32_t>(child - slot));
      }
      return start;
    }
    case FbObject::Kind::kInlineVector: {
      const size_t align = std::max<size_t>(object.element_align, 4);
      while ((out.size() + 4) % align != 0) out.push_back(0);
      const size_t start = out.size();
      AppendU32LE(out, object.count);
      out.insert(out.end(), object.elements.begin(), object.elements.end());
      return start;
    }
    case FbObject::Kind::kString: {
      PadTo(out, 4);
      const size_t start = out.size();
      AppendU32LE(out, static_cast<uint32_t>(object.text.size()));
      out.insert(out.end(), object.text.begin(), object.text.end());
      out.push_back(0);
      return start;
    }
  }
  return 0;
}

Bytes FinishFlatBuffer(const FbObject& root) {
  Bytes out(4, 0);
  const size_t table = WriteFbObject(out, root);
  Patch32(out, 0, static_cast<uint32_t>(table));
  return out;
}

// ===========================================================================
// Arrow IPC (format/Message.fbs, Schema.fbs, Tensor.fbs of apache/arrow; the
// framing of cpp/src/arrow/ipc/message.cc WriteMessage).

// Field indices: a flatbuffers union field takes two slots (type, value).
namespace fb {
// table Message
constexpr int kMessageVersion = 0, kMessageHeaderType = 1, kMessageHeader = 2,
              kMessageBodyLength = 3;
// union MessageHeader
constexpr uint8_t kHeaderSchema = 1, kHeaderRecordBatch = 3, kHeaderTensor = 4;
// enum MetadataVersion
constexpr int16_t kV4 = 3, kV5 = 4;
// table Schema
constexpr int kSchemaEndianness = 0, kSchemaFields = 1;
// table Field
constexpr int kFieldName = 0, kFieldNullable = 1, kFieldTypeType = 2,
              kFieldType = 3, kFieldDictionary = 4, kFieldChildren = 5;
// union Type
constexpr uint8_t kTypeNull = 1, kTypeInt = 2, kTypeFloatingPoint = 3,
                  kTypeBinary = 4, kTypeUtf8 = 5, kTypeBool = 6, kTypeList = 12,
                  kTypeUnion = 14;
// table Int / FloatingPoint / Union
constexpr int kIntBitWidth = 0, kIntIsSigned = 1, kFloatPrecision = 0,
              kUnionMode = 0, kUnionTypeIds = 1;
constexpr int16_t kUnionDense = 1;
// table RecordBatch
constexpr int kBatchLength = 0, kBatchNodes = 1, kBatchBuffers = 2,
              kBatchCompression = 3;
// table Tensor
constexpr int kTensorTypeType = 0, kTensorType = 1, kTensorShape = 2,
              kTensorStrides = 3, kTensorData = 4;
// table TensorDim
constexpr int kDimSize = 0, kDimName = 1;
}  // namespace fb

constexpr uint32_t kContinuation = 0xFFFFFFFFu;
// cpp/src/arrow/ipc/util.h.
constexpr size_t kIpcAlignment = 8;
constexpr size_t kTensorAlignment = 64;

// pyarrow's PythonType tags (serialize.h), the names of the union children.
constexpr int kTagNone = 0, kTagInt = 2, kTagBytes = 4, kTagString = 5,
              kTagDouble = 8, kTagList = 10, kTagTuple = 12, kTagNdarray = 15;

size_t AlignUp(size_t value, size_t align) {
  return (value + align - 1) / align * align;
}

struct IpcMessage {
  int16_t version = 0;
  uint8_t header_type = 0;
  ByteSpan metadata;
  ByteSpan body;
};

// Reads the message at `pos` (advanced past its body); nullopt at the
// end-of-stream marker.
std::optional<IpcMessage> ReadIpcMessage(ByteSpan bytes, size_t& pos) {
  const FlatBuffer frame(bytes);
  uint32_t length = frame.Read<uint32_t>(pos);
  size_t prefix = 4;
  if (length == kContinuation) {
    length = frame.Read<uint32_t>(pos + 4);
    prefix = 8;
  }
  if (length == 0) {
    pos += prefix;
    return std::nullopt;
  }
  if (length > bytes.size() - pos - prefix) {
    Fail("IPC message at offset " + std::to_string(pos) + " declares " +
         std::to_string(length) + " metadata bytes beyond the value");
  }
  IpcMessage message;
  message.metadata = bytes.subspan(pos + prefix, length);
  const FlatBuffer metadata(message.metadata);
  const FlatBuffer::Table root = metadata.Root();
  message.version = metadata.Scalar<int16_t>(root, fb::kMessageVersion, 0);
  message.header_type =
      metadata.Scalar<uint8_t>(root, fb::kMessageHeaderType, 0);
  const int64_t body_length =
      metadata.Scalar<int64_t>(root, fb::kMessageBodyLength, 0);
  const size_t body_start = pos + prefix + length;
  if (body_length < 0 ||
      static_cast<uint64_t>(body_length) > bytes.size() - body_start) {
    Fail("IPC message at offset " + std::to_string(pos) + " declares a " +
         std::to_string(body_length) + "-byte body beyond the value");
  }
  message.body = bytes.subspan(body_start, static_cast<size_t>(body_length));
  pos = body_start + static_cast<size_t>(body_length);
  return message;
}

FlatBuffer::Table MessageHeader(const IpcMessage& message) {
  const FlatBuffer metadata(message.metadata);
  const std::optional<FlatBuffer::Table> header =
      metadata.SubTable(metadata.Root(), fb::kMessageHeader);
  if (!header) Fail("IPC message without a header");
  return *header;
}

// One field of the schema, as much of it as pyarrow's serialisation uses.
struct ColumnType {
  std::string name;
  uint8_t type = 0;
  int bit_width = 0;  // Int
  bool is_signed = false;
  int16_t precision = 0;                // FloatingPoint
  std::vector<int32_t> union_type_ids;  // Union: type id of each child
  std::vector<ColumnType> children;
};

ColumnType ParseField(const FlatBuffer& fbuf,
                      const FlatBuffer::Table& field,
                      int depth) {
  if (depth > kMaxDepth) Fail("schema nests deeper than pyarrow writes");
  ColumnType column;
  column.name = fbuf.String(field, fb::kFieldName);
  column.type = fbuf.Scalar<uint8_t>(field, fb::kFieldTypeType, 0);
  if (fbuf.FieldPos(field, fb::kFieldDictionary, 4) != 0) {
    Fail("schema field '" + column.name + "' is dictionary-encoded");
  }
  const std::optional<FlatBuffer::Table> type =
      fbuf.SubTable(field, fb::kFieldType);
  switch (column.type) {
    case fb::kTypeNull:
    case fb::kTypeBinary:
    case fb::kTypeUtf8:
    case fb::kTypeBool:
    case fb::kTypeList:
      break;
    case fb::kTypeInt:
      if (!type) Fail("Int field '" + column.name + "' without its type");
      column.bit_width = fbuf.Scalar<int32_t>(*type, fb::kIntBitWidth, 0);
      column.is_signed = fbuf.Scalar<uint8_t>(*type, fb::kIntIsSigned, 0) != 0;
      break;
    case fb::kTypeFloatingPoint:
      if (!type) Fail("float field '" + column.name + "' without its type");
      column.precision = fbuf.Scalar<int16_t>(*type, fb::kFloatPrecision, 0);
      break;
    case fb::kTypeUnion: {
      if (!type) Fail("union field '" + column.name + "' without its type");
      if (fbuf.Scalar<int16_t>(*type, fb::kUnionMode, 0) != fb::kUnionDense) {
        Fail("union field '" + column.name +
             "' is sparse; pyarrow serialises dense unions");
      }
      if (const auto ids = fbuf.GetVector(*type, fb::kUnionTypeIds, 4)) {
        for (uint32_t i = 0; i < ids->count; ++i) {
          column.union_type_ids.push_back(
              fbuf.Read<int32_t>(ids->first + 4 * size_t{i}));
        }
      }
      break;
    }
    default:
      Fail("schema field '" + column.name + "' has Arrow type " +
           std::to_string(column.type) +
           ", which pyarrow's serialisation of CVO's values does not use");
  }
  if (const auto children = fbuf.GetVector(field, fb::kFieldChildren, 4)) {
    for (uint32_t i = 0; i < children->count; ++i) {
      column.children.push_back(
          ParseField(fbuf, fbuf.TableElement(*children, i), depth + 1));
    }
  }
  if (column.type == fb::kTypeUnion) {
    if (column.union_type_ids.empty()) {
      for (size_t i = 0; i < column.children.size(); ++i) {
        column.union_type_ids.push_back(static_cast<int32_t>(i));
      }
    }
    if (column.union_type_ids.size() != column.children.size()) {
      Fail("union field '" + column.name + "' has " +
           std::to_string(column.children.size()) + " children but " +
           std::to_string(column.union_type_ids.size()) + " type ids");
    }
  }
  if (column.type == fb::kTypeList && column.children.size() != 1) {
    Fail("list field '" + column.name + "' needs exactly one child");
  }
  return column;
}

// A column of the record batch: its type, node and buffers.
struct Column {
  const ColumnType* type = nullptr;
  int64_t length = 0;
  int64_t null_count = 0;
  std::vector<ByteSpan> buffers;
  std::vector<Column> children;
};

struct BatchCursor {
  const FlatBuffer* metadata;
  FlatBuffer::Vector nodes;
  FlatBuffer::Vector buffers;
  ByteSpan body;
  int16_t version;
  uint32_t next_node = 0;
  uint32_t next_buffer = 0;
};

ByteSpan NextBuffer(BatchCursor& cursor) {
  if (cursor.next_buffer >= cursor.buffers.count) {
    Fail("record batch has fewer buffers than its schema needs");
  }
  const size_t pos = cursor.buffers.first + 16 * size_t{cursor.next_buffer++};
  const int64_t offset = cursor.metadata->Read<int64_t>(pos);
  const int64_t length = cursor.metadata->Read<int64_t>(pos + 8);
  if (offset < 0 || length < 0 ||
      static_cast<uint64_t>(offset) > cursor.body.size() ||
      static_cast<uint64_t>(length) >
          cursor.body.size() - static_cast<uint64_t>(offset)) {
    Fail("record batch buffer [" + std::to_string(offset) + ", +" +
         std::to_string(length) + ") lies outside its " +
         std::to_string(cursor.body.size()) + "-byte body");
  }
  return cursor.body.subspan(static_cast<size_t>(offset),
                             static_cast<size_t>(length));
}

// Visits the columns in schema order, as the writer (ipc/writer.cc
// RecordBatchSerializer) emits their nodes and buffers.
Column ReadColumn(BatchCursor& cursor, const ColumnType& type, int depth) {
  if (depth > kMaxDepth) Fail("record batch nests deeper than pyarrow writes");
  if (cursor.next_node >= cursor.nodes.count) {
    Fail("record batch has fewer nodes than its schema needs");
  }
  Column column;
  column.type = &type;
  const size_t pos = cursor.nodes.first + 16 * size_t{cursor.next_node++};
  column.length = cursor.metadata->Read<int64_t>(pos);
  column.null_count = cursor.metadata->Read<int64_t>(pos + 8);
  if (column.length < 0 || column.null_count < 0 ||
      column.null_count > column.length) {
    Fail("record batch node with length " + std::to_string(column.length) +
         " and null count " + std::to_string(column.null_count));
  }
  // V5 (Arrow >= 1.0) dropped the validity buffer of unions; V4 had one.
  // Null columns have none in either.
  const bool has_validity =
      type.type != fb::kTypeNull &&
      (type.type != fb::kTypeUnion || cursor.version < fb::kV5);
  if (has_validity) column.buffers.push_back(NextBuffer(cursor));
  switch (type.type) {
    case fb::kTypeNull:
      break;
    case fb::kTypeInt:
    case fb::kTypeFloatingPoint:
    case fb::kTypeBool:
      column.buffers.push_back(NextBuffer(cursor));  // values
      break;
    case fb::kTypeBinary:
    case fb::kTypeUtf8:
      column.buffers.push_back(NextBuffer(cursor));  // offsets
      column.buffers.push_back(NextBuffer(cursor));  // bytes
      break;
    case fb::kTypeList:
      column.buffers.push_back(NextBuffer(cursor));  // offsets
      column.children.push_back(
          ReadColumn(cursor, type.children[0], depth + 1));
      break;
    case fb::kTypeUnion:
      column.buffers.push_back(NextBuffer(cursor));  // type ids
      column.buffers.push_back(NextBuffer(cursor));  // offsets
      for (const ColumnType& child : type.children) {
        column.children.push_back(ReadColumn(cursor, child, depth + 1));
      }
      break;
    default:
      Fail("unsupported column type");
  }
  return column;
}

template <typename T>
T BufferValue(ByteSpan buffer, int64_t index, const char* what) {
  if (index < 0 || static_cast<uint64_t>(index) >= buffer.size() / sizeof(T)) {
    Fail(std::string(what) + " element " + std::to_string(index) +
         " beyond its " + std::to_string(buffer.size()) + "-byte buffer");
  }
  T value;
  std::memcpy(&value,
              buffer.data() + static_cast<size_t>(index) * sizeof(T),
              sizeof(T));
  return value;
}

bool IsNull(const Column& column, int64_t index) {
  if (column.null_count == 0) return false;
  // Validity bitmap, LSB first; 1 = valid.
  const uint8_t byte =
      BufferValue<uint8_t>(column.buffers[0], index / 8, "validity bitmap");
  return ((byte >> (index % 8)) & 1) == 0;
}

// A Python value of the subset CVO's values use.
struct PyValue {
  enum class Kind { kNone, kInt, kDouble, kString, kBytes, kList, kNdarray };
  Kind kind = Kind::kNone;
  int64_t integer = 0;  // kInt; kNdarray: the ndarray index
  double real = 0.0;
  std::string text;  // kString / kBytes
  std::vector<PyValue> items;
};

int ChildTag(const ColumnType& child) {
  const std::string& name = child.name;
  if (name.empty() || name.size() > 3 ||
      !std::all_of(name.begin(), name.end(), [](char c) {
        return c >= '0' && c <= '9';
      })) {
    Fail("union child '" + name + "' is not a pyarrow type tag");
  }
  return std::stoi(name);
}

void ExpectType(const ColumnType& type,
                uint8_t arrow_type,
                int bit_width,
                bool is_signed) {
  if (type.type != arrow_type ||
      (arrow_type == fb::kTypeInt &&
       (type.bit_width != bit_width || type.is_signed != is_signed))) {
    Fail("union child '" + type.name +
         "' does not have the Arrow type pyarrow gives that tag");
  }
}

// Element `index` of a dense union column of pyarrow's SequenceBuilder.
PyValue DecodeUnionElement(const Column& column, int64_t index, int depth);

std::vector<PyValue> DecodeSequence(const Column& list,
                                    int64_t index,
                                    int depth) {
  const int32_t begin =
      BufferValue<int32_t>(list.buffers[1], index, "list offset");
  const int32_t end =
      BufferValue<int32_t>(list.buffers[1], index + 1, "list offset");
  const Column& values = list.children[0];
  if (values.type->type != fb::kTypeUnion || begin < 0 || end < begin ||
      end > values.length) {
    Fail("list element " + std::to_string(index) + " spans [" +
         std::to_string(begin) + ", " + std::to_string(end) +
         ") of a child of length " + std::to_string(values.length));
  }
  std::vector<PyValue> items;
  // The child's length is declared, not yet checked against its buffers
  // (each element's type id is, when it is decoded): reserve no more than
  // the type-id buffer can hold (one byte per element), so a forged length
  // cannot drive the allocation (found by panconvert_cvo_legacy_fuzzer: a
  // 128 GB reserve).
  const size_t type_id_bytes =
      values.buffers.size() >= 2
          ? values.buffers[values.buffers.size() - 2].size()
          : 0;
  items.reserve(std::min(static_cast<size_t>(end - begin), type_id_bytes));
  for (int32_t i = begin; i < end; ++i) {
    items.push_back(DecodeUnionElement(values, i, depth + 1));
  }
  return items;
}

PyValue DecodeUnionElement(const Column& column, int64_t index, int depth) {
  if (depth > kMaxDepth) Fail("value nests deeper than pyarrow writes");
  if (index < 0 || index >= column.length) {
    Fail("union element " + std::to_string(index) + " beyond length " +
         std::to_string(column.length));
  }
  const size_t base = column.buffers.size() - 2;  // after a V4 validity
  const int8_t code =
      BufferValue<int8_t>(column.buffers[base], index, "union type id");
  const int32_t offset =
      BufferValue<int32_t>(column.buffers[base + 1], index, "union offset");
  const ColumnType& type = *column.type;
  size_t child_index = type.children.size();
  for (size_t i = 0; i < type.union_type_ids.size(); ++i) {
    if (type.union_type_ids[i] == code) child_index = i;
  }
  if (child_index == type.children.size()) {
    Fail("union element " + std::to_string(index) + " has type id " +
         std::to_string(code) + ", which names no child");
  }
  const Column& child = column.children[child_index];
  const ColumnType& child_type = type.children[child_index];
  if (offset < 0 || offset >= child.length) {
    Fail("union element " + std::to_string(index) + " points to element " +
         std::to_string(offset) + " of a child of length " +
         std::to_string(child.length));
  }
  PyValue value;
  const int tag = ChildTag(child_type);
  if (tag != kTagNone && IsNull(child, offset)) return value;
  switch (tag) {
    case kTagNone:
      ExpectType(child_type, fb::kTypeNull, 0, false);
      return value;
    case kTagInt:
      ExpectType(child_type, fb::kTypeInt, 64, true);
      value.kind = PyValue::Kind::kInt;
      value.integer = BufferValue<int64_t>(child.buffers[1], offset, "int64");
      return value;
    case kTagDouble:
      if (child_type.type != fb::kTypeFloatingPoint ||
          child_type.precision != 2) {
        Fail("union child '8' is not float64");
      }
      value.kind = PyValue::Kind::kDouble;
      value.real = BufferValue<double>(child.buffers[1], offset, "float64");
      return value;
    case kTagBytes:
    case kTagString: {
      ExpectType(child_type,
                 tag == kTagString ? fb::kTypeUtf8 : fb::kTypeBinary,
                 0,
                 false);
      const int32_t begin =
          BufferValue<int32_t>(child.buffers[1], offset, "string offset");
      const int32_t end =
          BufferValue<int32_t>(child.buffers[1], offset + 1, "string offset");
      if (begin < 0 || end < begin ||
          static_cast<size_t>(end) > child.buffers[2].size()) {
        Fail("string element spans [" + std::to_string(begin) + ", " +
             std::to_string(end) + ") of a " +
             std::to_string(child.buffers[2].size()) + "-byte buffer");
      }
      value.kind =
          tag == kTagString ? PyValue::Kind::kString : PyValue::Kind::kBytes;
      value.text.assign(
          reinterpret_cast<const char*>(child.buffers[2].data()) + begin,
          static_cast<size_t>(end - begin));
      return value;
    }
    case kTagList:
    case kTagTuple:
      ExpectType(child_type, fb::kTypeList, 0, false);
      value.kind = PyValue::Kind::kList;
      value.items = DecodeSequence(child, offset, depth);
      return value;
    case kTagNdarray:
      ExpectType(child_type, fb::kTypeInt, 32, true);
      value.kind = PyValue::Kind::kNdarray;
      value.integer = BufferValue<int32_t>(child.buffers[1], offset, "int32");
      return value;
    default:
      Fail("value holds pyarrow type tag " + std::to_string(tag) +
           ", which CVO's values do not use");
  }
}

struct LegacyObject {
  int32_t num_tensors = 0, num_sparse_tensors = 0, num_ndarrays = 0,
          num_buffers = 0;
  PyValue value;      // the serialised object (pyarrow wraps it in a list)
  size_t tensors_at;  // offset of the first tensor message
};

LegacyObject ParseLegacyObject(ByteSpan bytes) {
  const FlatBuffer frame(bytes);
  LegacyObject object;
  object.num_tensors = frame.Read<int32_t>(0);
  object.num_sparse_tensors = frame.Read<int32_t>(4);
  object.num_ndarrays = frame.Read<int32_t>(8);
  object.num_buffers = frame.Read<int32_t>(12);
  if (object.num_tensors < 0 || object.num_sparse_tensors < 0 ||
      object.num_ndarrays < 0 || object.num_buffers < 0) {
    Fail("negative tensor / ndarray / buffer counts in the header");
  }
  size_t pos = AlignUp(16, kIpcAlignment);

  const std::optional<IpcMessage> schema_message = ReadIpcMessage(bytes, pos);
  if (!schema_message || schema_message->header_type != fb::kHeaderSchema) {
    Fail(
        "the IPC stream does not start with a schema message (not a "
        "pa.serialize value)");
  }
  const FlatBuffer schema_fb(schema_message->metadata);
  const FlatBuffer::Table schema = MessageHeader(*schema_message);
  if (schema_fb.Scalar<int16_t>(schema, fb::kSchemaEndianness, 0) != 0) {
    Fail("big-endian schema");
  }
  const auto fields = schema_fb.GetVector(schema, fb::kSchemaFields, 4);
  if (!fields || fields->count != 1) {
    Fail("the schema holds not exactly one field (pyarrow writes 'list')");
  }
  const ColumnType top =
      ParseField(schema_fb, schema_fb.TableElement(*fields, 0), 0);
  if (top.type != fb::kTypeUnion) {
    Fail("the schema's field is not the dense union pyarrow writes");
  }

  const std::optional<IpcMessage> batch_message = ReadIpcMessage(bytes, pos);
  if (!batch_message || batch_message->header_type != fb::kHeaderRecordBatch) {
    Fail("no record batch after the schema");
  }
  if (batch_message->version != fb::kV4 && batch_message->version != fb::kV5) {
    Fail("IPC metadata version " + std::to_string(batch_message->version) +
         " (pyarrow 0.15 .. 11 write V4 or V5)");
  }
  const FlatBuffer batch_fb(batch_message->metadata);
  const FlatBuffer::Table batch = MessageHeader(*batch_message);
  if (batch_fb.FieldPos(batch, fb::kBatchCompression, 4) != 0) {
    Fail("compressed record batch (pyarrow's serialisation never compresses)");
  }
  BatchCursor cursor{
      &batch_fb, {}, {}, batch_message->body, batch_message->version};
  const auto nodes = batch_fb.GetVector(batch, fb::kBatchNodes, 16);
  const auto buffers = batch_fb.GetVector(batch, fb::kBatchBuffers, 16);
  if (!nodes || !buffers) Fail("record batch without nodes or buffers");
  cursor.nodes = *nodes;
  cursor.buffers = *buffers;
  const Column column = ReadColumn(cursor, top, 0);
  if (cursor.next_node != nodes->count ||
      cursor.next_buffer != buffers->count) {
    Fail("record batch holds more nodes or buffers than its schema");
  }
  if (batch_fb.Scalar<int64_t>(batch, fb::kBatchLength, 0) != 1 ||
      column.length != 1) {
    Fail("the top-level list does not hold exactly one object");
  }
  object.value = DecodeUnionElement(column, 0, 0);

  // End of stream: 0xFFFFFFFF 0x00000000 (or the 4-byte legacy 0).
  if (ReadIpcMessage(bytes, pos)) Fail("more than one record batch");
  object.tensors_at = AlignUp(pos, kTensorAlignment);
  return object;
}

LegacyDType TensorDType(const FlatBuffer& fbuf,
                        const FlatBuffer::Table& tensor) {
  const uint8_t type_type =
      fbuf.Scalar<uint8_t>(tensor, fb::kTensorTypeType, 0);
  const std::optional<FlatBuffer::Table> type =
      fbuf.SubTable(tensor, fb::kTensorType);
  if (!type) Fail("tensor without a value type");
  if (type_type == fb::kTypeInt) {
    const int32_t bits = fbuf.Scalar<int32_t>(*type, fb::kIntBitWidth, 0);
    const bool is_signed =
        fbuf.Scalar<uint8_t>(*type, fb::kIntIsSigned, 0) != 0;
    switch (bits) {
      case 8:
        return is_signed ? LegacyDType::kInt8 : LegacyDType::kUint8;
      case 16:
        return is_signed ? LegacyDType::kInt16 : LegacyDType::kUint16;
      case 32:
        return is_signed ? LegacyDType::kInt32 : LegacyDType::kUint32;
      case 64:
        return is_signed ? LegacyDType::kInt64 : LegacyDType::kUint64;
      default:
        Fail("tensor of " + std::to_string(bits) + "-bit integers");
    }
  }
  if (type_type == fb::kTypeFloatingPoint) {
    switch (fbuf.Scalar<int16_t>(*type, fb::kFloatPrecision, 0)) {
      case 0:
        return LegacyDType::kFloat16;
      case 1:
        return LegacyDType::kFloat32;
      case 2:
        return LegacyDType::kFloat64;
      default:
        Fail("tensor of unknown float precision");
    }
  }
  Fail("tensor of Arrow type " + std::to_string(type_type) +
       " (numpy arrays are integer or float)");
}

LegacyNdarray ReadTensorMessage(ByteSpan bytes, size_t pos) {
  const std::optional<IpcMessage> message = ReadIpcMessage(bytes, pos);
  if (!message || message->header_type != fb::kHeaderTensor) {
    Fail("no tensor message where the ndarray should be");
  }
  const FlatBuffer fbuf(message->metadata);
  const FlatBuffer::Table tensor = MessageHeader(*message);
  LegacyNdarray array;
  array.dtype = TensorDType(fbuf, tensor);
  const auto shape = fbuf.GetVector(tensor, fb::kTensorShape, 4);
  if (!shape) Fail("tensor without a shape");
  if (shape->count > 32)
    Fail("tensor of more than 32 dimensions (numpy's limit)");
  const uint64_t element_size =
      static_cast<uint64_t>(LegacyDTypeSize(array.dtype));
  uint64_t elements = 1;
  for (uint32_t i = 0; i < shape->count; ++i) {
    const int64_t size =
        fbuf.Scalar<int64_t>(fbuf.TableElement(*shape, i), fb::kDimSize, 0);
    if (size < 0) Fail("negative tensor dimension");
    array.shape.push_back(size);
    if (size != 0 &&
        elements > message->body.size() / static_cast<uint64_t>(size)) {
      elements = std::numeric_limits<uint64_t>::max();
    } else {
      elements *= static_cast<uint64_t>(size);
    }
  }
  if (elements > message->body.size() / element_size) {
    Fail("tensor shape needs more bytes than its " +
         std::to_string(message->body.size()) + "-byte body");
  }
  const uint64_t data_bytes = elements * element_size;
  // Row-major strides (numpy C order). WriteTensor keeps the strides of a
  // contiguous tensor, so a Fortran-order array would arrive column-major.
  if (const auto strides = fbuf.GetVector(tensor, fb::kTensorStrides, 8)) {
    if (strides->count != shape->count)
      Fail("tensor strides do not match its shape");
    int64_t expected = static_cast<int64_t>(element_size);
    for (uint32_t k = shape->count; k-- > 0;) {
      const int64_t stride = fbuf.Read<int64_t>(strides->first + 8 * size_t{k});
      if (array.shape[k] > 1 && stride != expected) {
        Fail("tensor is not row-major (numpy C order); strides differ");
      }
      // A zero-sized dimension lets the others be huge (no bytes needed):
      // refuse products that overflow instead of computing them (UBSan,
      // found by panconvert_cvo_legacy_fuzzer).
      const int64_t dim = std::max<int64_t>(array.shape[k], 1);
      if (expected > std::numeric_limits<int64_t>::max() / dim) {
        Fail("tensor strides overflow for its shape");
      }
      expected *= dim;
    }
  }
  const size_t data_pos = fbuf.FieldPos(tensor, fb::kTensorData, 16);
  if (data_pos == 0) Fail("tensor without its data buffer");
  const int64_t offset = fbuf.Read<int64_t>(data_pos);
  const int64_t length = fbuf.Read<int64_t>(data_pos + 8);
  if (offset < 0 || length < 0 ||
      static_cast<uint64_t>(offset) > message->body.size() ||
      static_cast<uint64_t>(length) >
          message->body.size() - static_cast<uint64_t>(offset) ||
      static_cast<uint64_t>(length) < data_bytes) {
    Fail("tensor data [" + std::to_string(offset) + ", +" +
         std::to_string(length) + ") does not hold " +
         std::to_string(data_bytes) + " bytes inside its body");
  }
  array.data = message->body.subspan(static_cast<size_t>(offset),
                                     static_cast<size_t>(data_bytes));
  return array;
}

// ---------------------------------------------------------------------------
// The writer side of the same format.

struct WColumn {
  std::string name;
  uint8_t type = fb::kTypeNull;
  int bit_width = 0;
  bool is_signed = false;
  int64_t length = 0;
  std::vector<Bytes> buffers;  // in writer order (validity first, if any)
  std::vector<WColumn> children;
};

FbObjectPtr SchemaField(const WColumn& column) {
  std::vector<FbField> fields;
  fields.push_back(FbChild(fb::kFieldName, FbString(column.name)));
  fields.push_back(FbScalar<uint8_t>(fb::kFieldNullable, 1));
  fields.push_back(FbScalar<uint8_t>(fb::kFieldTypeType, column.type));
  std::vector<FbField> type_fields;
  if (column.type == fb::kTypeInt) {
    type_fields.push_back(
        FbScalar<int32_t>(fb::kIntBitWidth, column.bit_width));
    type_fields.push_back(
        FbScalar<uint8_t>(fb::kIntIsSigned, column.is_signed ? 1 : 0));
  } else if (column.type == fb::kTypeUnion) {
    type_fields.push_back(FbScalar<int16_t>(fb::kUnionMode, fb::kUnionDense));
    std::vector<int32_t> ids;
    for (size_t i = 0; i < column.children.size(); ++i) {
      ids.push_back(static_cast<int32_t>(i));
    }
    type_fields.push_back(FbChild(fb::kUnionTypeIds, FbInlineVector(ids, 4)));
  }
  fields.push_back(FbChild(fb::kFieldType, FbTable(std::move(type_fields))));
  std::vector<FbObjectPtr> children;
  for (const WColumn& child : column.children) {
    children.push_back(SchemaField(child));
  }
  fields.push_back(FbChild(fb::kFieldChildren, FbTables(std::move(children))));
  return FbTable(std::move(fields));
}

void CollectBatch(const WColumn& column,
                  std::vector<int64_t>& nodes,
                  std::vector<int64_t>& buffer_specs,
                  Bytes& body) {
  nodes.push_back(column.length);
  nodes.push_back(0);  // null_count
  for (const Bytes& buffer : column.buffers) {
    buffer_specs.push_back(static_cast<int64_t>(body.size()));
    buffer_specs.push_back(static_cast<int64_t>(buffer.size()));
    body.insert(body.end(), buffer.begin(), buffer.end());
    PadTo(body, kIpcAlignment);
  }
  for (const WColumn& child : column.children) {
    CollectBatch(child, nodes, buffer_specs, body);
  }
}

// Message framing of ipc/message.cc WriteMessage: continuation token, the
// padded metadata length, the flatbuffer, zero padding to `alignment`.
void AppendMessage(Bytes& out,
                   uint8_t header_type,
                   FbObjectPtr header,
                   int64_t body_length,
                   size_t alignment) {
  const FbObjectPtr message = FbTable({
      FbScalar<int16_t>(fb::kMessageVersion, fb::kV5),
      FbScalar<uint8_t>(fb::kMessageHeaderType, header_type),
      FbChild(fb::kMessageHeader, std::move(header)),
      FbScalar<int64_t>(fb::kMessageBodyLength, body_length),
  });
  const Bytes flatbuffer = FinishFlatBuffer(*message);
  const size_t padded = AlignUp(flatbuffer.size() + 8, alignment);
  AppendU32LE(out, kContinuation);
  AppendU32LE(out, static_cast<uint32_t>(padded - 8));
  out.insert(out.end(), flatbuffer.begin(), flatbuffer.end());
  out.resize(out.size() + (padded - 8 - flatbuffer.size()), 0);
}

// SerializedPyObject::WriteTo for an object whose record batch is `top` and
// which carries `ndarrays` tensors.
struct WTensor {
  LegacyDType dtype;
  std::vector<int64_t> shape;
  ByteSpan data;
};

Bytes WriteLegacyObject(const WColumn& top,
                        const std::vector<WTensor>& ndarrays) {
  Bytes out;
  AppendU32LE(out, 0);  // num_tensors
  AppendU32LE(out, 0);  // num_sparse_tensors
  AppendU32LE(out, static_cast<uint32_t>(ndarrays.size()));
  AppendU32LE(out, 0);  // num_buffers
  PadTo(out, kIpcAlignment);

  const FbObjectPtr schema = FbTable({
      FbScalar<int16_t>(fb::kSchemaEndianness, 0),
      FbChild(fb::kSchemaFields, FbTables({SchemaField(top)})),
  });
  AppendMessage(out, fb::kHeaderSchema, schema, 0, kIpcAlignment);

  std::vector<int64_t> nodes, buffers;
  Bytes body;
  CollectBatch(top, nodes, buffers, body);
  const FbObjectPtr batch = FbTable({
      FbScalar<int64_t>(fb::kBatchLength, top.length),
      // struct FieldNode {length, null_count}, struct Buffer {offset, length}
      FbChild(fb::kBatchNodes, FbInlineVector(nodes, 8, 2)),
      FbChild(fb::kBatchBuffers, FbInlineVector(buffers, 8, 2)),
  });
  AppendMessage(out,
                fb::kHeaderRecordBatch,
                batch,
                static_cast<int64_t>(body.size()),
                kIpcAlignment);
  out.insert(out.end(), body.begin(), body.end());
  AppendU32LE(out, kContinuation);  // end of stream
  AppendU32LE(out, 0);
  PadTo(out, kTensorAlignment);

  for (const WTensor& tensor : ndarrays) {
    const int64_t element_size = LegacyDTypeSize(tensor.dtype);
    std::vector<FbObjectPtr> dims;
    std::vector<int64_t> strides(tensor.shape.size());
    int64_t stride = element_size;
    for (size_t k = tensor.shape.size(); k-- > 0;) {
      strides[k] = stride;
      stride *= tensor.shape[k];
    }
    for (int64_t size : tensor.shape) {
      dims.push_back(FbTable({FbScalar<int64_t>(fb::kDimSize, size),
                              FbChild(fb::kDimName, FbString(""))}));
    }
    uint8_t type_type = fb::kTypeInt;
    std::vector<FbField> type_fields;
    switch (tensor.dtype) {
      case LegacyDType::kFloat16:
      case LegacyDType::kFloat32:
      case LegacyDType::kFloat64:
        type_type = fb::kTypeFloatingPoint;
        type_fields.push_back(FbScalar<int16_t>(
            fb::kFloatPrecision,
            static_cast<int16_t>(tensor.dtype == LegacyDType::kFloat16   ? 0
                                 : tensor.dtype == LegacyDType::kFloat32 ? 1
                                                                         : 2)));
        break;
      default: {
        const bool is_signed = tensor.dtype == LegacyDType::kInt8 ||
                               tensor.dtype == LegacyDType::kInt16 ||
                               tensor.dtype == LegacyDType::kInt32 ||
                               tensor.dtype == LegacyDType::kInt64;
        type_fields.push_back(FbScalar<int32_t>(
            fb::kIntBitWidth, static_cast<int32_t>(8 * element_size)));
        type_fields.push_back(
            FbScalar<uint8_t>(fb::kIntIsSigned, is_signed ? 1 : 0));
      }
    }
    FbField data;  // struct Buffer {offset: long; length: long}
    data.index = fb::kTensorData;
    data.align = 8;
    AppendU64LE(data.inline_bytes, 0);
    AppendU64LE(data.inline_bytes, tensor.data.size());
    const FbObjectPtr header = FbTable({
        FbScalar<uint8_t>(fb::kTensorTypeType, type_type),
        FbChild(fb::kTensorType, FbTable(std::move(type_fields))),
        FbChild(fb::kTensorShape, FbTables(std::move(dims))),
        FbChild(fb::kTensorStrides, FbInlineVector(strides, 8)),
        data,
    });
    AppendMessage(out,
                  fb::kHeaderTensor,
                  header,
                  static_cast<int64_t>(tensor.data.size()),
                  kTensorAlignment);
    out.insert(out.end(), tensor.data.begin(), tensor.data.end());
    PadTo(out, kTensorAlignment);
  }
  return out;
}

// pyarrow's SequenceBuilder: a dense union whose first child is always the
// Null column "0", then one child per Python type met, named by its tag.
WColumn SequenceUnion(const std::string& name, WColumn child, int64_t length) {
  WColumn null_child;
  null_child.name = "0";
  null_child.type = fb::kTypeNull;
  WColumn column;
  column.name = name;
  column.type = fb::kTypeUnion;
  column.length = length;
  Bytes types, offsets;
  for (int64_t i = 0; i < length; ++i) {
    types.push_back(1);
    AppendU32LE(offsets, static_cast<uint32_t>(i));
  }
  column.buffers = {types, offsets};
  column.children = {null_child, std::move(child)};
  return column;
}

WColumn ListOf(WColumn values_union) {
  WColumn list;
  list.name = std::to_string(kTagList);
  list.type = fb::kTypeList;
  list.length = 1;
  Bytes offsets;
  AppendU32LE(offsets, 0);
  AppendU32LE(offsets, static_cast<uint32_t>(values_union.length));
  list.buffers = {Bytes{}, offsets};  // empty validity: no nulls
  values_union.name = "item";
  list.children = {std::move(values_union)};
  return list;
}

// ===========================================================================
// LMDB (liblmdb), read-only.

class LmdbFile {
 public:
  explicit LmdbFile(fs::path path) : path_(std::move(path)) {
    std::error_code error;
    const bool subdir = fs::is_directory(path_, error);
    Check(mdb_env_create(&env_), "mdb_env_create");
    // No lock file is written or needed: nothing writes while we read
    // (the authors open it with lock=False too). MDB_NOTLS: read
    // transactions of the converter threads are independent.
    const unsigned flags = MDB_RDONLY | MDB_NOLOCK | MDB_NOTLS | MDB_NORDAHEAD |
                           (subdir ? 0u : MDB_NOSUBDIR);
    const int rc = mdb_env_open(env_, path_.c_str(), flags, 0444);
    if (rc != 0) {
      mdb_env_close(env_);
      env_ = nullptr;
      throw FileError(
          path_,
          std::string("cannot open as an LMDB database: ") + mdb_strerror(rc));
    }
    CheckNotTruncated(subdir ? path_ / "data.mdb" : path_);
    MDB_txn* txn = nullptr;
    int dbi_rc = mdb_txn_begin(env_, nullptr, MDB_RDONLY, &txn);
    if (dbi_rc == 0) {
      dbi_rc = mdb_dbi_open(txn, nullptr, 0, &dbi_);
      if (dbi_rc == 0) {
        dbi_rc = mdb_txn_commit(txn);
      } else {
        mdb_txn_abort(txn);
      }
    }
    if (dbi_rc != 0) {
      mdb_env_close(env_);
      env_ = nullptr;
      throw FileError(path_,
                      std::string("cannot open the main database: ") +
                          mdb_strerror(dbi_rc));
    }
  }
  ~LmdbFile() {
    if (env_ != nullptr) mdb_env_close(env_);
  }
  LmdbFile(const LmdbFile&) = delete;
  LmdbFile& operator=(const LmdbFile&) = delete;

  const fs::path& path() const { return path_; }
  MDB_env* env() const { return env_; }
  MDB_dbi dbi() const { return dbi_; }

  void Check(int rc, const char* what) const {
    if (rc != 0) {
      throw FileError(path_, std::string(what) + ": " + mdb_strerror(rc));
    }
  }

 private:
  // liblmdb maps the file and trusts its meta page: a page past the end of
  // a truncated file is read as SIGBUS, which kills the whole run. The
  // pages up to the last one the meta page names must all be there.
  void CheckNotTruncated(const fs::path& data_file) {
    MDB_envinfo info{};
    MDB_stat stat{};
    mdb_env_info(env_, &info);
    mdb_env_stat(env_, &stat);
    const uint64_t needed =
        (static_cast<uint64_t>(info.me_last_pgno) + 1) * stat.ms_psize;
    std::error_code error;
    const uint64_t size = fs::file_size(data_file, error);
    if (error || size < needed) {
      mdb_env_close(env_);
      env_ = nullptr;
      throw FileError(path_,
                      "truncated: its meta page names " +
                          std::to_string(info.me_last_pgno + 1) + " pages of " +
                          std::to_string(stat.ms_psize) + " bytes (" +
                          std::to_string(needed) + " bytes), the file has " +
                          (error ? std::string("no readable size")
                                 : std::to_string(size) + " bytes"));
    }
  }

  fs::path path_;
  MDB_env* env_ = nullptr;
  MDB_dbi dbi_ = 0;
};

// A read transaction; values are views into the memory map, valid until the
// transaction ends.
class LmdbRead {
 public:
  explicit LmdbRead(const LmdbFile& file) : file_(file) {
    file_.Check(mdb_txn_begin(file_.env(), nullptr, MDB_RDONLY, &txn_),
                "mdb_txn_begin");
  }
  ~LmdbRead() { mdb_txn_abort(txn_); }
  LmdbRead(const LmdbRead&) = delete;
  LmdbRead& operator=(const LmdbRead&) = delete;

  ByteSpan Get(const std::string& key) const {
    MDB_val k{key.size(), const_cast<char*>(key.data())};
    MDB_val v{0, nullptr};
    const int rc = mdb_get(txn_, file_.dbi(), &k, &v);
    if (rc == MDB_NOTFOUND) {
      throw FileError(file_.path(), "key '" + key + "' not found");
    }
    file_.Check(rc, ("mdb_get '" + key + "'").c_str());
    return ByteSpan(static_cast<const uint8_t*>(v.mv_data), v.mv_size);
  }

 private:
  const LmdbFile& file_;
  MDB_txn* txn_ = nullptr;
};

// ===========================================================================
// The reader.

constexpr std::string_view kDataset = "cvo";
constexpr std::string_view kValidRule =
    "CVO flows are dense: every pixel valid, except saturated uint16 codes "
    "(0 or 65535 in u or v: the true flow lies beyond [-256, 256) px) and "
    "|u| or |v| >= flow_bound_px";
constexpr int kFlowCodeZero = 32768;  // (v - 2**15) / 128, data/dataset.py
constexpr double kFlowCodeScale = 128.0;

struct FlowSlot {
  const char* key;  // LMDB key suffix
  int slot;         // which (u, v) channel pair
  int frame0, frame1;
};

// The flows a 7-frame video ships (data/README.md of mulns/AccFlow).
std::vector<FlowSlot> FlowSlots() {
  std::vector<FlowSlot> slots;
  for (int i = 0; i + 1 < kCvoFrames; ++i) {
    slots.push_back({"delta_fflows", i, i, i + 1});
    slots.push_back({"delta_bflows", i, i + 1, i});
  }
  for (int k = 2; k < kCvoFrames; ++k) {
    slots.push_back({"fflows", k - 2, 0, k});
    slots.push_back({"bflows", k - 2, k, 0});
  }
  return slots;
}

struct CvoEntry {
  PlannedSample planned;
  std::shared_ptr<const LmdbFile> lmdb;
  std::string split, pass;
  int index = 0;
  FlowSlot flow;
  std::string reverse_key;
};

std::string SampleName(const std::string& split,
                       const std::string& pass,
                       int index,
                       int frame0,
                       int frame1) {
  char text[96];
  std::snprintf(text,
                sizeof(text),
                "cvo_%s_%s_%05d_%d_%d",
                split.c_str(),
                pass.c_str(),
                index,
                frame0,
                frame1);
  return MakeSampleKey(text);
}

std::string ValueKey(int index, const char* what) {
  char text[64];
  std::snprintf(text, sizeof(text), "%05d_%s", index, what);
  return text;
}

LegacyNdarray ReadArray(const LmdbRead& read,
                        const LmdbFile& file,
                        const std::string& key) {
  const ByteSpan value = read.Get(key);
  try {
    return ParseLegacyNdarray(value);
  } catch (const LegacyFormatError& error) {
    throw FileError(
        file.path(),
        "key '" + key + "': not a pa.serialize numpy array: " + error.what());
  }
}

class CvoSource : public EntrySampleSource<CvoEntry> {
 public:
  using EntrySampleSource::EntrySampleSource;

 protected:
  Sample ConvertEntry(const CvoEntry& entry) const override {
    const LmdbFile& file = *entry.lmdb;
    const LmdbRead read(file);
    const std::string image_key =
        ValueKey(entry.index, entry.pass == "final" ? "imgs_blur" : "imgs");
    const std::string flow_key = ValueKey(entry.index, entry.flow.key);
    const LegacyNdarray images = ReadArray(read, file, image_key);
    const LegacyNdarray flows = ReadArray(read, file, flow_key);

    if (images.dtype != LegacyDType::kUint8 || images.shape.size() != 3 ||
        images.shape[2] != 3 * kCvoFrames || images.shape[0] < 1 ||
        images.shape[1] < 1 || images.shape[0] > kMaxImageSide ||
        images.shape[1] > kMaxImageSide) {
      throw FileError(file.path(),
                      "key '" + image_key + "' is " +
                          LegacyDTypeName(images.dtype) + " of rank " +
                          std::to_string(images.shape.size()) +
                          "; CVO frames are uint8 H x W x 21 (7 RGB frames)");
    }
    const int height = static_cast<int>(images.shape[0]);
    const int width = static_cast<int>(images.shape[1]);
    const int flow_channels =
        2 * (entry.flow.key[0] == 'd' ? kCvoFrames - 1 : kCvoFrames - 2);
    if (flows.shape.size() != 3 || flows.shape[2] != flow_channels) {
      throw FileError(file.path(),
                      "key '" + flow_key + "' does not hold " +
                          std::to_string(flow_channels) +
                          " channels (H x W x 2 per flow)");
    }
    CheckSameSize(cv::Size(width, height),
                  cv::Size(static_cast<int>(flows.shape[1]),
                           static_cast<int>(flows.shape[0])),
                  entry.planned.key + " " + flow_key);

    // Frames: RGB interleaved per pixel, frame t at channels 3t..3t+2.
    auto frame_png = [&](int t) {
      cv::Mat bgr(height, width, CV_8UC3);
      const uint8_t* src = images.data.data();
      for (int y = 0; y < height; ++y) {
        auto* row = bgr.ptr<cv::Vec3b>(y);
        for (int x = 0; x < width; ++x) {
          const uint8_t* p =
              src + (static_cast<size_t>(y) * width + x) * 3 * kCvoFrames +
              3 * t;
          row[x] = cv::Vec3b(p[2], p[1], p[0]);
        }
      }
      return EncodePng(bgr);
    };

    FlowField field;
    field.flow.create(height, width, CV_32FC2);
    field.valid.create(height, width, CV_8UC1);
    const size_t channel0 = 2 * static_cast<size_t>(entry.flow.slot);
    for (int y = 0; y < height; ++y) {
      auto* flow_row = field.flow.ptr<cv::Vec2f>(y);
      auto* valid_row = field.valid.ptr<uint8_t>(y);
      for (int x = 0; x < width; ++x) {
        const size_t at =
            (static_cast<size_t>(y) * width + x) * flow_channels + channel0;
        double u = 0.0, v = 0.0;
        bool valid = true;
        switch (flows.dtype) {
          case LegacyDType::kUint16: {
            uint16_t code[2];
            std::memcpy(code, flows.data.data() + 2 * at, 4);
            valid = code[0] != 0 && code[0] != 65535 && code[1] != 0 &&
                    code[1] != 65535;
            u = (code[0] - kFlowCodeZero) / kFlowCodeScale;
            v = (code[1] - kFlowCodeZero) / kFlowCodeScale;
            break;
          }
          default:
            throw FileError(file.path(),
                            "key '" + flow_key + "' holds " +
                                LegacyDTypeName(flows.dtype) +
                                " flows; CVO stores uint16 codes");
        }
        flow_row[x] = cv::Vec2f(static_cast<float>(u), static_cast<float>(v));
        valid_row[x] = valid ? kValid : kInvalid;
      }
    }
    FinalizeFlowField(field);

    Sample sample;
    sample.key = entry.planned.key;
    sample.image0 = frame_png(entry.flow.frame0);
    sample.image1 = frame_png(entry.flow.frame1);
    sample.flow = std::move(field);
    const cv::Size size(width, height);
    sample.meta = BaseSampleMeta(
        entry.planned, entry.split, entry.reverse_key, size, size, kValidRule);
    sample.meta["pass"] = entry.pass;
    sample.meta["direction"] =
        entry.flow.frame1 > entry.flow.frame0 ? "forward" : "backward";
    sample.meta["frame0"] = entry.flow.frame0;
    sample.meta["frame1"] = entry.flow.frame1;
    sample.meta["lmdb_index"] = entry.index;
    sample.meta["flow_value"] = flow_key;
    sample.meta["flow_channels"] = {channel0, channel0 + 1};
    // The frames are raw uint8 RGB arrays in the LMDB: encoded once to PNG.
    sample.meta["image_source_format"] = "lmdb_uint8_rgb";
    sample.meta["images_reencoded"] = true;
    return sample;
  }
};

constexpr std::string_view kSplits[] = {"train", "test"};

// The sample count of a CVO database (its "__samples__" key): FileError
// naming the file when the database or the key cannot be read.
std::vector<int64_t> ReadSampleList(const LmdbFile& lmdb_file,
                                    const fs::path& path) {
  std::vector<int64_t> samples;
  {
    const LmdbRead read(lmdb_file);
    const ByteSpan value = read.Get("__samples__");
    try {
      samples = ParseLegacyIntList(value);
    } catch (const LegacyFormatError& e) {
      // The README shows a list of ints; a 1-D integer numpy array would
      // serve data/dataset.py's len() the same way.
      try {
        const LegacyNdarray array = ParseLegacyNdarray(value);
        if (array.shape.size() != 1 || array.dtype == LegacyDType::kFloat16 ||
            array.dtype == LegacyDType::kFloat32 ||
            array.dtype == LegacyDType::kFloat64) {
          throw LegacyFormatError("not a 1-D integer array");
        }
        samples.resize(static_cast<size_t>(array.shape[0]));
      } catch (const LegacyFormatError&) {
        throw FileError(path,
                        std::string("key '__samples__' is not a "
                                    "pa.serialize list of ints: ") +
                            e.what());
      }
    }
  }
  return samples;
}

std::unique_ptr<SampleSource> OpenCvo(const ReaderOptions& options) {
  CheckDatasetRoot(options.root, kDataset);
  if (options.tasks.count(TaskKind::kPosed) > 0 ||
      options.tasks.count(TaskKind::kStereo) > 0) {
    throw std::invalid_argument(
        "cvo ships optical flow only (no stereo, depth or poses); use --tasks "
        "flow");
  }
  if (!options.WantsTask(TaskKind::kFlow)) {
    throw std::invalid_argument("cvo: --tasks without flow selects nothing");
  }
  CheckChoice(kDataset, "split", options.split, {"train", "test"});
  CheckChoice(kDataset, "pass", options.pass, {"clean", "final"});
  CheckChoice(kDataset, "camera", options.camera, {});
  const std::string pass = options.pass.empty() ? "clean" : options.pass;

  std::vector<CvoEntry> entries;
  std::vector<std::string> found;
  for (std::string_view split_name : kSplits) {
    const std::string split(split_name);
    if (!options.split.empty() && options.split != split) continue;
    const fs::path path = options.root / ("cvo_" + split + ".lmdb");
    std::error_code error;
    if (!fs::exists(path, error)) continue;
    std::shared_ptr<const LmdbFile> lmdb;
    std::vector<int64_t> samples;
    try {
      lmdb = std::make_shared<const LmdbFile>(path);
      samples = ReadSampleList(*lmdb, path);
    } catch (const FileError& e) {
      // Without the list no sample of the split can be known: one reject
      // stands for them.
      PlannedSample planned;
      planned.key = MakeSampleKey(std::string(kDataset) + "_" + split +
                                  "_flow_unreadable");
      planned.dataset = std::string(kDataset);
      planned.task = TaskKind::kFlow;
      planned.group = split;
      planned.source_paths = {SourcePathForReject(options.root, path)};
      AppendPlanningRejects(
          entries,
          {PlanningReject(std::move(planned),
                          e,
                          "every sample of " + path.filename().string() +
                              " is dropped: they cannot be known without "
                              "it, so this one reject stands for them")});
      found.push_back(path.filename().string());
      continue;
    }
    found.push_back(path.filename().string());
    // data/dataset.py reads key "{index:05d}_..." for index in
    // range(len(__samples__)).
    for (size_t index = 0; index < samples.size(); ++index) {
      for (const FlowSlot& slot : FlowSlots()) {
        CvoEntry entry;
        entry.lmdb = lmdb;
        entry.split = split;
        entry.pass = pass;
        entry.index = static_cast<int>(index);
        entry.flow = slot;
        entry.planned.key =
            SampleName(split, pass, entry.index, slot.frame0, slot.frame1);
        entry.reverse_key =
            SampleName(split, pass, entry.index, slot.frame1, slot.frame0);
        entry.planned.dataset = std::string(kDataset);
        entry.planned.task = TaskKind::kFlow;
        const std::string file = path.filename().string();
        entry.planned.source_paths = {
            file + ":" +
                ValueKey(entry.index, pass == "final" ? "imgs_blur" : "imgs"),
            file + ":" + ValueKey(entry.index, slot.key)};
        entry.planned.group = split;
        // Two 512x512 PNGs (~0.4 MB each) + float32 flow + mask.
        entry.planned.estimated_bytes = 2 * 400000 + 512u * 512u * 9u;
        entries.push_back(std::move(entry));
      }
    }
  }
  if (found.empty()) {
    throw FileError(options.root,
                    options.split.empty()
                        ? "holds neither cvo_train.lmdb nor cvo_test.lmdb (CVO "
                          "layout)"
                        : "holds no cvo_" + options.split + ".lmdb");
  }
  ApplyLimit(entries, options.limit);
  nlohmann::json byte_options = {
      {"tasks", {"flow"}},
      {"split", options.split.empty() ? "all" : options.split},
      {"pass", pass},
      {"limit", options.limit},
  };
  return std::make_unique<CvoSource>(std::move(entries),
                                     std::move(byte_options));
}

// ---------------------------------------------------------------------------
// Synth.

uint16_t FlowCode(double value) {
  const double code = std::round(value * kFlowCodeScale + kFlowCodeZero);
  return static_cast<uint16_t>(std::clamp(code, 0.0, 65535.0));
}

void PutValue(MDB_txn* txn,
              MDB_dbi dbi,
              const fs::path& path,
              const std::string& key,
              const Bytes& value) {
  MDB_val k{key.size(), const_cast<char*>(key.data())};
  MDB_val v{value.size(), const_cast<uint8_t*>(value.data())};
  const int rc = mdb_put(txn, dbi, &k, &v, 0);
  if (rc != 0) {
    throw FileError(path, "mdb_put '" + key + "': " + mdb_strerror(rc));
  }
}

void WriteCvoLmdb(const fs::path& path,
                  const std::string& split,
                  int videos,
                  uint64_t seed) {
  const Scene scene = MakeSynthScene(seed);
  const PinholeCamera pinhole = CvoSynthCamera();
  const int size = kCvoSynthSize;
  std::map<std::string, Bytes> values;
  std::vector<int64_t> samples;
  for (int index = 0; index < videos; ++index) {
    samples.push_back(index);
    const std::vector<Rigid3d> poses = SynthTrajectory(
        seed, CvoSynthSequence(split, index), kCvoFrames, CvoSynthMotion());
    std::vector<RayCastCamera> cameras;
    Bytes imgs(static_cast<size_t>(size) * size * 3 * kCvoFrames);
    Bytes blur(imgs.size());
    for (int t = 0; t < kCvoFrames; ++t) {
      cameras.emplace_back(pinhole, poses[t]);
      const cv::Mat image = Render(scene, cameras.back()).image;
      // "imgs_blur": the frame with a random-length horizontal motion blur.
      cv::Mat blurred;
      cv::blur(image, blurred, cv::Size(3 + 2 * ((index + t) % 3), 1));
      for (int y = 0; y < size; ++y) {
        for (int x = 0; x < size; ++x) {
          const size_t at =
              (static_cast<size_t>(y) * size + x) * 3 * kCvoFrames + 3 * t;
          const cv::Vec3b c = image.at<cv::Vec3b>(y, x);
          const cv::Vec3b b = blurred.at<cv::Vec3b>(y, x);
          for (int ch = 0; ch < 3; ++ch) {  // BGR -> RGB
            imgs[at + ch] = c[2 - ch];
            blur[at + ch] = b[2 - ch];
          }
        }
      }
    }
    const std::vector<int64_t> image_shape = {size, size, 3 * kCvoFrames};
    values[ValueKey(index, "imgs")] =
        SerializeLegacyNdarray(LegacyDType::kUint8, image_shape, imgs);
    values[ValueKey(index, "imgs_blur")] =
        SerializeLegacyNdarray(LegacyDType::kUint8, image_shape, blur);
    // Flows: dense geometric flow wherever the point is in front of the
    // second camera (CVO's rendered flow is dense), uint16 codes.
    std::map<std::string, std::vector<uint16_t>> flows;
    const std::vector<FlowSlot> slots = FlowSlots();
    for (const FlowSlot& slot : slots) {
      const int count = slot.key[0] == 'd' ? kCvoFrames - 1 : kCvoFrames - 2;
      std::vector<uint16_t>& codes = flows[slot.key];
      codes.resize(static_cast<size_t>(size) * size * 2 * count, kFlowCodeZero);
      const CorrespondenceResult match =
          Correspondence(scene, cameras[slot.frame0], cameras[slot.frame1]);
      for (int y = 0; y < size; ++y) {
        for (int x = 0; x < size; ++x) {
          const cv::Vec2d f = match.flow.at<cv::Vec2d>(y, x);
          const size_t at =
              (static_cast<size_t>(y) * size + x) * 2 * count + 2 * slot.slot;
          codes[at] = FlowCode(f[0]);
          codes[at + 1] = FlowCode(f[1]);
        }
      }
    }
    for (const auto& [name, codes] : flows) {
      const int count = static_cast<int>(codes.size() / (size * size * 2));
      values[ValueKey(index, name.c_str())] = SerializeLegacyNdarray(
          LegacyDType::kUint16,
          {size, size, 2 * count},
          ByteSpan(reinterpret_cast<const uint8_t*>(codes.data()),
                   codes.size() * 2));
    }
  }
  std::vector<std::string> keys;
  for (const auto& [key, value] : values) keys.push_back(key);
  values["__samples__"] = SerializeLegacyIntList(samples);
  values["__valid_keys__"] = SerializeLegacyStringList({"imgs",
                                                        "imgs_blur",
                                                        "fflows",
                                                        "bflows",
                                                        "delta_fflows",
                                                        "delta_bflows"});
  values["__keys__"] = SerializeLegacyStringList(keys);

  size_t total = 0;
  for (const auto& [key, value] : values) total += value.size() + 8192;
  MDB_env* env = nullptr;
  if (mdb_env_create(&env) != 0) throw FileError(path, "mdb_env_create");
  auto close = [&] { mdb_env_close(env); };
  int rc = mdb_env_set_mapsize(env, 2 * total + (size_t{1} << 22));
  if (rc == 0) rc = mdb_env_open(env, path.c_str(), MDB_NOSUBDIR, 0644);
  if (rc != 0) {
    close();
    throw FileError(path,
                    std::string("cannot create LMDB: ") + mdb_strerror(rc));
  }
  MDB_txn* txn = nullptr;
  MDB_dbi dbi = 0;
  rc = mdb_txn_begin(env, nullptr, 0, &txn);
  if (rc == 0) rc = mdb_dbi_open(txn, nullptr, 0, &dbi);
  if (rc != 0) {
    close();
    throw FileError(path, std::string("LMDB write: ") + mdb_strerror(rc));
  }
  try {
    for (const auto& [key, value] : values)
      PutValue(txn, dbi, path, key, value);
  } catch (...) {
    mdb_txn_abort(txn);
    close();
    throw;
  }
  rc = mdb_txn_commit(txn);
  close();
  if (rc != 0) {
    throw FileError(path, std::string("LMDB commit: ") + mdb_strerror(rc));
  }
}

void SynthCvo(const SynthOptions& options) {
  if (options.out.empty()) {
    throw std::invalid_argument("synth cvo: --out is required");
  }
  if (options.sequences < 1) {
    throw std::invalid_argument("synth cvo: sequences must be >= 1");
  }
  std::error_code error;
  fs::create_directories(options.out, error);
  if (error) {
    throw FileError(options.out, "cannot create folder: " + error.message());
  }
  // Videos always have CVO's 7 frames (the layout fixes them); --frames does
  // not apply. Train: `sequences` videos; test: one.
  // Progress by database (a video is written in one go).
  SynthFrames frames_written(options, 2);
  WriteCvoLmdb(
      options.out / "cvo_train.lmdb", "train", options.sequences, options.seed);
  frames_written.Written();
  WriteCvoLmdb(options.out / "cvo_test.lmdb", "test", 1, options.seed);
  frames_written.Written();
}

}  // namespace

// ---------------------------------------------------------------------------

int LegacyDTypeSize(LegacyDType dtype) {
  switch (dtype) {
    case LegacyDType::kInt8:
    case LegacyDType::kUint8:
      return 1;
    case LegacyDType::kInt16:
    case LegacyDType::kUint16:
    case LegacyDType::kFloat16:
      return 2;
    case LegacyDType::kInt32:
    case LegacyDType::kUint32:
    case LegacyDType::kFloat32:
      return 4;
    case LegacyDType::kInt64:
    case LegacyDType::kUint64:
    case LegacyDType::kFloat64:
      return 8;
  }
  return 1;
}

const char* LegacyDTypeName(LegacyDType dtype) {
  switch (dtype) {
    case LegacyDType::kInt8:
      return "int8";
    case LegacyDType::kUint8:
      return "uint8";
    case LegacyDType::kInt16:
      return "int16";
    case LegacyDType::kUint16:
      return "uint16";
    case LegacyDType::kInt32:
      return "int32";
    case LegacyDType::kUint32:
      return "uint32";
    case LegacyDType::kInt64:
      return "int64";
    case LegacyDType::kUint64:
      return "uint64";
    case LegacyDType::kFloat16:
      return "float16";
    case LegacyDType::kFloat32:
      return "float32";
    case LegacyDType::kFloat64:
      return "float64";
  }
  return "?";
}

LegacyNdarray ParseLegacyNdarray(ByteSpan bytes) {
  const LegacyObject object = ParseLegacyObject(bytes);
  if (object.value.kind != PyValue::Kind::kNdarray) {
    Fail("the serialised object is not a numpy array");
  }
  if (object.num_tensors != 0 || object.num_sparse_tensors != 0 ||
      object.num_ndarrays != 1 || object.value.integer != 0) {
    Fail("header counts " + std::to_string(object.num_tensors) + " tensors, " +
         std::to_string(object.num_sparse_tensors) + " sparse tensors, " +
         std::to_string(object.num_ndarrays) +
         " ndarrays; one numpy array has 0, 0, 1");
  }
  return ReadTensorMessage(bytes, object.tensors_at);
}

std::vector<int64_t> ParseLegacyIntList(ByteSpan bytes) {
  const LegacyObject object = ParseLegacyObject(bytes);
  if (object.value.kind != PyValue::Kind::kList) {
    Fail("the serialised object is not a list");
  }
  std::vector<int64_t> values;
  for (const PyValue& item : object.value.items) {
    if (item.kind != PyValue::Kind::kInt) Fail("list item is not an int");
    values.push_back(item.integer);
  }
  return values;
}

std::vector<std::string> ParseLegacyStringList(ByteSpan bytes) {
  const LegacyObject object = ParseLegacyObject(bytes);
  if (object.value.kind != PyValue::Kind::kList) {
    Fail("the serialised object is not a list");
  }
  std::vector<std::string> values;
  for (const PyValue& item : object.value.items) {
    if (item.kind != PyValue::Kind::kString &&
        item.kind != PyValue::Kind::kBytes) {
      Fail("list item is not a str");
    }
    values.push_back(item.text);
  }
  return values;
}

Bytes SerializeLegacyNdarray(LegacyDType dtype,
                             const std::vector<int64_t>& shape,
                             ByteSpan data) {
  uint64_t elements = 1;
  for (int64_t size : shape) {
    if (size < 0) throw std::invalid_argument("negative ndarray dimension");
    elements *= static_cast<uint64_t>(size);
  }
  if (elements * static_cast<uint64_t>(LegacyDTypeSize(dtype)) != data.size()) {
    throw std::invalid_argument("ndarray data does not match its shape");
  }
  WColumn index;  // Int32 column "15": the ndarray's index 0
  index.name = std::to_string(kTagNdarray);
  index.type = fb::kTypeInt;
  index.bit_width = 32;
  index.is_signed = true;
  index.length = 1;
  Bytes value;
  AppendU32LE(value, 0);
  index.buffers = {Bytes{}, value};
  return WriteLegacyObject(SequenceUnion("list", std::move(index), 1),
                           {WTensor{dtype, shape, data}});
}

Bytes SerializeLegacyIntList(const std::vector<int64_t>& values) {
  WColumn ints;
  ints.name = std::to_string(kTagInt);
  ints.type = fb::kTypeInt;
  ints.bit_width = 64;
  ints.is_signed = true;
  ints.length = static_cast<int64_t>(values.size());
  Bytes data;
  for (int64_t v : values) AppendU64LE(data, static_cast<uint64_t>(v));
  ints.buffers = {Bytes{}, data};
  const int64_t n = static_cast<int64_t>(values.size());
  return WriteLegacyObject(
      SequenceUnion("list", ListOf(SequenceUnion("", std::move(ints), n)), 1),
      {});
}

Bytes SerializeLegacyStringList(const std::vector<std::string>& values) {
  WColumn strings;
  strings.name = std::to_string(kTagString);
  strings.type = fb::kTypeUtf8;
  strings.length = static_cast<int64_t>(values.size());
  Bytes offsets, data;
  AppendU32LE(offsets, 0);
  for (const std::string& v : values) {
    data.insert(data.end(), v.begin(), v.end());
    AppendU32LE(offsets, static_cast<uint32_t>(data.size()));
  }
  strings.buffers = {Bytes{}, offsets, data};
  const int64_t n = static_cast<int64_t>(values.size());
  return WriteLegacyObject(
      SequenceUnion(
          "list", ListOf(SequenceUnion("", std::move(strings), n)), 1),
      {});
}

PinholeCamera CvoSynthCamera() {
  PinholeCamera camera;
  camera.width = kCvoSynthSize;
  camera.height = kCvoSynthSize;
  camera.fx = camera.fy = 140.0;
  camera.cx = camera.cy = (kCvoSynthSize - 1) / 2.0;
  return camera;
}

SynthTrajectoryOptions CvoSynthMotion() {
  SynthTrajectoryOptions motion;
  motion.step = 0.06;
  motion.turn_degrees = 1.0;
  return motion;
}

int CvoSynthSequence(const std::string& split, int index) {
  return (split == "test" ? 1000 : 0) + index;
}

const DatasetReader& CvoReader() {
  static const DatasetReader reader{&OpenCvo,
                                    &SynthCvo,
                                    {"train", "test"},
                                    {"clean", "final"},
                                    {},
                                    "docs/datasets/cvo.md",
                                    {TaskKind::kFlow}};
  return reader;
}

}  // namespace panconvert
