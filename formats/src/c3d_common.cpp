#include "c3d_common.hpp"

#include <bit>
#include <cmath>
#include <cstring>

namespace markerfill::formats::detail {

const char* processor_name(C3dProcessor processor) {
  switch (processor) {
    case C3dProcessor::intel:
      return "Intel";
    case C3dProcessor::dec:
      return "DEC";
    case C3dProcessor::mips:
      return "MIPS";
  }
  return "unknown";
}

double vax_float_to_double(std::uint16_t high_word, std::uint16_t low_word) {
  const bool negative = (high_word & 0x8000U) != 0;
  const int exponent = (high_word >> 7) & 0xff;
  if (exponent == 0) {
    // Zero (sign 0) or the VAX "reserved operand" (sign 1); neither is a usable number.
    return negative ? std::nan("") : 0.0;
  }
  const std::uint32_t fraction = (static_cast<std::uint32_t>(high_word & 0x7fU) << 16) | low_word;
  const double mantissa = 1.0 + static_cast<double>(fraction) / 8388608.0;  // 2^23
  const double magnitude = std::ldexp(mantissa, exponent - 129);
  return negative ? -magnitude : magnitude;
}

std::uint16_t C3dDecoder::u16(std::size_t offset) const {
  const auto b0 = static_cast<std::uint16_t>(bytes_[offset]);
  const auto b1 = static_cast<std::uint16_t>(bytes_[offset + 1]);
  return processor_ == C3dProcessor::mips ? static_cast<std::uint16_t>((b0 << 8) | b1)
                                          : static_cast<std::uint16_t>((b1 << 8) | b0);
}

double C3dDecoder::f32(std::size_t offset) const {
  if (processor_ == C3dProcessor::dec) {
    // Two little-endian 16-bit words, the one with sign and exponent first.
    return vax_float_to_double(u16(offset), u16(offset + 2));
  }
  std::uint32_t bits = 0;
  for (int i = 0; i < 4; ++i) {
    const std::uint32_t byte = bytes_[offset + static_cast<std::size_t>(i)];
    bits |= processor_ == C3dProcessor::mips ? byte << (8 * (3 - i)) : byte << (8 * i);
  }
  return static_cast<double>(std::bit_cast<float>(bits));
}

namespace {

char upper(char c) {
  return (c >= 'a' && c <= 'z') ? static_cast<char>(c - 'a' + 'A') : c;
}

bool same_name(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) {
    return false;
  }
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (upper(a[i]) != upper(b[i])) {
      return false;
    }
  }
  return true;
}

std::string trim_c3d_string(std::string text) {
  while (!text.empty() && (text.back() == ' ' || text.back() == '\0')) {
    text.pop_back();
  }
  std::size_t begin = 0;
  while (begin < text.size() && text[begin] == ' ') {
    ++begin;
  }
  return text.substr(begin);
}

struct RawParameter {
  int group_id;
  C3dParameter parameter;
};

}  // namespace

