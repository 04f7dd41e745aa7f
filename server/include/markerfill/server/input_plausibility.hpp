#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "markerfill/engine/types.hpp"
#include "markerfill/server/counter_map.hpp"

namespace markerfill::server {

// Input plausibility policy for one stream, applied to producer frames in engine millimetres
// (NaN = missing) before they reach the filler:
//  - (0, 0, 0) exactly is missing, as every file reader treats it ("zero_position");
//  - a marker that moved farther than max_speed_mm_s · (frames since it was last accepted) /
//    rate_hz + slack_mm from its last accepted position is an outlier ("implausible_jump"),
//    unless it is consistent (within one frame's allowance) with the marker's rejected
//    position of the frame before: a real relocation costs one frame, a one-frame spike is
//    rejected without moving the reference.
// Rejected samples become NaN (the filler fills them) and go out as input_rejected.
class InputPlausibility {
 public:
  static constexpr double default_max_speed_m_s = 50.0;  // faster than any body segment
  static constexpr double slack_mm = 20.0;               // marker noise and reconstruction flips

  InputPlausibility() = default;
  // max_speed_m_s ≤ 0 turns the jump test off (zero positions are still missing).
  InputPlausibility(double max_speed_m_s, double rate_hz, std::size_t markers);

  // Judges one accepted frame: `input_mm` (3 per marker) has its rejected samples set to NaN,
  // their marker indices appended to `rejected_markers` and their reasons counted.
  // `discontinuity`: the producer restarted, so earlier positions say nothing.
  void judge(engine::Vector& input_mm, bool discontinuity,
             std::vector<std::uint32_t>& rejected_markers, CounterMap& rejected_samples);

  [[nodiscard]] double max_step_mm(std::int64_t frames) const;

 private:
  struct Track {
    double reference[3] = {0.0, 0.0, 0.0};
    std::int64_t reference_frame = -1;  // -1: none
    double candidate[3] = {0.0, 0.0, 0.0};
    std::int64_t candidate_frame = -1;  // the last rejected position and its frame
  };

  double max_speed_mm_s_ = 0.0;
  double rate_hz_ = 0.0;
  std::int64_t frame_ = 0;
  std::vector<Track> tracks_;
};

}  // namespace markerfill::server
