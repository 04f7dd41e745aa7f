#include "view_wire.hpp"

#include <bit>
#include <cmath>
#include <cstring>
#include <limits>

namespace markerfill::clients {

static_assert(std::endian::native == std::endian::little,
              "the viewer messages are written with memcpy in little-endian order");

namespace {

template <class T>
void put(std::string& out, T value) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  out.append(bytes, sizeof(T));
}

void pad_to_4(std::string& out) {
  while (out.size() % 4 != 0) out.push_back('\0');
}

double milliseconds_between(std::int64_t from_ns, std::int64_t to_ns) {
  if (from_ns == 0 || to_ns == 0) return std::numeric_limits<double>::quiet_NaN();
  return static_cast<double>(to_ns - from_ns) / 1e6;
}

std::uint8_t view_state(engine::SampleState state) {
  using protocol::MarkerState;
  switch (state) {
    case engine::SampleState::observed:
      return static_cast<std::uint8_t>(MarkerState::observed);
    case engine::SampleState::filled:
      return static_cast<std::uint8_t>(MarkerState::filled_smoothed);
    case engine::SampleState::coasted:
      return view_state_coasted;
    case engine::SampleState::unfillable:
      return static_cast<std::uint8_t>(MarkerState::unfillable);
    case engine::SampleState::missing:
      return static_cast<std::uint8_t>(MarkerState::missing);
  }
  return static_cast<std::uint8_t>(MarkerState::missing);
}

}  // namespace

std::uint8_t frame_condition_flags(const protocol::FrameMessage& frame) {
  using protocol::MarkerState;
  bool any_observed = false;
  bool any_estimated = false;
  bool any_missing = false;
  for (MarkerState s : frame.states) {
    any_observed = any_observed || s == MarkerState::observed;
    any_estimated = any_estimated || s == MarkerState::filled_live ||
                    s == MarkerState::filled_smoothed || s == MarkerState::input_rejected;
    any_missing = any_missing || s == MarkerState::missing;
  }
  std::uint8_t flags = 0;
  // The daemon publishes `missing` only while it has no model (warm-up pass-through).
  if (any_missing && !any_estimated) flags |= view_flag_warming_up;
  if (any_estimated && !any_observed) flags |= view_flag_coasted;
  return flags;
}

void encode_view_frame(const protocol::FrameMessage& frame, const ViewFrameExtras& extras,
                       const std::vector<std::uint8_t>& predictors, std::string& out) {
  const std::size_t n = frame.marker_count();
  const bool has_predictors = predictors.size() == n && n > 0;
  std::uint8_t flags = frame_condition_flags(frame);
  if (extras.warming_up) flags |= view_flag_warming_up;
  if (frame.has_sd()) flags |= view_flag_has_sd;
  if (frame.smoothed) flags |= view_flag_smoothed;
  if (has_predictors) flags |= view_flag_has_predictors;

  out.clear();
  out.reserve(view_frame_header_bytes + 18 * n + 4);
  put<std::uint8_t>(out, view_kind_frame);
  put<std::uint8_t>(out, flags);
  put<std::uint16_t>(out, extras.run);
  put<std::uint32_t>(out, static_cast<std::uint32_t>(n));
  put<std::uint32_t>(out, frame.metadata_version);
  put<std::uint32_t>(out, extras.frames_skipped);
  put<double>(out, static_cast<double>(frame.sequence));
  put<double>(out, static_cast<double>(frame.source_frame));
  put<double>(out, extras.latency_ms);
  put<double>(out, milliseconds_between(frame.receive_time_ns, frame.publish_time_ns));
  for (double v : frame.positions_mm) put<float>(out, static_cast<float>(v));
  for (protocol::MarkerState s : frame.states) {
    // The page's state 7 is "coasted"; a source's own fill is drawn as an estimate.
    if (s == protocol::MarkerState::source_filled) s = protocol::MarkerState::filled_smoothed;
    put<std::uint8_t>(out, static_cast<std::uint8_t>(s));
  }
  pad_to_4(out);
  for (float sd : frame.sd_mm) put<float>(out, sd);
  if (has_predictors) out.append(reinterpret_cast<const char*>(predictors.data()), n);
}

std::string encode_view_trial(const formats::Trial& trial, double mm_per_unit) {
  const std::ptrdiff_t frames = trial.frame_count();
  const std::ptrdiff_t markers = trial.marker_count();
  const std::size_t samples = static_cast<std::size_t>(frames * markers);
  const bool has_states = trial.states.size() == samples && samples > 0;
  const bool has_sd = trial.sd.rows() == frames && trial.sd.cols() == markers && samples > 0;
  std::uint8_t flags = 0;
  if (has_states) flags |= view_flag_has_states;
  if (has_sd) flags |= view_flag_has_sd;

  std::string out;
  out.reserve(view_trial_header_bytes + samples * 17 + 4);
  put<std::uint8_t>(out, view_kind_trial);
  put<std::uint8_t>(out, flags);
  put<std::uint16_t>(out, 0);
  put<std::uint32_t>(out, static_cast<std::uint32_t>(markers));
  put<std::uint32_t>(out, static_cast<std::uint32_t>(frames));
  put<float>(out, static_cast<float>(trial.rate_hz));
  put<double>(out, static_cast<double>(trial.first_frame));
  put<double>(out, 0.0);
  for (std::ptrdiff_t f = 0; f < frames; ++f) {
    for (std::ptrdiff_t c = 0; c < 3 * markers; ++c) {
      put<float>(out, static_cast<float>(trial.positions(f, c) * mm_per_unit));
    }
  }
  if (has_states) {
    for (engine::SampleState s : trial.states) put<std::uint8_t>(out, view_state(s));
  }
  pad_to_4(out);
  if (has_sd) {
    for (std::ptrdiff_t f = 0; f < frames; ++f) {
      for (std::ptrdiff_t m = 0; m < markers; ++m) {
        put<float>(out, static_cast<float>(trial.sd(f, m) * mm_per_unit));
      }
    }
  }
  return out;
}

}  // namespace markerfill::clients
