#include "markerfill/protocol/frame.hpp"

#include <algorithm>
#include <bit>
#include <cstring>
#include <limits>

#include "byte_io.hpp"

namespace markerfill::protocol {

namespace {

constexpr std::uint64_t align_up(std::uint64_t value, std::uint64_t alignment) {
  return (value + alignment - 1) / alignment * alignment;
}

// Offsets within the frame body (from MessageHeader::body_offset).
constexpr std::size_t session_id_offset = 0;
constexpr std::size_t sequence_offset = 8;
constexpr std::size_t source_frame_offset = 16;
constexpr std::size_t capture_time_offset = 24;
constexpr std::size_t receive_time_offset = 32;
constexpr std::size_t publish_time_offset = 40;
constexpr std::size_t metadata_version_offset = 48;
constexpr std::size_t marker_count_offset = 52;

struct FrameLayout {
  std::uint64_t positions = 0;  // offsets from message start
  std::uint64_t states = 0;
  std::uint64_t states_end = 0;
  std::uint64_t predictors = 0;
  std::uint64_t predictors_end = 0;
  std::uint64_t sd = 0;  // == predictors_end when there is no sd block
  std::uint64_t total = 0;
};

FrameLayout frame_layout(std::uint64_t body_offset, std::uint64_t marker_count, bool has_sd) {
  FrameLayout layout;
  layout.positions = body_offset + frame_fixed_body_bytes;
  layout.states = layout.positions + 3 * sizeof(double) * marker_count;
  layout.states_end = layout.states + marker_count;
  layout.predictors = layout.states_end;
  layout.predictors_end = layout.predictors + marker_count;
  layout.sd = has_sd ? align_up(layout.predictors_end, alignof(float)) : layout.predictors_end;
  layout.total = has_sd ? layout.sd + sizeof(float) * marker_count : layout.predictors_end;
  return layout;
}

bool same_bits(std::span<const double> a, std::span<const double> b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
}

bool same_bits(std::span<const float> a, std::span<const float> b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0);
}

bool same_predictors(const FrameMessage& a, const FrameMessage& b) {
  if (a.states.size() != b.states.size()) return false;
  for (std::size_t k = 0; k < a.states.size(); ++k) {
    if (a.predictor(k) != b.predictor(k)) return false;
  }
  return true;
}

}  // namespace

const char* to_string(MarkerState state) {
  switch (state) {
    case MarkerState::unset:
      return "unset";
    case MarkerState::observed:
      return "observed";
    case MarkerState::missing:
      return "missing";
    case MarkerState::filled_live:
      return "filled_live";
    case MarkerState::filled_smoothed:
      return "filled_smoothed";
    case MarkerState::unfillable:
      return "unfillable";
    case MarkerState::input_rejected:
      return "input_rejected";
    case MarkerState::source_filled:
      return "source_filled";
  }
  return "invalid";
}

bool operator==(const FrameMessage& a, const FrameMessage& b) {
  return a.stream == b.stream && a.smoothed == b.smoothed && a.session_id == b.session_id &&
         a.sequence == b.sequence && a.source_frame == b.source_frame &&
         a.capture_time_ns == b.capture_time_ns && a.receive_time_ns == b.receive_time_ns &&
         a.publish_time_ns == b.publish_time_ns && a.metadata_version == b.metadata_version &&
         a.states == b.states && same_predictors(a, b) &&
         same_bits(a.positions_mm, b.positions_mm) && same_bits(a.sd_mm, b.sd_mm);
}

std::uint64_t encoded_frame_bytes(std::size_t stream_bytes, std::uint64_t marker_count,
                                  bool has_sd) {
  return frame_layout(body_offset_for(stream_bytes), marker_count, has_sd).total;
}

