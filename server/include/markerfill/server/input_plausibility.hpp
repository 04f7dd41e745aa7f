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
//  - a marker farther from its last accepted position than it could have moved in the time
//    since is an outlier ("implausible_jump"). That time t is frames since / rate_hz; the
//    allowance is min(v_max · t, v · t + a_max · t² / 2) + slack_mm, v being the marker's
//    speed between its last two accepted positions (v_max until there are two): a speed bound
//    over the time since, which a marker reaches only by accelerating (a 1 m one-frame jump of
//    a slow marker at 50 Hz needs 5 000 m/s², a 0.5 m step at 100 Hz 10 000 m/s²). Unless it
//    is consistent with the marker's rejected position of the frame before (within one
//    frame's allowance from rest): a real relocation costs one frame, a one-frame spike is
//    rejected without moving the reference.
// Rejected samples become NaN (the filler fills them) and go out as input_rejected.
class InputPlausibility {
 public:
  static constexpr double default_max_speed_m_s = 50.0;  // faster than any body segment
  static constexpr double slack_mm = 20.0;               // marker noise and reconstruction flips
  // Above the peak acceleration of markers on fast segments (hands, feet, rackets), below the
  // 5 000 m/s² a 1 m one-frame jump at 50 Hz would need.
  static constexpr double max_accel_m_s2 = 2000.0;

  InputPlausibility() = default;
  // max_speed_m_s ≤ 0 turns the jump test off (zero positions are still missing).
  InputPlausibility(double max_speed_m_s, double rate_hz, std::size_t markers);

  // Judges one accepted frame: `input_mm` (3 per marker) has its rejected samples set to NaN,
  // their marker indices appended to `rejected_markers` and their reasons counted.
  // `discontinuity`: the producer restarted, so earlier positions say nothing.
  void judge(engine::Vector& input_mm, bool discontinuity,
             std::vector<std::uint32_t>& rejected_markers, CounterMap& rejected_samples);

  // How far a marker moving at `speed_mm_s` may be from where it was `frames` frames before.
  [[nodiscard]] double max_step_mm(std::int64_t frames, double speed_mm_s) const;

 private:
  struct Track {
    double reference[3] = {0.0, 0.0, 0.0};
    std::int64_t reference_frame = -1;  // -1: none
    double speed_mm_s = -1.0;           // between the last two accepted positions; < 0: unknown
    double candidate[3] = {0.0, 0.0, 0.0};
    std::int64_t candidate_frame = -1;  // the last rejected position and its frame
  };

  double max_speed_mm_s_ = 0.0;
  double rate_hz_ = 0.0;
  std::int64_t frame_ = 0;
  std::vector<Track> tracks_;
};

}  // namespace markerfill::server
