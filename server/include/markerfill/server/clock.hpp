#pragma once

#include <chrono>
#include <cstdint>

namespace markerfill::server {

// The daemon clock of the wire's *_time_ns fields: ns since the Unix epoch. Never used for
// durations (it can step); see steady_time_ns.
[[nodiscard]] inline std::int64_t wall_time_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// Monotonic ns from an arbitrary origin: every duration the daemon measures (live-path
// latency, idle timeouts) is a difference of two of these.
[[nodiscard]] inline std::int64_t steady_time_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

// Both clocks read at one instant (the receipt of an input message).
struct Timestamp {
  std::int64_t wall_ns = 0;
  std::int64_t steady_ns = 0;

  [[nodiscard]] static Timestamp now() { return {wall_time_ns(), steady_time_ns()}; }
};

}  // namespace markerfill::server
