#pragma once

#include <cstddef>
#include <span>

#include "markerfill/protocol/control.hpp"
#include "markerfill/protocol/end_of_stream.hpp"
#include "markerfill/protocol/errors.hpp"
#include "markerfill/protocol/frame.hpp"
#include "markerfill/protocol/header.hpp"
#include "markerfill/protocol/metadata.hpp"
#include "markerfill/protocol/status.hpp"

namespace markerfill::protocol {

// What a receiver does with each type of message: the one switch over MessageType, shared by
// the daemon's input loop and every subscriber (record, tail, the benchmarks). Unimplemented
// handlers ignore their type. The header's stream view points into the dispatched bytes.
class MessageHandler {
 public:
  virtual ~MessageHandler() = default;

  // Called after the header validated and before the body is decoded; false skips the
  // message (no other handler is called), e.g. an unknown stream or an unwanted topic.
  virtual bool wants(const MessageHeader& /*header*/) { return true; }
  // The frame is decode_frame_into's reused buffer: move from it or copy what you keep.
  virtual void on_frame(const MessageHeader& /*header*/, FrameMessage& /*frame*/) {}
  virtual void on_metadata(const MessageHeader& /*header*/, MetadataMessage& /*metadata*/) {}
  virtual void on_end_of_stream(const MessageHeader& /*header*/, EndOfStreamMessage& /*eos*/) {}
  virtual void on_status(const MessageHeader& /*header*/, StatusMessage& /*status*/) {}
  virtual void on_control(const MessageHeader& /*header*/, ControlMessage& /*control*/) {}
  // An undecodable message; `header` is null when the header itself was invalid.
  virtual void on_malformed(const MessageHeader* /*header*/, DecodeError /*error*/) {}
};

// Validates the header, asks handler.wants, decodes the body (frames into `frame_buffer`,
// reusing its capacity) and calls the handler for its type, or on_malformed. Never throws on
// any input bytes (handlers may).
void dispatch(std::span<const std::byte> bytes, MessageHandler& handler, FrameMessage& frame_buffer,
              const DecodeOptions& options = {});

}  // namespace markerfill::protocol
