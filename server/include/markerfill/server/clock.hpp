#pragma once

#include <chrono>
#include <cstdint>

namespace markerfill::server {

// The daemon clock of the wire's *_time_ns fields: ns since the Unix epoch.
[[nodiscard]] inline std::int64_t wall_time_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace markerfill::server
