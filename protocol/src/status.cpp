#include "markerfill/protocol/status.hpp"

#include <limits>

#include "json_body.hpp"

namespace markerfill::protocol {

EncodeStatus encode(const StatusMessage& message, std::vector<std::byte>& out,
                    const EncodeOptions& options) {
  if (!message.details.is_object()) return EncodeError::bad_field;
  const nlohmann::json body = {
      {"session_id", message.session_id},
      {"time_ns", message.time_ns},
      {"message", message.message},
      {"details", message.details},
  };
  return detail::encode_json_message(MessageType::status, message.stream, body, out, options);
}

DecodeResult<StatusMessage> decode_status(std::span<const std::byte> bytes,
                                          const DecodeOptions& options) {
  DecodeResult<detail::JsonMessage> decoded =
      detail::decode_json_message(bytes, MessageType::status, options);
  if (!decoded) return decoded.error();
  const nlohmann::json& body = decoded->body;
  StatusMessage message;
  message.stream.assign(decoded->header.stream);
  if (!detail::read_uint(body, "session_id", false, std::numeric_limits<std::uint64_t>::max(),
                         message.session_id) ||
      !detail::read_int64(body, "time_ns", true, message.time_ns) ||
      !detail::read_string(body, "message", false, message.message) ||
      !detail::read_object(body, "details", false, message.details)) {
    return DecodeError::bad_field;
  }
  return message;
}

}  // namespace markerfill::protocol
