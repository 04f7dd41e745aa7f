#pragma once

#include <cstdint>
#include <string>

#include "markerfill/formats/trial.hpp"
#include "markerfill/protocol/frame.hpp"

namespace markerfill::clients {

// Binary WebSocket messages from `markerfill view` to its page (clients/web/viewer.js decodes
// them; the layout is documented in clients/web/README.md). Little-endian, f32 positions in mm
// (display only: 1.2e-4 mm spacing at 2 m is far below a pixel).
//
// Marker state codes are the wire MarkerState values plus `view_state_coasted`, which only the
// file view produces (the daemon reports coasted samples as filled).
inline constexpr std::uint8_t view_state_coasted = 7;

inline constexpr std::uint8_t view_kind_frame = 1;
inline constexpr std::uint8_t view_kind_trial = 2;

enum ViewFlags : std::uint8_t {
  view_flag_has_sd = 1 << 0,
  view_flag_smoothed = 1 << 1,
  view_flag_has_predictors = 1 << 2,
  view_flag_warming_up = 1 << 3,  // no marker estimated: the daemon's model does not exist yet
  view_flag_coasted = 1 << 4,     // no marker observed: every position is a model prediction
  view_flag_has_states = 1 << 5,  // trial message: per-sample states present
};

inline constexpr std::size_t view_frame_header_bytes = 48;
inline constexpr std::size_t view_trial_header_bytes = 32;

// What the subscriber adds to a decoded frame.
struct ViewFrameExtras {
  std::uint32_t frames_skipped = 0;  // frames of this stream not sent since the previous one
  double latency_ms = 0.0;           // capture -> received by the viewer; NaN when unknown
  bool warming_up = false;           // the frame's Metadata says the model is not ready yet
  std::uint16_t run = 0;             // ViewRunTracker's run of the frame, modulo 2^16
};

// Per-frame flags derived from the states (warming up, coasted).
[[nodiscard]] std::uint8_t frame_condition_flags(const protocol::FrameMessage& frame);

// Replaces `out` with the kind-1 message of one daemon frame. `predictors` is empty or one
// PredictorBits byte per marker.
void encode_view_frame(const protocol::FrameMessage& frame, const ViewFrameExtras& extras,
                       const std::vector<std::uint8_t>& predictors, std::string& out);

// The kind-2 message of a whole trial, positions converted to mm with `mm_per_unit`.
[[nodiscard]] std::string encode_view_trial(const formats::Trial& trial, double mm_per_unit);

}  // namespace markerfill::clients
