#pragma once

#include <cstdint>

namespace markerfill::bridges {

// A capture system's own clock as our capture time (Unix ns). The first frame ties the source's
// transmit time to our receive time; later capture times follow the source clock, so network
// jitter does not reach them. Re-anchored when the source clock goes back or jumps ahead by more
// than 10 s (a restarted server, a new measurement), and whenever the fixed offset would put a
// transmission after its receipt (the offset follows the fastest delivery seen). A source whose
// clock does not advance between frames carries no time: those frames get their receive time.
class SourceClock {
 public:
  // `exposure_ns` ≤ `transmit_ns`, both on the source's clock.
  std::int64_t capture_time_ns(std::int64_t exposure_ns, std::int64_t transmit_ns,
                               std::int64_t receive_unix_ns);
  // How often the offset was set (1 after the first frame).
  [[nodiscard]] std::uint64_t anchors() const { return anchors_; }

 private:
  bool anchored_ = false;
  std::int64_t offset_ns_ = 0;
  std::int64_t last_transmit_ns_ = 0;
  std::uint64_t anchors_ = 0;
};

}  // namespace markerfill::bridges
