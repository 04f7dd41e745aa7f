#pragma once

#include <cstdint>

namespace markerfill::protocol {

// Wire protocol version carried in every binary message. Bump on any incompatible change.
inline constexpr std::uint16_t protocol_version = 2;  // 2: per-marker predictor bytes in Frame

}  // namespace markerfill::protocol
