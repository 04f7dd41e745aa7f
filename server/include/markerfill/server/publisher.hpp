#pragma once

#include <cstddef>
#include <span>
#include <string_view>

namespace markerfill::server {

// Where published messages go: the daemon's XPUB socket, or a test double.
class Publisher {
 public:
  virtual ~Publisher() = default;
  // Sends one [topic, payload] message. Never blocks; false = dropped (high-water mark).
  virtual bool publish(std::string_view topic, std::span<const std::byte> payload) = 0;
};

}  // namespace markerfill::server
