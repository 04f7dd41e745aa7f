#pragma once

// Message generators and byte helpers shared by the protocol tests and the fixture writer.

#include <cstddef>
#include <cstdint>
#include <ostream>
#include <random>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "markerfill/protocol/codec.hpp"
#include "markerfill/protocol/version.hpp"

namespace markerfill::protocol {

// Readable GoogleTest failure messages (found by argument-dependent lookup).
inline void PrintTo(DecodeError error, std::ostream* os) {
  *os << to_string(error);
}
inline void PrintTo(EncodeError error, std::ostream* os) {
  *os << to_string(error);
}
template <typename E>
void PrintTo(const Expected<void, E>& status, std::ostream* os) {
  *os << (status.ok() ? "ok" : to_string(status.error()));
}

}  // namespace markerfill::protocol

namespace markerfill::protocol::test {

using Rng = std::mt19937_64;

// The Frame documented byte by byte in protocol/README.md.
FrameMessage example_frame();

std::string random_stream_name(Rng& rng);
// Mix of ordinary millimetre values, NaN (with and without payload), ±inf, ±0 and subnormals.
double random_position_mm(Rng& rng);
FrameMessage random_frame(Rng& rng, std::size_t marker_count, bool with_sd);
MetadataMessage random_metadata(Rng& rng, std::size_t marker_count);
EndOfStreamMessage random_end_of_stream(Rng& rng);
StatusMessage random_status(Rng& rng, bool daemon_wide);
ControlMessage random_control(Rng& rng, bool daemon_wide);

// One valid encoding of each message type, with sizes spread over the interesting range.
std::vector<std::vector<std::byte>> sample_encodings(Rng& rng);

std::vector<std::byte> encode_or_die(const Message& message);

// Hex text to bytes: whitespace ignored, '#' starts a comment to the end of the line.
// Returns false on any other non-hex character or an odd digit count.
bool parse_hex(std::string_view text, std::vector<std::byte>& out);
std::string to_hex(std::span<const std::byte> bytes);

// A message built field by field, independently of the library's encoder.
std::vector<std::byte> raw_message(std::uint8_t type, std::uint8_t flags, std::string_view stream,
                                   std::span<const std::byte> body);
std::vector<std::byte> raw_json_message(MessageType type, std::string_view stream,
                                        std::string_view json_text);

// Overwrites a little-endian u32 at `offset`.
void patch_u32(std::vector<std::byte>& bytes, std::size_t offset, std::uint32_t value);

}  // namespace markerfill::protocol::test
