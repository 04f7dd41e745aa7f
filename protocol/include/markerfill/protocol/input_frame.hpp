#pragma once

#include <cstdint>
#include <optional>

#include "markerfill/protocol/frame.hpp"

namespace markerfill::protocol {

// Why a decoded Frame is not acceptable as producer input.
enum class InputFrameError : std::uint8_t {
  daemon_fields_set,  // session_id, receive_time_ns or publish_time_ns nonzero
  output_flags_set,   // smoothed flag or an sd block present
  bad_input_state,    // a state other than unset / observed / missing
  mixed_states,       // some states unset and some not: all-unset or none
  size_mismatch,      // positions_mm is not 3 per state (only for frames built by hand)
};

const char* to_string(InputFrameError error);

// Checks that `frame` is a producer Frame and normalises its states so that afterwards
// every state is observed, source_filled (kept: a measurement the source estimated itself) or
// missing, with observed / source_filled <=> all three coordinates finite:
//  - all-unset states are derived from the positions;
//  - an observed or source_filled marker with a non-finite coordinate becomes missing;
//  - every missing marker's coordinates are set to NaN.
// On error `frame` is unchanged.
[[nodiscard]] std::optional<InputFrameError> prepare_input_frame(FrameMessage& frame);

}  // namespace markerfill::protocol