Result<C3dParameters> C3dParameters::parse(const C3dDecoder& decoder, std::size_t section_start,
                                           std::string_view source_name) {
  C3dParameters result(decoder);
  const std::size_t file_size = decoder.bytes().size();
  if (!decoder.has(section_start, 4)) {
    return io_error(source_name,
                    "truncated parameter section at byte " + std::to_string(section_start));
  }
  std::vector<std::pair<int, std::string>> groups;
  std::vector<RawParameter> raw;
  std::size_t pos = section_start + 4;
  while (true) {
    if (!decoder.has(pos, 2)) {
      // A chain that reaches the end of the file without a terminator: everything before was
      // complete, so stop here.
      break;
    }
    const int name_length = std::abs(static_cast<int>(decoder.i8(pos)));
    const int id = decoder.i8(pos + 1);
    if (name_length == 0) {
      break;
    }
    const std::size_t name_pos = pos + 2;
    const std::size_t offset_pos = name_pos + static_cast<std::size_t>(name_length);
    if (!decoder.has(name_pos, static_cast<std::size_t>(name_length) + 2)) {
      return io_error(source_name, "truncated parameter section at byte " + std::to_string(pos));
    }
    const std::string name(reinterpret_cast<const char*>(decoder.bytes().data() + name_pos),
                           static_cast<std::size_t>(name_length));
    const std::int16_t offset = decoder.i16(offset_pos);
    if (offset < 0 || offset == 1) {
      return io_error(source_name, "corrupt parameter section: entry '" + name + "' at byte " +
                                       std::to_string(pos) + " has offset " +
                                       std::to_string(offset) + " to the next entry");
    }
    const bool last = offset == 0;
    const std::size_t next = offset_pos + static_cast<std::size_t>(offset);
    if (id < 0) {
      groups.emplace_back(-id, name);
    } else if (id > 0) {
      const std::size_t type_pos = offset_pos + 2;
      if (!decoder.has(type_pos, 2)) {
        return io_error(source_name,
                        "truncated parameter section at byte " + std::to_string(type_pos));
      }
      const int type_code = decoder.i8(type_pos);
      if (type_code != -1 && type_code != 1 && type_code != 2 && type_code != 4) {
        return io_error(source_name, "corrupt parameter section: parameter '" + name +
                                         "' at byte " + std::to_string(pos) + " has type " +
                                         std::to_string(type_code));
      }
      const std::size_t dimension_count = decoder.u8(type_pos + 1);
      const std::size_t dims_pos = type_pos + 2;
      if (!decoder.has(dims_pos, dimension_count)) {
        return io_error(source_name,
                        "truncated parameter section at byte " + std::to_string(dims_pos));
      }
      RawParameter entry{id, C3dParameter{}};
      C3dParameter& parameter = entry.parameter;
      parameter.name = name;
      parameter.type = static_cast<C3dType>(type_code);
      parameter.data_offset = dims_pos + dimension_count;
      const std::size_t element_bytes = static_cast<std::size_t>(std::abs(type_code));
      const std::size_t available = file_size - parameter.data_offset;
      std::size_t count = 1;
      for (std::size_t d = 0; d < dimension_count; ++d) {
        const std::uint8_t dimension = decoder.u8(dims_pos + d);
        parameter.dimensions.push_back(dimension);
        count *= dimension;
        if (count * element_bytes > available) {
          return io_error(source_name, "truncated parameter section: parameter '" + name +
                                           "' at byte " + std::to_string(pos) +
                                           " extends past the end of the file");
        }
      }
      if (count * element_bytes > available) {
        return io_error(source_name, "truncated parameter section at byte " +
                                         std::to_string(parameter.data_offset));
      }
      parameter.element_count = count;
      const std::size_t data_end = parameter.data_offset + count * element_bytes;
      if (!last && data_end > next) {
        return io_error(source_name, "corrupt parameter section: data of parameter '" + name +
                                         "' at byte " + std::to_string(pos) +
                                         " overruns the next entry");
      }
      raw.push_back(std::move(entry));
    }
    if (last || next >= file_size) {
      break;
    }
    pos = next;
  }
  result.parameters_.reserve(raw.size());
  for (RawParameter& entry : raw) {
    for (const auto& [group_id, group_name] : groups) {
      if (group_id == entry.group_id) {
        entry.parameter.group = group_name;
        break;
      }
    }
    result.parameters_.push_back(std::move(entry.parameter));
  }
  return result;
}

const C3dParameter* C3dParameters::find(std::string_view group, std::string_view name) const {
  for (const C3dParameter& parameter : parameters_) {
    if (same_name(parameter.group, group) && same_name(parameter.name, name)) {
      return &parameter;
    }
  }
  return nullptr;
}

std::optional<double> C3dParameters::number(const C3dParameter& parameter,
                                            std::size_t index) const {
  if (index >= parameter.element_count) {
    return std::nullopt;
  }
  switch (parameter.type) {
    case C3dType::byte:
      return decoder_.u8(parameter.data_offset + index);
    case C3dType::int16:
      return decoder_.i16(parameter.data_offset + 2 * index);
    case C3dType::real:
      return decoder_.f32(parameter.data_offset + 4 * index);
    case C3dType::character:
      return std::nullopt;
  }
  return std::nullopt;
}

