#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "markerfill/protocol/errors.hpp"
#include "markerfill/protocol/header.hpp"

namespace markerfill::protocol {

// Lifecycle of a stream's subspace model in the daemon. Spelled on the wire by to_string.
enum class ModelState : std::uint8_t {
  none,        // no model: frames pass through, missing markers stay missing
  collecting,  // accumulating training frames
  training,    // fitting a model from the collected frames
  ready,       // a model is in use
  failed,      // training failed; the daemon passes frames through
};

const char* to_string(ModelState state);
[[nodiscard]] std::optional<ModelState> parse_model_state(std::string_view text);

// Protocol v1 carries lengths in millimetres only; producers convert before sending.
inline constexpr std::string_view wire_length_unit = "mm";
inline constexpr std::size_t max_marker_name_bytes = 255;

// Per-stream description. Producers send it before their first frame and on change; the daemon
// republishes it (adding session and model fields) on <stream>/meta before the first frame,
// on change, periodically and on request.
struct MetadataMessage {
  std::string stream;
  std::uint64_t session_id = 0;        // 0 from producers
  std::uint32_t metadata_version = 0;  // Frame::metadata_version refers to this
  // Wire order of the markers in every Frame. Each 1..255 bytes of UTF-8 without control
  // characters; no duplicates.
  std::vector<std::string> marker_names;
  double rate_hz = 0.0;  // nominal frame rate; finite and > 0
  std::string source;    // free text: system, subject, file, ...
  ModelState model_state = ModelState::none;
  std::uint32_t model_version = 0;  // increments with each model the daemon starts using

  friend bool operator==(const MetadataMessage&, const MetadataMessage&) = default;
};

EncodeStatus encode(const MetadataMessage& message, std::vector<std::byte>& out,
                    const EncodeOptions& options = {});

[[nodiscard]] DecodeResult<MetadataMessage> decode_metadata(std::span<const std::byte> bytes,
                                                            const DecodeOptions& options = {});

}  // namespace markerfill::protocol
