#pragma once

#include <cstdint>

#include "markerfill/common/expected.hpp"

namespace markerfill::protocol {

// Why a byte sequence is not a valid message. Decoders return these; they never throw.
enum class DecodeError : std::uint8_t {
  too_short,              // shorter than the fixed header, or than the type's fixed body
  bad_magic,              // does not start with "MKFL"
  unsupported_version,    // protocol version other than protocol_version
  unknown_type,           // message type byte is not a known MessageType
  bad_flags,              // a flag bit that is reserved, or not defined for this type, is set
  bad_length,             // header total length disagrees with the buffer size or the name
  bad_name,               // stream name empty (where required), longer than 64, or bad charset
  bad_padding,            // an alignment padding byte is not zero
  marker_count_mismatch,  // marker count disagrees with the total length
  bad_state,              // a per-marker state byte is not a known MarkerState
  bad_json,               // JSON body does not parse, is too deeply nested, or is not an object
  bad_field,              // JSON body parses but a field is missing, mistyped or out of range
  too_large,              // buffer or declared length exceeds DecodeOptions::max_message_bytes
  unexpected_type,        // a valid message, but not of the type the caller asked for
  bad_predictor,          // a per-marker predictor byte has bits outside predictor_bits_defined
};

const char* to_string(DecodeError error);

// Why a message could not be encoded. Encoders return these; they never throw.
enum class EncodeError : std::uint8_t {
  bad_name,       // stream name empty (where required), longer than 64, or bad charset
  size_mismatch,  // positions / states / sd lengths disagree with each other
  bad_state,      // a state value outside MarkerState
  bad_predictor,  // a predictor byte with bits outside predictor_bits_defined
  bad_field,      // a metadata/status/control field is out of range or not valid UTF-8
  too_large,      // the encoded message would exceed EncodeOptions::max_message_bytes
};

const char* to_string(EncodeError error);

// Codec results: markerfill::Expected (common/expected.hpp) with the typed errors above.
using DecodeStatus = Expected<void, DecodeError>;
using EncodeStatus = Expected<void, EncodeError>;
template <typename T>
using DecodeResult = Expected<T, DecodeError>;

}  // namespace markerfill::protocol