EncodeStatus encode(const FrameMessage& frame, std::vector<std::byte>& out,
                    const EncodeOptions& options) {
  if (!is_valid_stream_name(frame.stream)) return EncodeError::bad_name;
  const std::size_t markers = frame.states.size();
  if (frame.positions_mm.size() != 3 * markers) return EncodeError::size_mismatch;
  if (frame.has_sd() && frame.sd_mm.size() != markers) return EncodeError::size_mismatch;
  if (!frame.predictors.empty() && frame.predictors.size() != markers) {
    return EncodeError::size_mismatch;
  }
  if (markers > std::numeric_limits<std::uint32_t>::max()) return EncodeError::too_large;
  const bool state_out_of_range =
      std::any_of(frame.states.begin(), frame.states.end(),
                  [](MarkerState s) { return static_cast<std::uint8_t>(s) > max_marker_state; });
  if (state_out_of_range) return EncodeError::bad_state;
  const bool predictor_out_of_range =
      std::any_of(frame.predictors.begin(), frame.predictors.end(),
                  [](std::uint8_t bits) { return (bits & ~predictor_bits_defined) != 0; });
  if (predictor_out_of_range) return EncodeError::bad_predictor;

  const std::size_t body = body_offset_for(frame.stream.size());
  const FrameLayout layout = frame_layout(body, markers, frame.has_sd());
  if (layout.total > options.max_message_bytes ||
      layout.total > std::numeric_limits<std::uint32_t>::max()) {
    return EncodeError::too_large;
  }

  out.resize(static_cast<std::size_t>(layout.total));
  std::byte* p = out.data();
  std::uint8_t flags = 0;
  if (frame.has_sd()) flags |= frame_flag_has_sd;
  if (frame.smoothed) flags |= frame_flag_smoothed;
  detail::write_header(p, static_cast<std::uint8_t>(MessageType::frame), flags,
                       static_cast<std::uint32_t>(layout.total), frame.stream);
  std::byte* b = p + body;
  detail::store_u64(b + session_id_offset, frame.session_id);
  detail::store_u64(b + sequence_offset, frame.sequence);
  detail::store_i64(b + source_frame_offset, frame.source_frame);
  detail::store_i64(b + capture_time_offset, frame.capture_time_ns);
  detail::store_i64(b + receive_time_offset, frame.receive_time_ns);
  detail::store_i64(b + publish_time_offset, frame.publish_time_ns);
  detail::store_u32(b + metadata_version_offset, frame.metadata_version);
  detail::store_u32(b + marker_count_offset, static_cast<std::uint32_t>(markers));
  detail::store_float_array_le<double, std::uint64_t>(p + layout.positions,
                                                      frame.positions_mm.data(), 3 * markers);
  if (markers != 0) std::memcpy(p + layout.states, frame.states.data(), markers);
  if (frame.predictors.empty()) {
    for (std::uint64_t i = layout.predictors; i < layout.predictors_end; ++i) {
      detail::store_u8(p + i, 0);
    }
  } else {
    std::memcpy(p + layout.predictors, frame.predictors.data(), markers);
  }
  for (std::uint64_t i = layout.predictors_end; i < layout.sd; ++i) detail::store_u8(p + i, 0);
  if (frame.has_sd()) {
    detail::store_float_array_le<float, std::uint32_t>(p + layout.sd, frame.sd_mm.data(), markers);
  }
  return {};
}

DecodeStatus decode_frame_into(std::span<const std::byte> bytes, FrameMessage& out,
                               const DecodeOptions& options) {
  const DecodeResult<MessageHeader> peeked = peek_header(bytes, options);
  if (!peeked) return peeked.error();
  const MessageHeader& header = *peeked;
  if (header.type != MessageType::frame) return DecodeError::unexpected_type;
  if (header.total_length < header.body_offset + frame_fixed_body_bytes) {
    return DecodeError::too_short;
  }
  const std::byte* p = bytes.data();
  const std::byte* b = p + header.body_offset;
  const std::uint32_t markers = detail::load_u32(b + marker_count_offset);
  const bool has_sd = (header.flags & frame_flag_has_sd) != 0;
  // An empty sd block is encoded by clearing the flag; one encoding per message.
  if (has_sd && markers == 0) return DecodeError::bad_flags;
  // Compare the declared count with the length before any allocation depends on it.
  const FrameLayout layout = frame_layout(header.body_offset, markers, has_sd);
  if (layout.total != header.total_length) return DecodeError::marker_count_mismatch;
  for (std::uint64_t i = layout.states; i < layout.states_end; ++i) {
    if (detail::load_u8(p + i) > max_marker_state) return DecodeError::bad_state;
  }
  for (std::uint64_t i = layout.predictors; i < layout.predictors_end; ++i) {
    if ((detail::load_u8(p + i) & ~predictor_bits_defined) != 0) return DecodeError::bad_predictor;
  }
  for (std::uint64_t i = layout.predictors_end; i < layout.sd; ++i) {
    if (detail::load_u8(p + i) != 0) return DecodeError::bad_padding;
  }

  out.stream.assign(header.stream);
  out.smoothed = (header.flags & frame_flag_smoothed) != 0;
  out.session_id = detail::load_u64(b + session_id_offset);
  out.sequence = detail::load_u64(b + sequence_offset);
  out.source_frame = detail::load_i64(b + source_frame_offset);
  out.capture_time_ns = detail::load_i64(b + capture_time_offset);
  out.receive_time_ns = detail::load_i64(b + receive_time_offset);
  out.publish_time_ns = detail::load_i64(b + publish_time_offset);
  out.metadata_version = detail::load_u32(b + metadata_version_offset);

  const std::size_t count = markers;
  out.positions_mm.resize(3 * count);
  detail::load_float_array_le<double, std::uint64_t>(p + layout.positions, out.positions_mm.data(),
                                                     3 * count);
  out.states.resize(count);
  if (count != 0) std::memcpy(out.states.data(), p + layout.states, count);
  out.predictors.resize(count);
  if (count != 0) std::memcpy(out.predictors.data(), p + layout.predictors, count);
  if (has_sd) {
    out.sd_mm.resize(count);
    detail::load_float_array_le<float, std::uint32_t>(p + layout.sd, out.sd_mm.data(), count);
  } else {
    out.sd_mm.clear();
  }
  return {};
}

}  // namespace markerfill::protocol
