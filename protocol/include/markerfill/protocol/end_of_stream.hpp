#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "markerfill/protocol/errors.hpp"
#include "markerfill/protocol/header.hpp"

namespace markerfill::protocol {

inline constexpr std::size_t end_of_stream_body_bytes = 24;

// A producer's announcement that a stream has ended; the daemon republishes it on
// <stream>/eos once every frame before it has been published (live and smoothed).
struct EndOfStreamMessage {
  std::string stream;
  std::uint64_t session_id = 0;  // 0 from producers
  std::uint64_t frame_count =
      0;  // frames the sender sent on this stream (lets receivers count loss)
  std::int64_t last_source_frame = 0;  // source_frame of the last frame; 0 when frame_count is 0

  friend bool operator==(const EndOfStreamMessage&, const EndOfStreamMessage&) = default;
};

EncodeStatus encode(const EndOfStreamMessage& message, std::vector<std::byte>& out,
                    const EncodeOptions& options = {});

[[nodiscard]] DecodeResult<EndOfStreamMessage> decode_end_of_stream(
    std::span<const std::byte> bytes, const DecodeOptions& options = {});

}  // namespace markerfill::protocol
