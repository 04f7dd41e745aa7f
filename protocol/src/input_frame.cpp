#include "markerfill/protocol/input_frame.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace markerfill::protocol {

const char* to_string(InputFrameError error) {
  switch (error) {
    case InputFrameError::daemon_fields_set:
      return "daemon_fields_set";
    case InputFrameError::output_flags_set:
      return "output_flags_set";
    case InputFrameError::bad_input_state:
      return "bad_input_state";
    case InputFrameError::mixed_states:
      return "mixed_states";
    case InputFrameError::size_mismatch:
      return "size_mismatch";
  }
  return "unknown_error";
}

std::optional<InputFrameError> prepare_input_frame(FrameMessage& frame) {
  if (frame.positions_mm.size() != 3 * frame.states.size()) return InputFrameError::size_mismatch;
  if (frame.session_id != 0 || frame.receive_time_ns != 0 || frame.publish_time_ns != 0) {
    return InputFrameError::daemon_fields_set;
  }
  if (frame.smoothed || frame.has_sd()) return InputFrameError::output_flags_set;
  const auto is_unset = [](MarkerState s) { return s == MarkerState::unset; };
  const bool all_unset = std::all_of(frame.states.begin(), frame.states.end(), is_unset);
  if (!all_unset) {
    for (MarkerState s : frame.states) {
      if (s == MarkerState::unset) return InputFrameError::mixed_states;
      if (s != MarkerState::observed && s != MarkerState::missing &&
          s != MarkerState::source_filled) {
        return InputFrameError::bad_input_state;
      }
    }
  }

  constexpr double nan = std::numeric_limits<double>::quiet_NaN();
  for (std::size_t m = 0; m < frame.states.size(); ++m) {
    double* xyz = frame.positions_mm.data() + 3 * m;
    const bool finite = std::isfinite(xyz[0]) && std::isfinite(xyz[1]) && std::isfinite(xyz[2]);
    const bool observed = finite && frame.states[m] != MarkerState::missing;
    // A source-filled sample is used as a measurement; the daemon restores its state on output.
    frame.states[m] =
        observed ? (frame.states[m] == MarkerState::source_filled ? MarkerState::source_filled
                                                                  : MarkerState::observed)
                 : MarkerState::missing;
    if (!observed) xyz[0] = xyz[1] = xyz[2] = nan;
  }
  return std::nullopt;
}

}  // namespace markerfill::protocol
