// libFuzzer target: the Qualisys RT decoders on arbitrary bytes as a TCP stream delivers them:
// packets split off the front, command and parameter text parsed, data and event packets
// decoded. Decoders must return a typed error, never crash, hang or throw.
#include <cstddef>
#include <cstdint>
#include <span>

#include "markerfill/bridges/qtm_protocol.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace markerfill::bridges::qtm;
  std::span<const std::byte> rest(reinterpret_cast<const std::byte*>(data), size);
  while (true) {
    const Result<std::optional<Packet>> next = next_packet(rest, 1U << 20);
    if (!next || !next->has_value()) break;
    const Packet& packet = **next;
    if (const Result<std::string> text = packet_text(packet)) {
      (void)parse_command(*text);
      (void)parse_parameters_xml(*text);
    }
    (void)decode_data(packet);
    (void)decode_event(packet);
    rest = rest.subspan(packet.size_bytes);
  }
  // The command and parameter parsers on the raw bytes as text as well.
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  (void)parse_command(text);
  (void)parse_parameters_xml(text);
  return 0;
}