std::optional<double> C3dParameters::unsigned_number(const C3dParameter& parameter,
                                                     std::size_t index) const {
  if (parameter.type == C3dType::int16 && index < parameter.element_count) {
    return decoder_.u16(parameter.data_offset + 2 * index);
  }
  return number(parameter, index);
}

std::vector<std::string> C3dParameters::strings(const C3dParameter& parameter) const {
  std::vector<std::string> out;
  if (parameter.type != C3dType::character || parameter.element_count == 0) {
    return out;
  }
  const std::size_t length = parameter.dimensions.empty() ? 1 : parameter.dimensions[0];
  const std::size_t count = parameter.element_count / length;
  const auto* base = reinterpret_cast<const char*>(decoder_.bytes().data() + parameter.data_offset);
  out.reserve(count);
  for (std::size_t i = 0; i < count; ++i) {
    out.push_back(trim_c3d_string(std::string(base + i * length, length)));
  }
  return out;
}

void C3dEncoder::u16(std::span<std::uint8_t> bytes, std::size_t offset, std::uint16_t value) const {
  const auto low = static_cast<std::uint8_t>(value & 0xff);
  const auto high = static_cast<std::uint8_t>(value >> 8);
  bytes[offset] = processor_ == C3dProcessor::mips ? high : low;
  bytes[offset + 1] = processor_ == C3dProcessor::mips ? low : high;
}

void C3dEncoder::f32(std::span<std::uint8_t> bytes, std::size_t offset, float value) const {
  const auto bits = std::bit_cast<std::uint32_t>(value);
  if (processor_ == C3dProcessor::dec) {
    // VAX F: the IEEE single layout with the exponent 2 higher (see vax_float_to_double).
    const std::uint32_t sign = bits & 0x80000000U;
    const int exponent = static_cast<int>((bits >> 23) & 0xffU) + 2;
    std::uint32_t vax = 0;
    if (exponent > 2) {  // IEEE zero and subnormals are below the VAX range: 0
      vax = exponent > 255
                ? sign | 0x7fffffffU
                : sign | (static_cast<std::uint32_t>(exponent) << 23) | (bits & 0x7fffffU);
    }
    u16(bytes, offset, static_cast<std::uint16_t>(vax >> 16));
    u16(bytes, offset + 2, static_cast<std::uint16_t>(vax & 0xffffU));
    return;
  }
  for (std::size_t i = 0; i < 4; ++i) {
    const std::size_t shift = processor_ == C3dProcessor::mips ? 8 * (3 - i) : 8 * i;
    bytes[offset + i] = static_cast<std::uint8_t>((bits >> shift) & 0xffU);
  }
}

void put_u8(std::vector<std::uint8_t>& out, std::uint8_t value) {
  out.push_back(value);
}

void put_u16_le(std::vector<std::uint8_t>& out, std::uint16_t value) {
  out.push_back(static_cast<std::uint8_t>(value & 0xff));
  out.push_back(static_cast<std::uint8_t>(value >> 8));
}

void put_f32_le(std::vector<std::uint8_t>& out, float value) {
  const auto bits = std::bit_cast<std::uint32_t>(value);
  for (int i = 0; i < 4; ++i) {
    out.push_back(static_cast<std::uint8_t>((bits >> (8 * i)) & 0xff));
  }
}

void set_u16_le(std::vector<std::uint8_t>& out, std::size_t offset, std::uint16_t value) {
  out[offset] = static_cast<std::uint8_t>(value & 0xff);
  out[offset + 1] = static_cast<std::uint8_t>(value >> 8);
}

void set_f32_le(std::vector<std::uint8_t>& out, std::size_t offset, float value) {
  const auto bits = std::bit_cast<std::uint32_t>(value);
  for (std::size_t i = 0; i < 4; ++i) {
    out[offset + i] = static_cast<std::uint8_t>((bits >> (8 * i)) & 0xff);
  }
}

}  // namespace markerfill::formats::detail
