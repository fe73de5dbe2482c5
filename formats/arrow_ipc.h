#pragma once

// The Arrow IPC layout pyarrow's legacy serialisation writes and
// formats/pyarrow_legacy.h reads: field indices of the flatbuffer tables,
// the message framing and alignments, and pyarrow's union tags.

#include <cstddef>
#include <cstdint>

namespace panconvert::arrow_ipc {

// Arrow IPC (format/Message.fbs, Schema.fbs, Tensor.fbs of apache/arrow; the
// framing of cpp/src/arrow/ipc/message.cc WriteMessage).

// Field indices: a flatbuffers union field takes two slots (type, value).
namespace fb {
// table Message
inline constexpr int kMessageVersion = 0, kMessageHeaderType = 1,
                     kMessageHeader = 2, kMessageBodyLength = 3;
// union MessageHeader
inline constexpr uint8_t kHeaderSchema = 1, kHeaderRecordBatch = 3,
                         kHeaderTensor = 4;
// enum MetadataVersion
inline constexpr int16_t kV4 = 3, kV5 = 4;
// table Schema
inline constexpr int kSchemaEndianness = 0, kSchemaFields = 1;
// table Field
inline constexpr int kFieldName = 0, kFieldNullable = 1, kFieldTypeType = 2,
                     kFieldType = 3, kFieldDictionary = 4, kFieldChildren = 5;
// union Type
inline constexpr uint8_t kTypeNull = 1, kTypeInt = 2, kTypeFloatingPoint = 3,
                         kTypeBinary = 4, kTypeUtf8 = 5, kTypeBool = 6,
                         kTypeList = 12, kTypeUnion = 14;
// table Int / FloatingPoint / Union
inline constexpr int kIntBitWidth = 0, kIntIsSigned = 1, kFloatPrecision = 0,
                     kUnionMode = 0, kUnionTypeIds = 1;
inline constexpr int16_t kUnionDense = 1;
// table RecordBatch
inline constexpr int kBatchLength = 0, kBatchNodes = 1, kBatchBuffers = 2,
                     kBatchCompression = 3;
// table Tensor
inline constexpr int kTensorTypeType = 0, kTensorType = 1, kTensorShape = 2,
                     kTensorStrides = 3, kTensorData = 4;
// table TensorDim
inline constexpr int kDimSize = 0, kDimName = 1;
}  // namespace fb

inline constexpr uint32_t kContinuation = 0xFFFFFFFFu;
// cpp/src/arrow/ipc/util.h.
inline constexpr size_t kIpcAlignment = 8;
inline constexpr size_t kTensorAlignment = 64;

// pyarrow's PythonType tags (serialize.h), the names of the union children.
inline constexpr int kTagNone = 0, kTagInt = 2, kTagBytes = 4, kTagString = 5,
                     kTagDouble = 8, kTagList = 10, kTagTuple = 12,
                     kTagNdarray = 15;

inline size_t AlignUp(size_t value, size_t align) {
  return (value + align - 1) / align * align;
}

}  // namespace panconvert::arrow_ipc
