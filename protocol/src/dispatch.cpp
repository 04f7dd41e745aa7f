#include "markerfill/protocol/dispatch.hpp"

#include <utility>

namespace markerfill::protocol {
namespace {

template <class T, class Call>
void deliver(DecodeResult<T> decoded, const MessageHeader& header, MessageHandler& handler,
             Call call) {
  if (!decoded) {
    handler.on_malformed(&header, decoded.error());
    return;
  }
  call(header, decoded.value());
}

}  // namespace

void dispatch(std::span<const std::byte> bytes, MessageHandler& handler, FrameMessage& frame_buffer,
              const DecodeOptions& options) {
  const DecodeResult<MessageHeader> peeked = peek_header(bytes, options);
  if (!peeked) {
    handler.on_malformed(nullptr, peeked.error());
    return;
  }
  const MessageHeader& header = *peeked;
  if (!handler.wants(header)) return;
  switch (header.type) {
    case MessageType::frame:
      if (const DecodeStatus status = decode_frame_into(bytes, frame_buffer, options); !status) {
        handler.on_malformed(&header, status.error());
      } else {
        handler.on_frame(header, frame_buffer);
      }
      return;
    case MessageType::metadata:
      deliver(decode_metadata(bytes, options), header, handler,
              [&](const MessageHeader& h, MetadataMessage& m) { handler.on_metadata(h, m); });
      return;
    case MessageType::end_of_stream:
      deliver(
          decode_end_of_stream(bytes, options), header, handler,
          [&](const MessageHeader& h, EndOfStreamMessage& m) { handler.on_end_of_stream(h, m); });
      return;
    case MessageType::status:
      deliver(decode_status(bytes, options), header, handler,
              [&](const MessageHeader& h, StatusMessage& m) { handler.on_status(h, m); });
      return;
    case MessageType::control:
      deliver(decode_control(bytes, options), header, handler,
              [&](const MessageHeader& h, ControlMessage& m) { handler.on_control(h, m); });
      return;
  }
}

}  // namespace markerfill::protocol
