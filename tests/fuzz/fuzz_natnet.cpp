// libFuzzer target: the NatNet decoders on arbitrary datagrams, decoded as every NatNet version
// the bridge knows (the first input byte picks it), and the mapping of a decoded frame to our
// protocol. Decoders must return a typed error, never crash, hang or throw.
#include <cstddef>
#include <cstdint>
#include <span>

#include "markerfill/bridges/natnet_decoder.hpp"
#include "markerfill/bridges/natnet_mapping.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace markerfill::bridges::natnet;
  if (size == 0) return 0;
  const Version version{static_cast<std::uint8_t>(1 + data[0] % 5),
                        static_cast<std::uint8_t>((data[0] >> 3) % 12), 0, 0};
  const std::span<const std::byte> bytes(reinterpret_cast<const std::byte*>(data + 1), size - 1);
  const Result<Packet> packet = split_packet(bytes);
  const std::span<const std::byte> payload = packet ? packet->payload : bytes;
  (void)decode_server_info(payload);
  const Result<ModelDefinitions> definitions = decode_model_definitions(payload, version);
  FrameOfData frame;
  if (decode_frame_into(payload, version, frame)) {
    const LabelTable table = definitions ? LabelTable(*definitions) : LabelTable();
    markerfill::protocol::FrameMessage out;
    (void)to_protocol_frame(frame, table, SourceFilledPolicy::observed, out);
    CaptureClock clock(3312787);
    (void)clock.capture_time_ns(frame, 0);
  }
  return 0;
}
