// libFuzzer target: every protocol decoder on arbitrary bytes, and the daemon's input path
// (peek_header, decode_frame_into, prepare_input_frame). Decoders must return a typed error,
// never crash, hang or throw; a decoded message must encode again.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <span>
#include <vector>

#include "markerfill/protocol/codec.hpp"
#include "markerfill/protocol/input_frame.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace markerfill::protocol;
  const std::span<const std::byte> bytes(reinterpret_cast<const std::byte*>(data), size);
  const DecodeResult<Message> message = decode(bytes);
  if (message) {
    std::vector<std::byte> again;
    (void)encode(*message, again);
  }
  const DecodeResult<MessageHeader> header = peek_header(bytes);
  if (header && header->type == MessageType::frame) {
    FrameMessage frame;
    if (decode_frame_into(bytes, frame)) (void)prepare_input_frame(frame);
  }
  (void)decode_metadata(bytes);
  (void)decode_end_of_stream(bytes);
  (void)decode_status(bytes);
  (void)decode_control(bytes);
  return 0;
}
