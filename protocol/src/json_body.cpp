#include "json_body.hpp"

#include <cmath>
#include <exception>

#include "byte_io.hpp"

namespace markerfill::protocol::detail {

namespace {

// Deeper documents are rejected before parsing so that no recursive step (parse, compare,
// dump, destroy) can exhaust the stack on hostile input.
constexpr std::size_t max_json_depth = 64;

bool exceeds_depth(std::string_view text, std::size_t max_depth) {
  std::size_t depth = 0;
  bool in_string = false;
  bool escaped = false;
  for (char c : text) {
    if (in_string) {
      if (escaped) {
        escaped = false;
      } else if (c == '\\') {
        escaped = true;
      } else if (c == '"') {
        in_string = false;
      }
    } else if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      if (++depth > max_depth) return true;
    } else if ((c == ']' || c == '}') && depth > 0) {
      --depth;
    }
  }
  return false;
}

const nlohmann::json* find(const nlohmann::json& object, const char* key) {
  const auto it = object.find(key);
  return it == object.end() ? nullptr : &*it;
}

}  // namespace

DecodeResult<JsonMessage> decode_json_message(std::span<const std::byte> bytes,
                                              MessageType expected_type,
                                              const DecodeOptions& options) {
  DecodeResult<MessageHeader> peeked = peek_header(bytes, options);
  if (!peeked) return peeked.error();
  const MessageHeader& header = *peeked;
  if (header.type != expected_type) return DecodeError::unexpected_type;
  const std::size_t body_bytes = header.total_length - header.body_offset;
  if (body_bytes > options.max_json_body_bytes) return DecodeError::too_large;
  const std::string_view text(reinterpret_cast<const char*>(bytes.data() + header.body_offset),
                              body_bytes);
  if (exceeds_depth(text, max_json_depth)) return DecodeError::bad_json;
  JsonMessage message{header, {}};
  try {
    message.body = nlohmann::json::parse(text.begin(), text.end(), nullptr,
                                         /*allow_exceptions=*/false);
  } catch (const std::exception&) {
    // Only allocation failure is left once exceptions are disabled; report it as bad input.
    return DecodeError::bad_json;
  }
  if (message.body.is_discarded() || !message.body.is_object()) return DecodeError::bad_json;
  return message;
}

EncodeStatus encode_json_message(MessageType type, std::string_view stream,
                                 const nlohmann::json& body, std::vector<std::byte>& out,
                                 const EncodeOptions& options) {
  const bool empty_ok = stream.empty() && type_allows_empty_stream(type);
  if (!empty_ok && !is_valid_stream_name(stream)) return EncodeError::bad_name;
  std::string text;
  try {
    text = body.dump();
  } catch (const std::exception&) {
    return EncodeError::bad_field;  // a string that is not valid UTF-8
  }
  if (text.size() > options.max_json_body_bytes) return EncodeError::too_large;
  const std::size_t offset = body_offset_for(stream.size());
  const std::size_t total = offset + text.size();
  if (total > options.max_message_bytes || total > std::numeric_limits<std::uint32_t>::max()) {
    return EncodeError::too_large;
  }
  out.resize(total);
  write_header(out.data(), static_cast<std::uint8_t>(type), 0, static_cast<std::uint32_t>(total),
               stream);
  if (!text.empty()) std::memcpy(out.data() + offset, text.data(), text.size());
  return {};
}

bool is_valid_utf8(std::string_view text) {
  std::size_t i = 0;
  while (i < text.size()) {
    const auto lead = static_cast<unsigned char>(text[i]);
    std::size_t length = 0;
    std::uint32_t code = 0;
    std::uint32_t min_code = 0;
    if (lead < 0x80) {
      ++i;
      continue;
    } else if ((lead & 0xE0) == 0xC0) {
      length = 2;
      code = lead & 0x1Fu;
      min_code = 0x80;
    } else if ((lead & 0xF0) == 0xE0) {
      length = 3;
      code = lead & 0x0Fu;
      min_code = 0x800;
    } else if ((lead & 0xF8) == 0xF0) {
      length = 4;
      code = lead & 0x07u;
      min_code = 0x10000;
    } else {
      return false;
    }
    if (text.size() - i < length) return false;
    for (std::size_t k = 1; k < length; ++k) {
      const auto next = static_cast<unsigned char>(text[i + k]);
      if ((next & 0xC0) != 0x80) return false;
      code = (code << 6) | (next & 0x3Fu);
    }
    if (code < min_code || code > 0x10FFFF || (code >= 0xD800 && code <= 0xDFFF)) return false;
    i += length;
  }
  return true;
}

bool read_uint(const nlohmann::json& object, const char* key, bool required, std::uint64_t max,
               std::uint64_t& out) {
  const nlohmann::json* value = find(object, key);
  if (value == nullptr) return !required;
  if (!value->is_number_unsigned()) return false;
  const std::uint64_t v = value->get<std::uint64_t>();
  if (v > max) return false;
  out = v;
  return true;
}

bool read_int64(const nlohmann::json& object, const char* key, bool required, std::int64_t& out) {
  const nlohmann::json* value = find(object, key);
  if (value == nullptr) return !required;
  if (value->is_number_unsigned()) {
    const std::uint64_t v = value->get<std::uint64_t>();
    if (v > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max())) return false;
    out = static_cast<std::int64_t>(v);
    return true;
  }
  if (!value->is_number_integer()) return false;
  out = value->get<std::int64_t>();
  return true;
}

bool read_number(const nlohmann::json& object, const char* key, bool required, double& out) {
  const nlohmann::json* value = find(object, key);
  if (value == nullptr) return !required;
  if (!value->is_number()) return false;
  const double v = value->get<double>();
  if (!std::isfinite(v)) return false;
  out = v;
  return true;
}

bool read_string(const nlohmann::json& object, const char* key, bool required, std::string& out) {
  const nlohmann::json* value = find(object, key);
  if (value == nullptr) return !required;
  if (!value->is_string()) return false;
  out = value->get_ref<const std::string&>();
  return true;
}

bool read_object(const nlohmann::json& object, const char* key, bool required,
                 nlohmann::json& out) {
  const nlohmann::json* value = find(object, key);
  if (value == nullptr) return !required;
  if (!value->is_object()) return false;
  out = *value;
  return true;
}

}  // namespace markerfill::protocol::detail
