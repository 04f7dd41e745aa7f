#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>

#include "markerfill/protocol/errors.hpp"

namespace markerfill::protocol {

// Numeric values are on the wire.
enum class MessageType : std::uint8_t {
  frame = 1,
  metadata = 2,
  end_of_stream = 3,
  status = 4,
  control = 5,
};

const char* to_string(MessageType type);

inline constexpr char magic[4] = {'M', 'K', 'F', 'L'};

// Header flag bits. Only Frame defines any; every other bit, and every bit on other message
// types, must be zero (DecodeError::bad_flags otherwise).
inline constexpr std::uint8_t frame_flag_has_sd = 0x01;    // per-marker f32 sd block present
inline constexpr std::uint8_t frame_flag_smoothed = 0x02;  // output of the fixed-lag smoother
inline constexpr std::uint8_t frame_flags_defined = frame_flag_has_sd | frame_flag_smoothed;

// Bytes before the stream name: magic, version, type, flags, total length, name length.
inline constexpr std::size_t fixed_header_bytes = 13;
inline constexpr std::size_t max_stream_name_bytes = 64;
// Bodies start at a multiple of this offset from the message start (zero padding before).
inline constexpr std::size_t body_alignment = 8;

inline constexpr std::size_t default_max_message_bytes = std::size_t{16} << 20;
// JSON bodies expand several-fold when parsed, so they have their own, smaller cap.
inline constexpr std::size_t default_max_json_body_bytes = std::size_t{1} << 20;

struct DecodeOptions {
  // Checked before anything else; also bounds every allocation a decoder makes.
  std::size_t max_message_bytes = default_max_message_bytes;
  std::size_t max_json_body_bytes = default_max_json_body_bytes;
};

struct EncodeOptions {
  std::size_t max_message_bytes = default_max_message_bytes;
  std::size_t max_json_body_bytes = default_max_json_body_bytes;
};

// The validated common header of a message.
struct MessageHeader {
  std::uint16_t version = 0;
  MessageType type = MessageType::frame;
  std::uint8_t flags = 0;
  std::uint32_t total_length = 0;  // bytes, whole message including this header
  std::string_view stream;         // points into the buffer given to peek_header
  std::size_t body_offset = 0;     // bytes from message start; multiple of body_alignment
};

// [A-Za-z0-9_.-], 1..64 bytes.
[[nodiscard]] bool is_valid_stream_name(std::string_view name);

// Status and Control may address the whole daemon with an empty stream name.
[[nodiscard]] bool type_allows_empty_stream(MessageType type);

// Offset of the body for a stream name of `stream_bytes` bytes.
[[nodiscard]] constexpr std::size_t body_offset_for(std::size_t stream_bytes) {
  return (fixed_header_bytes + stream_bytes + body_alignment - 1) / body_alignment * body_alignment;
}

// Validates the size cap, magic, version, type, flags, total length, stream name and padding,
// without looking at the body. `bytes` must be exactly one message.
[[nodiscard]] DecodeResult<MessageHeader> peek_header(std::span<const std::byte> bytes,
                                                      const DecodeOptions& options = {});

}  // namespace markerfill::protocol
