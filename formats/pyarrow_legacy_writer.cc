#include "formats/pyarrow_legacy_writer.h"

#include "formats/arrow_ipc.h"
#include "formats/flatbuffer.h"

#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace panconvert {
namespace {

using namespace arrow_ipc;  // NOLINT: the layout's constants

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

// The Tensor message header of one ndarray: type, shape, row-major
// strides and the body buffer.
FbObjectPtr TensorHeader(const WTensor& tensor) {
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
  return FbTable({
      FbScalar<uint8_t>(fb::kTensorTypeType, type_type),
      FbChild(fb::kTensorType, FbTable(std::move(type_fields))),
      FbChild(fb::kTensorShape, FbTables(std::move(dims))),
      FbChild(fb::kTensorStrides, FbInlineVector(strides, 8)),
      data,
  });
}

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
    const FbObjectPtr header = TensorHeader(tensor);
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

}  // namespace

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

}  // namespace panconvert
