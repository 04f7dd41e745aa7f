#include "markerfill/protocol/end_of_stream.hpp"

#include "byte_io.hpp"

namespace markerfill::protocol {

EncodeStatus encode(const EndOfStreamMessage& message, std::vector<std::byte>& out,
                    const EncodeOptions& options) {
  if (!is_valid_stream_name(message.stream)) return EncodeError::bad_name;
  const std::size_t body = body_offset_for(message.stream.size());
  const std::size_t total = body + end_of_stream_body_bytes;
  if (total > options.max_message_bytes) return EncodeError::too_large;
  out.resize(total);
  std::byte* p = out.data();
  detail::write_header(p, static_cast<std::uint8_t>(MessageType::end_of_stream), 0,
                       static_cast<std::uint32_t>(total), message.stream);
  detail::store_u64(p + body, message.session_id);
  detail::store_u64(p + body + 8, message.frame_count);
  detail::store_i64(p + body + 16, message.last_source_frame);
  return {};
}

DecodeResult<EndOfStreamMessage> decode_end_of_stream(std::span<const std::byte> bytes,
                                                      const DecodeOptions& options) {
  const DecodeResult<MessageHeader> peeked = peek_header(bytes, options);
  if (!peeked) return peeked.error();
  const MessageHeader& header = *peeked;
  if (header.type != MessageType::end_of_stream) return DecodeError::unexpected_type;
  const std::size_t expected = header.body_offset + end_of_stream_body_bytes;
  if (header.total_length < expected) return DecodeError::too_short;
  if (header.total_length > expected) return DecodeError::bad_length;
  const std::byte* b = bytes.data() + header.body_offset;
  EndOfStreamMessage message;
  message.stream.assign(header.stream);
  message.session_id = detail::load_u64(b);
  message.frame_count = detail::load_u64(b + 8);
  message.last_source_frame = detail::load_i64(b + 16);
  return message;
}

}  // namespace markerfill::protocol
