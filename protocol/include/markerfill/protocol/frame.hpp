#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "markerfill/protocol/errors.hpp"
#include "markerfill/protocol/header.hpp"

namespace markerfill::protocol {

// Per-marker state of one frame. Numeric values are on the wire.
enum class MarkerState : std::uint8_t {
  unset = 0,            // producer input only: derive observed/missing from NaN positions
  observed = 1,         // measured; position passed through unchanged
  missing = 2,          // not measured, no estimate (input, or output before the model exists)
  filled_live = 3,      // estimated by the causal (live) filter
  filled_smoothed = 4,  // estimated by the fixed-lag smoother
  unfillable = 5,       // the model has no information for this marker; position NaN
  input_rejected = 6,   // the input sample was rejected as implausible; position is the estimate
  source_filled = 7,    // estimated by the capture system itself (e.g. Motive's model solve)
};

inline constexpr std::uint8_t max_marker_state = 7;

// Per-marker predictor bits of an output frame: which predictors produced a filled sample
// (the values of engine::PredictorBits). 0 for observed, missing and unfillable samples and in
// producer input. Bits outside predictor_bits_defined are invalid (bad_predictor).
inline constexpr std::uint8_t predictor_subspace = 0x01;
inline constexpr std::uint8_t predictor_relational = 0x02;
inline constexpr std::uint8_t predictor_spline = 0x04;
inline constexpr std::uint8_t predictor_local = 0x08;
inline constexpr std::uint8_t predictor_exemplar = 0x10;
inline constexpr std::uint8_t predictor_bits_defined = 0x1f;

const char* to_string(MarkerState state);

// Bytes from the body start to the first position.
inline constexpr std::size_t frame_fixed_body_bytes = 56;

// One frame of one stream, producer input or daemon output.
struct FrameMessage {
  std::string stream;
  bool smoothed = false;          // header flag: published on <stream>/smoothed rather than /live
  std::uint64_t session_id = 0;   // daemon run identifier; 0 from producers
  std::uint64_t sequence = 0;     // per stream and session, counts frames sent from 0
  std::int64_t source_frame = 0;  // the producer's own frame number, passed through
  std::int64_t capture_time_ns = 0;    // producer clock, ns since the Unix epoch (0 = unknown)
  std::int64_t receive_time_ns = 0;    // daemon clock at receipt; 0 from producers
  std::int64_t publish_time_ns = 0;    // daemon clock at publication; 0 from producers
  std::uint32_t metadata_version = 0;  // of the MetadataMessage this frame's markers follow

  std::vector<double> positions_mm;  // x, y, z per marker in wire order; NaN = no estimate
  std::vector<MarkerState> states;   // one per marker; defines the marker count
  // Empty (all zero on the wire) or one predictor bit set per marker; decoders always fill it.
  std::vector<std::uint8_t> predictors;
  std::vector<float> sd_mm;  // empty (no sd block) or per-axis 1σ per marker; NaN = none

  [[nodiscard]] std::size_t marker_count() const { return states.size(); }
  [[nodiscard]] bool has_sd() const { return !sd_mm.empty(); }
  [[nodiscard]] std::uint8_t predictor(std::size_t marker) const {
    return predictors.empty() ? std::uint8_t{0} : predictors[marker];
  }

  // Bitwise on floating-point fields, so NaN == NaN with the same payload; empty predictors
  // equal all-zero ones (the same bytes on the wire).
  friend bool operator==(const FrameMessage& a, const FrameMessage& b);
};

// Encoded size in bytes of a Frame (no overflow for any marker_count below 2^32).
[[nodiscard]] std::uint64_t encoded_frame_bytes(std::size_t stream_bytes,
                                                std::uint64_t marker_count, bool has_sd);

// Replaces the contents of `out` with the encoded frame. Once `out` has grown to the largest
// frame it sees, this never allocates.
EncodeStatus encode(const FrameMessage& frame, std::vector<std::byte>& out,
                    const EncodeOptions& options = {});

// Decodes a Frame into `out`, reusing its vectors' capacity. Every size is checked against the
// buffer before anything is resized. On error `out` holds unspecified (but valid) contents.
DecodeStatus decode_frame_into(std::span<const std::byte> bytes, FrameMessage& out,
                               const DecodeOptions& options = {});

}  // namespace markerfill::protocol
