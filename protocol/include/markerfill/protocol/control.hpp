#pragma once

#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "markerfill/protocol/errors.hpp"
#include "markerfill/protocol/header.hpp"

namespace markerfill::protocol {

// Spelled on the wire by to_string.
enum class ControlRequest : std::uint8_t {
  metadata,  // publish the stream's MetadataMessage now (all streams' when stream is "")
  status,    // publish a StatusMessage now
};

const char* to_string(ControlRequest request);
[[nodiscard]] std::optional<ControlRequest> parse_control_request(std::string_view text);

// A request to the daemon, pushed to its input endpoint like producer messages. Replies are
// published on the ordinary topics, so any subscriber sees them.
struct ControlMessage {
  std::string stream;  // "" = the daemon / every stream
  ControlRequest request = ControlRequest::metadata;
  nlohmann::json args = nlohmann::json::object();  // request-specific; always an object

  friend bool operator==(const ControlMessage&, const ControlMessage&) = default;
};

EncodeStatus encode(const ControlMessage& message, std::vector<std::byte>& out,
                    const EncodeOptions& options = {});

[[nodiscard]] DecodeResult<ControlMessage> decode_control(std::span<const std::byte> bytes,
                                                          const DecodeOptions& options = {});

}  // namespace markerfill::protocol
