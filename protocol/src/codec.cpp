#include "markerfill/protocol/codec.hpp"

#include <utility>

namespace markerfill::protocol {

namespace {

template <typename T>
DecodeResult<Message> widen(DecodeResult<T>&& result) {
  if (!result) return result.error();
  return Message(std::move(result).value());
}

}  // namespace

MessageType message_type(const Message& message) {
  struct Visitor {
    MessageType operator()(const FrameMessage&) const { return MessageType::frame; }
    MessageType operator()(const MetadataMessage&) const { return MessageType::metadata; }
    MessageType operator()(const EndOfStreamMessage&) const { return MessageType::end_of_stream; }
    MessageType operator()(const StatusMessage&) const { return MessageType::status; }
    MessageType operator()(const ControlMessage&) const { return MessageType::control; }
  };
  return std::visit(Visitor{}, message);
}

DecodeResult<Message> decode(std::span<const std::byte> bytes, const DecodeOptions& options) {
  const DecodeResult<MessageHeader> header = peek_header(bytes, options);
  if (!header) return header.error();
  switch (header->type) {
    case MessageType::frame: {
      FrameMessage frame;
      const DecodeStatus status = decode_frame_into(bytes, frame, options);
      if (!status) return status.error();
      return Message(std::move(frame));
    }
    case MessageType::metadata:
      return widen(decode_metadata(bytes, options));
    case MessageType::end_of_stream:
      return widen(decode_end_of_stream(bytes, options));
    case MessageType::status:
      return widen(decode_status(bytes, options));
    case MessageType::control:
      return widen(decode_control(bytes, options));
  }
  return DecodeError::unknown_type;
}

EncodeStatus encode(const Message& message, std::vector<std::byte>& out,
                    const EncodeOptions& options) {
  return std::visit([&](const auto& m) { return encode(m, out, options); }, message);
}

}  // namespace markerfill::protocol
