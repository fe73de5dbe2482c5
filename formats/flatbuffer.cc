#include "formats/flatbuffer.h"

#include <cstring>
#include <utility>

namespace panconvert {
namespace {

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

}  // namespace

void ThrowFlatBufferError(const std::string& reason) {
  throw FlatBufferError(reason);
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

FbObjectPtr FbString(const std::string& text) {
  auto object = std::make_shared<FbObject>();
  object->kind = FbObject::Kind::kString;
  object->text = text;
  return object;
}

void PadTo(Bytes& out, size_t align) {
  while (out.size() % align != 0) out.push_back(0);
}

Bytes FinishFlatBuffer(const FbObject& root) {
  Bytes out(4, 0);
  const size_t table = WriteFbObject(out, root);
  Patch32(out, 0, static_cast<uint32_t>(table));
  return out;
}

}  // namespace panconvert
