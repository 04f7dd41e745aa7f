#include "markerfill/protocol/header.hpp"

#include <algorithm>

#include "byte_io.hpp"
#include "markerfill/protocol/version.hpp"

namespace markerfill::protocol {

namespace {

bool is_stream_char(char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' ||
         c == '.' || c == '-';
}

bool is_known_type(std::uint8_t type) {
  return type >= static_cast<std::uint8_t>(MessageType::frame) &&
         type <= static_cast<std::uint8_t>(MessageType::control);
}

std::uint8_t defined_flags(MessageType type) {
  return type == MessageType::frame ? frame_flags_defined : std::uint8_t{0};
}

}  // namespace

const char* to_string(MessageType type) {
  switch (type) {
    case MessageType::frame:
      return "frame";
    case MessageType::metadata:
      return "metadata";
    case MessageType::end_of_stream:
      return "end_of_stream";
    case MessageType::status:
      return "status";
    case MessageType::control:
      return "control";
  }
  return "unknown";
}

bool is_valid_stream_name(std::string_view name) {
  return !name.empty() && name.size() <= max_stream_name_bytes &&
         std::all_of(name.begin(), name.end(), is_stream_char);
}

bool type_allows_empty_stream(MessageType type) {
  return type == MessageType::status || type == MessageType::control;
}

DecodeResult<MessageHeader> peek_header(std::span<const std::byte> bytes,
                                        const DecodeOptions& options) {
  if (bytes.size() > options.max_message_bytes) return DecodeError::too_large;
  if (bytes.size() < fixed_header_bytes) return DecodeError::too_short;
  const std::byte* p = bytes.data();
  for (std::size_t i = 0; i < sizeof magic; ++i) {
    if (detail::load_u8(p + i) != static_cast<std::uint8_t>(magic[i]))
      return DecodeError::bad_magic;
  }
  MessageHeader header;
  header.version = detail::load_u16(p + 4);
  if (header.version != protocol_version) return DecodeError::unsupported_version;
  const std::uint8_t type = detail::load_u8(p + 6);
  if (!is_known_type(type)) return DecodeError::unknown_type;
  header.type = static_cast<MessageType>(type);
  header.flags = detail::load_u8(p + 7);
  if ((header.flags & ~defined_flags(header.type)) != 0) return DecodeError::bad_flags;
  header.total_length = detail::load_u32(p + 8);
  if (header.total_length > options.max_message_bytes) return DecodeError::too_large;
  if (header.total_length != bytes.size()) return DecodeError::bad_length;

  const std::size_t name_bytes = detail::load_u8(p + 12);
  header.body_offset = body_offset_for(name_bytes);
  if (header.body_offset > bytes.size()) return DecodeError::bad_length;
  header.stream =
      std::string_view(reinterpret_cast<const char*>(p + fixed_header_bytes), name_bytes);
  const bool empty_ok = header.stream.empty() && type_allows_empty_stream(header.type);
  if (!empty_ok && !is_valid_stream_name(header.stream)) return DecodeError::bad_name;
  for (std::size_t i = fixed_header_bytes + name_bytes; i < header.body_offset; ++i) {
    if (detail::load_u8(p + i) != 0) return DecodeError::bad_padding;
  }
  return header;
}

namespace detail {

void write_header(std::byte* out, std::uint8_t type, std::uint8_t flags, std::uint32_t total_length,
                  std::string_view stream) {
  for (std::size_t i = 0; i < sizeof magic; ++i)
    store_u8(out + i, static_cast<std::uint8_t>(magic[i]));
  store_u16(out + 4, protocol_version);
  store_u8(out + 6, type);
  store_u8(out + 7, flags);
  store_u32(out + 8, total_length);
  store_u8(out + 12, static_cast<std::uint8_t>(stream.size()));
  if (!stream.empty()) std::memcpy(out + fixed_header_bytes, stream.data(), stream.size());
  const std::size_t body = body_offset_for(stream.size());
  for (std::size_t i = fixed_header_bytes + stream.size(); i < body; ++i) store_u8(out + i, 0);
}

}  // namespace detail

}  // namespace markerfill::protocol
