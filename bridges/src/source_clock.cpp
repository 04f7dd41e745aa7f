#include "markerfill/bridges/source_clock.hpp"

namespace markerfill::bridges {

std::int64_t SourceClock::capture_time_ns(std::int64_t exposure_ns, std::int64_t transmit_ns,
                                          std::int64_t receive_unix_ns) {
  constexpr std::int64_t max_step_ns = 10'000'000'000LL;
  if (anchored_ && transmit_ns == last_transmit_ns_) return receive_unix_ns;
  const bool clock_jumped = anchored_ && (transmit_ns < last_transmit_ns_ ||
                                          transmit_ns - last_transmit_ns_ > max_step_ns);
  if (!anchored_ || clock_jumped || transmit_ns + offset_ns_ > receive_unix_ns) {
    offset_ns_ = receive_unix_ns - transmit_ns;
    anchored_ = true;
    ++anchors_;
  }
  last_transmit_ns_ = transmit_ns;
  return exposure_ns + offset_ns_;
}

}  // namespace markerfill::bridges
