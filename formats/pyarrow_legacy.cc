#include "formats/pyarrow_legacy.h"

#include "formats/arrow_ipc.h"
#include "formats/flatbuffer.h"

#include <algorithm>
#include <cstring>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace panconvert {
namespace {

using namespace arrow_ipc;  // NOLINT: the layout's constants

// Nesting bound of the tables we follow (schema fields nest one level per
// Python list; pyarrow's own limit is 100).
constexpr int kMaxDepth = 100;

[[noreturn]] void Fail(const std::string& reason) {
  throw LegacyFormatError(reason);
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

// Element `offset` of a Utf8 / Binary child: offsets buffer 1, data 2.
std::string StringElement(const Column& child, int32_t offset) {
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
  return std::string(
      reinterpret_cast<const char*>(child.buffers[2].data()) + begin,
      static_cast<size_t>(end - begin));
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
      value.kind =
          tag == kTagString ? PyValue::Kind::kString : PyValue::Kind::kBytes;
      value.text = StringElement(child, offset);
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

// Runs `parse`, a flatbuffer's error becoming LegacyFormatError.
template <typename Parse>
auto Rethrown(Parse&& parse) {
  try {
    return parse();
  } catch (const FlatBufferError& error) {
    throw LegacyFormatError(error.what());
  }
}

}  // namespace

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
  return Rethrown([&] {
    const LegacyObject object = ParseLegacyObject(bytes);
    if (object.value.kind != PyValue::Kind::kNdarray) {
      Fail("the serialised object is not a numpy array");
    }
    if (object.num_tensors != 0 || object.num_sparse_tensors != 0 ||
        object.num_ndarrays != 1 || object.value.integer != 0) {
      Fail("header counts " + std::to_string(object.num_tensors) +
           " tensors, " + std::to_string(object.num_sparse_tensors) +
           " sparse tensors, " + std::to_string(object.num_ndarrays) +
           " ndarrays; one numpy array has 0, 0, 1");
    }
    return ReadTensorMessage(bytes, object.tensors_at);
  });
}

std::vector<int64_t> ParseLegacyIntList(ByteSpan bytes) {
  return Rethrown([&] {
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
  });
}

std::vector<std::string> ParseLegacyStringList(ByteSpan bytes) {
  return Rethrown([&] {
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
  });
}

}  // namespace panconvert
