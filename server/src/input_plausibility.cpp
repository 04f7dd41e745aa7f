#include "markerfill/server/input_plausibility.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace markerfill::server {
namespace {

double distance_mm(const double a[3], const double b[3]) {
  return std::hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);
}

}  // namespace

InputPlausibility::InputPlausibility(double max_speed_m_s, double rate_hz, std::size_t markers)
    : max_speed_mm_s_(max_speed_m_s > 0.0 ? 1000.0 * max_speed_m_s : 0.0),
      rate_hz_(rate_hz),
      tracks_(markers) {}

double InputPlausibility::max_step_mm(std::int64_t frames, double speed_mm_s) const {
  if (!(max_speed_mm_s_ > 0.0 && rate_hz_ > 0.0)) return std::numeric_limits<double>::infinity();
  const double t_s = static_cast<double>(frames) / rate_hz_;
  const double accelerated = speed_mm_s * t_s + 0.5 * 1000.0 * max_accel_m_s2 * t_s * t_s;
  return std::min(max_speed_mm_s_ * t_s, accelerated) + slack_mm;
}

void InputPlausibility::judge(engine::Vector& input_mm, bool discontinuity,
                              std::vector<std::uint32_t>& rejected_markers,
                              CounterMap& rejected_samples) {
  const std::size_t markers = static_cast<std::size_t>(input_mm.size() / 3);
  if (markers != tracks_.size()) tracks_.assign(markers, Track{});
  if (discontinuity) {
    for (Track& track : tracks_) track = Track{};
  }
  const std::int64_t frame = frame_++;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (std::size_t k = 0; k < markers; ++k) {
    const auto row = static_cast<Eigen::Index>(3 * k);
    const double p[3] = {input_mm(row), input_mm(row + 1), input_mm(row + 2)};
    if (!(std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]))) continue;
    auto reject = [&](const char* reason) {
      input_mm.segment(row, 3).setConstant(nan);
      rejected_markers.push_back(static_cast<std::uint32_t>(k));
      rejected_samples.add(reason);
    };
    if (p[0] == 0.0 && p[1] == 0.0 && p[2] == 0.0) {
      reject("zero_position");
      continue;
    }
    Track& track = tracks_[k];
    const std::int64_t since = frame - track.reference_frame;
    const double moved_mm = track.reference_frame < 0 ? 0.0 : distance_mm(p, track.reference);
    // Unknown speed (one accepted position): only the speed bound applies.
    const double speed_before = track.speed_mm_s < 0.0 ? max_speed_mm_s_ : track.speed_mm_s;
    bool plausible = track.reference_frame < 0 || moved_mm <= max_step_mm(since, speed_before);
    double speed_mm_s =
        track.reference_frame < 0
            ? -1.0
            : moved_mm * rate_hz_ / static_cast<double>(std::max<std::int64_t>(since, 1));
    if (!plausible && track.candidate_frame == frame - 1) {
      const double from_candidate_mm = distance_mm(p, track.candidate);
      if (from_candidate_mm <= max_step_mm(1, 0.0)) {
        plausible = true;  // two consecutive frames agree: the marker really is here now
        speed_mm_s = from_candidate_mm * rate_hz_;
      }
    }
    if (plausible) {
      for (int c = 0; c < 3; ++c) track.reference[c] = p[c];
      track.reference_frame = frame;
      track.speed_mm_s = std::isfinite(speed_mm_s) ? speed_mm_s : -1.0;
      track.candidate_frame = -1;
    } else {
      for (int c = 0; c < 3; ++c) track.candidate[c] = p[c];
      track.candidate_frame = frame;
      reject("implausible_jump");
    }
  }
}

}  // namespace markerfill::server
