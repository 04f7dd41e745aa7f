#pragma once

#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <span>
#include <string>
#include <vector>

#include "markerfill/protocol/errors.hpp"
#include "markerfill/protocol/header.hpp"

namespace markerfill::protocol {

// Daemon health and counters, published on <stream>/status or, with an empty stream,
// on $daemon/status. The daemon defines the contents of `details`.
struct StatusMessage {
  std::string stream;  // "" = the daemon as a whole
  std::uint64_t session_id = 0;
  std::int64_t time_ns = 0;                           // daemon clock, ns since the Unix epoch
  std::string message;                                // human-readable summary; may be empty
  nlohmann::json details = nlohmann::json::object();  // always an object

  friend bool operator==(const StatusMessage&, const StatusMessage&) = default;
};

EncodeStatus encode(const StatusMessage& message, std::vector<std::byte>& out,
                    const EncodeOptions& options = {});

[[nodiscard]] DecodeResult<StatusMessage> decode_status(std::span<const std::byte> bytes,
                                                        const DecodeOptions& options = {});

}  // namespace markerfill::protocol
